"""The suite's own DDCMP station, written from the spec's link rules (LNK), not from the
link state machine the implementations under test share, so a defect there is visible.

It keeps R (last received in sequence), N (last sent) and A (last acknowledged by the
peer), modulo 256, answers start-up, REP and NAK as the spec says, piggy-backs
acknowledgements and sends a separate ACK after ``ack_delay`` when nothing carries one.
Everything it receives is logged with line times (:class:`~valter.conformance.line.Rx`),
and the checks can steer it: hold acknowledgements, treat the next data message as
corrupted, lose a message of its own, send any frame.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

from valter.conformance.line import Line, Rx, Tx
from valter.protocol.ddcmp import (
    ControlFrame,
    ControlType,
    DataFrame,
    FrameError,
    NakReason,
)
from valter.protocol.timing import CONTROL_BYTES


def ahead(a: int, b: int) -> int:
    """How far sequence number ``b`` is ahead of ``a``, modulo 256."""
    return (b - a) & 0xFF


@dataclass(frozen=True, slots=True)
class Delivered:
    """A data message accepted in sequence: its payload, number and line times."""

    payload: bytes
    num: int
    first: float
    last: float
    read: float = 0.0  # when its first byte was read (Rx.read), and Rx.chain
    chain: float = 0.0


@dataclass(slots=True)
class PeerLog:
    """What the station saw, for the link checks."""

    rx: list[Rx] = field(default_factory=list)
    delivered_nums: list[int] = field(default_factory=list)
    sent_nums: list[int] = field(default_factory=list)
    duplicates: list[int] = field(default_factory=list)
    restarts: int = 0
    link_ups: int = 0
    #: (line time a message was received, time our acknowledgement of it was queued)
    ack_lags: list[tuple[float, float]] = field(default_factory=list)

    @property
    def crossed_wrap(self) -> bool:
        """Whether the messages delivered in sequence crossed number 255 -> 0."""
        nums = self.delivered_nums
        return any(a == 255 and b == 0 for a, b in itertools.pairwise(nums))


class Peer:
    """One DDCMP end on a :class:`Line` (see the module docstring). Times in seconds."""

    def __init__(
        self,
        line: Line,
        *,
        ack_delay: float = 0.02,
        rep_timeout: float = 0.25,
        start_timeout: float = 1.0,
    ) -> None:
        self.line = line
        self.ack_delay, self.rep_timeout, self.start_timeout = (
            ack_delay,
            rep_timeout,
            start_timeout,
        )
        self.log = PeerLog()
        self.state = "halted"
        self.hold_acks = False  # no separate ACKs (the REP check)
        #: when this station's next data message goes (the controller's next request),
        #: if known: a separate ACK falling due less than W(ACK) before it waits for it
        #: (LNK-11); the owner sets it before each wait and sending clears it
        self.data_due: float | None = None
        self.rep_enabled = True
        #: called with each in-sequence data frame before it is accepted; False: treat it
        #: as received with a bad data CRC (not accepted, NAK reason 2)
        self.accept: Callable[[DataFrame], bool] | None = None
        self._reset()

    def _reset(self) -> None:
        self.r = self.n = self.a = 0
        self.unacked: dict[int, bytes] = {}
        self.sent: dict[int, bytes] = {}  # the last payload sent with each number
        self._ack_due: float | None = None
        self._rep_due: float | None = None
        self._start_due: float | None = None
        self._owed: list[float] = []  # line times of messages accepted, not yet acknowledged

    @property
    def running(self) -> bool:
        return self.state == "running"

    # --- sending -------------------------------------------------------------------------

    def start(self) -> None:
        self._reset()
        self.state = "istrt"
        self.control(ControlFrame(ControlType.STRT, qsync=True, select=True))
        self._start_due = self.line.now() + self.start_timeout

    def control(self, frame: ControlFrame) -> Tx:
        if frame.type in (ControlType.ACK, ControlType.NAK):
            self._acknowledging()
        return self.line.send(frame.encode())

    def _acknowledging(self) -> None:
        """A frame carrying RESP = R is being queued: log how long each message waited."""
        now = self.line.now()
        self.log.ack_lags += [(t, now) for t in self._owed]
        self._owed.clear()

    def send(self, payload: bytes, *, lose: bool = False, corrupt: bool = False) -> Tx:
        """Send ``payload`` as the next data message; returns when its last byte is on the
        line. ``lose``: number it but never write it (a frame lost on the line);
        ``corrupt``: write it with one data bit flipped."""
        self.n = (self.n + 1) & 0xFF
        self.unacked[self.n] = payload
        self.sent[self.n] = payload
        self.log.sent_nums.append(self.n)
        if self._rep_due is None:
            self._rep_due = self.line.now() + self.rep_timeout
        if lose:
            now = self.line.now()
            return Tx(now, now)
        self._acknowledging()
        wire = DataFrame(num=self.n, resp=self.r, data=payload).encode()
        if corrupt:
            wire = wire[:9] + bytes((wire[9] ^ 0x01,)) + wire[10:]
        self._ack_due = self.data_due = None
        return self.line.send(wire)

    def resend(self, num: int) -> Tx:
        """Write data message ``num`` again (after a NAK; or, acknowledged already, as a
        duplicate)."""
        self._ack_due = None
        self._acknowledging()
        return self.line.send(DataFrame(num=num, resp=self.r, data=self.sent[num]).encode())

    def ack(self) -> Tx:
        self._ack_due = None
        return self.control(ControlFrame(ControlType.ACK, resp=self.r))

    # --- receiving -----------------------------------------------------------------------

    def poll(self, timeout: float) -> list[Rx | Delivered]:
        """Run for up to ``timeout`` s or until something arrives; returns every received
        frame and error (:class:`Rx`) and every delivered message (:class:`Delivered`)."""
        out: list[Rx | Delivered] = []
        now = self.line.now()
        timeout = min(timeout, max(0.0, self._next_timer(now) - now))
        for rx in self.line.poll(timeout):
            self.log.rx.append(rx)
            out.append(rx)
            delivered = self._handle(rx)
            if delivered is not None:
                out.append(delivered)
        self._timers(self.line.now())
        return out

    def _next_timer(self, now: float) -> float:
        times = [t for t in (self._ack_due, self._rep_due, self._start_due) if t is not None]
        return min(times) if times else now + 3600

    def _timers(self, now: float) -> None:
        if self._start_due is not None and now >= self._start_due:
            kind = ControlType.STRT if self.state == "istrt" else ControlType.STACK
            self.control(ControlFrame(kind, qsync=True, select=True))
            self._start_due = now + self.start_timeout
        if self._ack_due is not None and now >= self._ack_due:
            ack_wire = CONTROL_BYTES * self.line.byte_s
            due = self.data_due
            if due is not None and due < now + ack_wire and self.line.free_at <= max(now, due):
                # LNK-11: the message, with nothing queued ahead of it, carries the
                # acknowledgement, and the ACK would take line the message needs
                self._ack_due, self.data_due = max(now, due) + ack_wire, None
            else:
                self._ack_due = None
                if self.running and not self.hold_acks:
                    self.ack()
        if self._rep_due is not None and now >= self._rep_due:
            if self.running and self.unacked and self.rep_enabled:
                self.control(ControlFrame(ControlType.REP, num=self.n))
                self._rep_due = now + self.rep_timeout
            else:
                self._rep_due = None

    def _up(self) -> None:
        self.state = "running"
        self._start_due = None
        self.log.link_ups += 1

    def _acknowledged(self, resp: int) -> None:
        count = ahead(self.a, resp)
        if 0 < count <= ahead(self.a, self.n):
            for _ in range(count):
                self.a = (self.a + 1) & 0xFF
                self.unacked.pop(self.a, None)
            self._rep_due = self.line.now() + self.rep_timeout if self.unacked else None

    def _handle(self, rx: Rx) -> Delivered | None:
        item = rx.item
        if isinstance(item, FrameError):
            if self.running and item.nak is not None:
                if item.resp is not None:
                    self._acknowledged(item.resp)
                self.control(ControlFrame(ControlType.NAK, resp=self.r, subtype=int(item.nak)))
                self._ack_due = None
            return None
        if isinstance(item, ControlFrame):
            self._control(item)
            return None
        if not isinstance(item, DataFrame):
            return None  # maintenance: reported, never acted on
        if self.state == "astrt":
            self._up()
        if not self.running:
            return None
        self._acknowledged(item.resp)
        if item.num != (self.r + 1) & 0xFF:
            self.log.duplicates.append(item.num)
            return None
        if self.accept is not None and not self.accept(item):
            self.control(
                ControlFrame(ControlType.NAK, resp=self.r, subtype=int(NakReason.DATA_CRC))
            )
            return None
        self.r = item.num
        self.log.delivered_nums.append(item.num)
        self._owed.append(rx.last)
        if self._ack_due is None:
            self._ack_due = self.line.now() + self.ack_delay
        return Delivered(item.data, item.num, rx.first, rx.last, rx.read, rx.chain)

    def _control(self, frame: ControlFrame) -> None:
        kind = frame.type
        if kind is ControlType.STRT:
            if self.running:
                self.log.restarts += 1
                self._reset()
            self.state = "astrt"
            self.control(ControlFrame(ControlType.STACK, qsync=True, select=True))
            self._start_due = self.line.now() + self.start_timeout
        elif kind is ControlType.STACK:
            if self.state in ("istrt", "astrt"):
                self._up()
            if self.running:
                self.ack()
        elif kind is ControlType.ACK and self.state == "astrt" and frame.resp == 0:
            self._up()
        elif not self.running:
            return
        elif kind is ControlType.ACK:
            self._acknowledged(frame.resp)
        elif kind is ControlType.NAK:
            self._acknowledged(frame.resp)
            num = self.a
            for _ in range(ahead(self.a, self.n)):
                num = (num + 1) & 0xFF
                if num in self.unacked:
                    self.resend(num)
        elif kind is ControlType.REP:
            if frame.num == self.r:
                self.ack()
            else:
                self.control(
                    ControlFrame(ControlType.NAK, resp=self.r, subtype=int(NakReason.REP_RESPONSE))
                )

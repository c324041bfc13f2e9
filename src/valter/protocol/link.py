"""The DDCMP V4.1 link state machine, sans-I/O.

Driven by three calls, so the asyncio gateway and the emulator run exactly this code::

    events = link.receive(data, now)   # bytes read from the line
    link.send(payload, now)            # queue an application message
    events = link.tick(now)            # timers; call by link.next_deadline()
    wire = link.data_to_send()         # bytes to write to the line

``now`` is any monotonic clock in seconds (wall or virtual), so lockstep runs are
deterministic. Start-up (STRT/STACK/ACK), piggy-backed acknowledgement, NAK on CRC and
format errors, the REP timer, retransmission of every unacknowledged message after a NAK,
and duplicate suppression follow DDCMP V4.1 (protocols/val2-alter.md, "Link layer").
Project simplifications: point-to-point full duplex only; no maintenance mode (DLE frames
are reported and dropped); a STRT received while running restarts the link at once
(V4.1 halts and tells the user; here the user is told by :class:`LinkRestarted`); a
transmit window of ``window`` outstanding messages (default 8, DDCMP allows 255).
"""

from __future__ import annotations

from valter.protocol.ddcmp import (
    ControlFrame,
    ControlType,
    DataFrame,
    FrameError,
    Framer,
    MaintenanceFrame,
    NakReason,
    ack,
    nak,
    stack,
    strt,
)
from valter.protocol.link_events import (
    DuplicateDiscarded,
    FrameRejected,
    LinkCounters,
    LinkError,
    LinkEvent,
    LinkRestarted,
    LinkState,
    LinkUp,
    MessageReceived,
    RepTimeout,
    Retransmitting,
)
from valter.protocol.link_transmit import LinkTransmitter
from valter.protocol.timing import LineModel

__all__ = [
    "DuplicateDiscarded",
    "FrameRejected",
    "Link",
    "LinkCounters",
    "LinkError",
    "LinkEvent",
    "LinkRestarted",
    "LinkState",
    "LinkUp",
    "MessageReceived",
    "RepTimeout",
    "Retransmitting",
    "link_up",
]


class Link(LinkTransmitter):
    """One end of a DDCMP link.

    ``rep_timeout`` (s): how long an unacknowledged message waits before a REP;
    ``start_timeout`` (s): STRT/STACK repetition period during start-up;
    ``ack_delay`` (s): how long an acknowledgement may wait for a data message to carry it
    before a separate ACK goes out (keeps the line free of ACKs in steady state);
    ``window``: outstanding unacknowledged messages at most (1..255);
    ``max_data``: longest data message accepted (bytes);
    ``baud``: the line's rate, for the line model (TIM-1) that times the REP timer from
    the moment the oldest unacknowledged message has left the line (LNK-14); None: bytes
    leave at once (an unpaced link, the link vectors);
    ``control_on_line``: control frames (STRT, STACK, ACK, NAK, REP) hold the modelled line
    like data frames; False in lockstep, where only data messages take line time (TIM-10).

    This class starts and stops the link and takes what is received (start-up, data,
    ACK, NAK, REP); the sending half, with the window and the timers, is
    :class:`~valter.protocol.link_transmit.LinkTransmitter`.
    """

    def __init__(
        self,
        *,
        rep_timeout: float = 0.25,
        start_timeout: float = 1.0,
        ack_delay: float = 0.02,
        window: int = 8,
        max_data: int = 512,
        baud: int | None = None,
        control_on_line: bool = True,
    ) -> None:
        for name, value in (("rep_timeout", rep_timeout), ("start_timeout", start_timeout)):
            if not value > 0:
                raise ValueError(f"{name} = {value} s; must be > 0")
        if not ack_delay >= 0:
            raise ValueError(f"ack_delay = {ack_delay} s; must be >= 0")
        if not 1 <= window <= 255:
            raise ValueError(f"window = {window}; allowed 1..255")
        self.rep_timeout = rep_timeout
        self.start_timeout = start_timeout
        self.ack_delay = ack_delay
        self.window = window
        self.framer = Framer(max_data=max_data)
        self.line = LineModel(baud)
        self.control_on_line = control_on_line
        self.counters = LinkCounters()
        self.state = LinkState.HALTED
        self._out = bytearray()
        self._reset()

    @property
    def running(self) -> bool:
        return self.state is LinkState.RUNNING

    def start(self, now: float, *, new_line: bool = False) -> None:
        """Begin (or restart) link start-up: send STRT and repeat it until answered.
        ``new_line``: the port was (re)opened, so the receiver starts in sync (FRM-7)."""
        if new_line:
            self.framer.resync()
        self._reset()
        self.state = LinkState.ISTRT
        self._emit(strt().encode(), now)
        self._timer = now + self.start_timeout

    def halt(self) -> None:
        """Stop: drop all state; nothing is sent until :meth:`start`."""
        self._reset()
        self.state = LinkState.HALTED

    def receive(self, data: bytes, now: float) -> list[LinkEvent]:
        events: list[LinkEvent] = []
        for item, end in self.framer.feed_with_ends(data):
            self._handle(item, now, events, end)
        self._service(now, events)
        return events

    def tick(self, now: float) -> list[LinkEvent]:
        events: list[LinkEvent] = []
        self._service(now, events)
        return events

    def _enter_running(self, now: float, events: list[LinkEvent]) -> None:
        self.state = LinkState.RUNNING
        self._timer = None
        events.append(LinkUp())

    def _handle(self, item: object, now: float, events: list[LinkEvent], end: int = 0) -> None:
        if isinstance(item, FrameError):
            self.counters.rejected[item.kind] = self.counters.rejected.get(item.kind, 0) + 1
            events.append(FrameRejected(item))
            if self.state is LinkState.RUNNING and item.nak is not None:
                if item.resp is not None:
                    self._process_ack(item.resp, now)
                self._emit(nak(self._r, item.nak).encode(), now)
                self.counters.naks_sent += 1
                self._ack_due = None
            return
        self.counters.frames_received += 1
        if isinstance(item, MaintenanceFrame):
            return
        state = self.state
        if state is LinkState.HALTED:
            return
        if isinstance(item, ControlFrame):
            self._handle_control(item, now, events)
            return
        assert isinstance(item, DataFrame)
        if state is LinkState.ASTRT:
            self._enter_running(now, events)
        elif state is not LinkState.RUNNING:
            return
        self._process_ack(item.resp, now)
        if item.num == (self._r + 1) & 0xFF:
            self._r = item.num
            self.counters.messages_received += 1
            events.append(MessageReceived(item.data, item.num, end))
            self._want_ack(now)  # owed only for a message accepted (LNK-9, LNK-11)
        else:
            self.counters.duplicates += 1
            events.append(DuplicateDiscarded(item.num, (self._r + 1) & 0xFF))
        self._pump(now)

    def _handle_control(self, frame: ControlFrame, now: float, events: list[LinkEvent]) -> None:
        kind, state = frame.type, self.state
        if kind is ControlType.STRT:
            if state is LinkState.RUNNING:
                lost = self.outstanding + len(self._queue)
                self._reset()
                events.append(LinkRestarted(lost))
            self.state = LinkState.ASTRT
            self._emit(stack().encode(), now)
            self._timer = now + self.start_timeout
        elif kind is ControlType.STACK:
            if state in (LinkState.ISTRT, LinkState.ASTRT):
                self._enter_running(now, events)
            if self.state is LinkState.RUNNING:  # LNK-4, and LNK-7 while running
                self._emit(ack(self._r).encode(), now)
        elif state is LinkState.ASTRT and kind is ControlType.ACK and frame.resp == 0:
            self._enter_running(now, events)
        elif state is not LinkState.RUNNING:
            return
        elif kind is ControlType.ACK:
            self._process_ack(frame.resp, now)
            self._pump(now)
        elif kind is ControlType.NAK:
            self.counters.naks_received += 1
            # LNK-10 ignores a RESP out of range; LNK-13 still retransmits what is out
            self._process_ack(frame.resp, now)
            if self.outstanding:
                count = self.outstanding
                num = self._a
                for _ in range(count):
                    num = (num + 1) & 0xFF
                    self._transmit(num, now)
                self.counters.retransmitted += count
                self._rep_from_oldest()
                events.append(Retransmitting(count, frame.subtype))
            self._pump(now)
        elif kind is ControlType.REP:
            if frame.num == self._r:
                self._emit(ack(self._r).encode(), now)
                self._ack_due = None
            else:
                self._emit(nak(self._r, NakReason.REP_RESPONSE).encode(), now)
                self.counters.naks_sent += 1


def link_up(a: Link, b: Link, now: float = 0.0) -> None:
    """Start ``a`` and ``b`` at ``now`` (s) and hand each one's bytes to the other, in
    memory, until both run: STRT, STACK and ACK take three exchanges (LNK-2..4). For the
    link's tests and benchmarks, with no line between the two ends. LinkError if either
    is not running after them."""
    a.start(now)
    b.start(now)
    for _ in range(3):
        b.receive(a.data_to_send(), now)
        a.receive(b.data_to_send(), now)
    if not (a.running and b.running):
        raise LinkError(f"start-up in memory left the links {a.state.name} and {b.state.name}")

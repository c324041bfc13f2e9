"""The sending half of the DDCMP link (:class:`valter.protocol.link.Link`): the transmit
window and queue, sequence numbers, acknowledgements received and owed (piggy-backed or a
separate ACK after ``ack_delay``, or held for the owner's next data message, LNK-11), and
the timers: STRT/STACK repetition during start-up and the REP timer, run from when the
oldest unacknowledged message left the line (LNK-14)."""

from __future__ import annotations

import math
from collections import deque

from valter.protocol.ddcmp import MAX_COUNT, ack, encode_data, rep, stack, strt
from valter.protocol.link_events import (
    LinkCounters,
    LinkError,
    LinkEvent,
    LinkState,
    RepTimeout,
)
from valter.protocol.timing import CONTROL_BYTES, LineModel


def _ahead(a: int, b: int) -> int:
    """How far sequence number ``b`` is ahead of ``a``, modulo 256."""
    return (b - a) & 0xFF


class LinkTransmitter:
    """Mixed into :class:`valter.protocol.link.Link`, which sets the attributes below."""

    rep_timeout: float
    start_timeout: float
    ack_delay: float
    window: int
    line: LineModel
    control_on_line: bool
    counters: LinkCounters
    state: LinkState
    _out: bytearray
    #: when the owner's next data message is scheduled (a controller's next CYCLE_REQUEST,
    #: s on the link's clock), if it knows: an ACK falling due less than its wire time
    #: before it is held for it (LNK-11's MAY); sending any data message clears it
    data_due: float | None
    #: when the last byte of the latest data frame sent (a retransmission too) leaves the
    #: line (s on the link's clock; -inf before any): what a lockstep reader times from
    data_cleared: float

    @property
    def outstanding(self) -> int:
        """Messages sent and not yet acknowledged."""
        return _ahead(self._a, self._n)

    def send(self, payload: bytes, now: float) -> None:
        """Queue ``payload`` (1..max bytes) as a data message; sent at once if the window
        allows, else when acknowledgements open it."""
        if self.state is not LinkState.RUNNING:
            raise LinkError(f"link not running (state {self.state.value}); wait for LinkUp")
        if not 0 < len(payload) <= MAX_COUNT:
            raise ValueError(
                f"payload of {len(payload)} bytes; DDCMP data messages carry 1..{MAX_COUNT}"
            )
        self._queue.append(bytes(payload))
        self._pump(now)

    def data_to_send(self) -> bytes:
        out = bytes(self._out)
        self._out.clear()
        return out

    def next_deadline(self) -> float | None:
        """The earliest time :meth:`tick` has work to do, or None."""
        times = [t for t in (self._timer, self._ack_due) if t is not None]
        return min(times) if times else None

    def _reset(self) -> None:
        self._r = 0  # last message received in sequence
        self._n = 0  # last message sent
        self._a = 0  # last message acknowledged by the peer
        self._unacked: dict[int, bytes] = {}
        self._cleared: dict[int, float] = {}  # when each one's last byte left the line
        self._queue: deque[bytes] = deque()
        self._timer: float | None = None
        self._ack_due: float | None = None
        self.data_due = None
        self.data_cleared = -math.inf
        self._reps = 0

    def _emit(self, frame: bytes, now: float, *, data: bool = False) -> float:
        """Write ``frame``; returns when its last byte leaves the line (TIM-1). A control
        frame does not hold the modelled line unless :attr:`control_on_line`."""
        self._out += frame
        self.counters.frames_sent += 1
        if data or self.control_on_line:
            return self.line.send(len(frame), now)
        return self.line.start(now) + len(frame) * self.line.tb

    def _transmit(self, num: int, now: float) -> None:
        frame = encode_data(num, self._r, self._unacked[num])
        self._cleared[num] = self.data_cleared = self._emit(frame, now, data=True)
        self._ack_due = self.data_due = None  # the data message carries the acknowledgement

    def _rep_from_oldest(self) -> None:
        """LNK-14: the REP timer runs from when the oldest unacknowledged message left."""
        oldest = (self._a + 1) & 0xFF
        self._timer = self._cleared[oldest] + self.rep_timeout

    def _pump(self, now: float) -> None:
        while self._queue and self.outstanding < self.window:
            self._n = (self._n + 1) & 0xFF
            self._unacked[self._n] = self._queue.popleft()
            self._transmit(self._n, now)
            self.counters.messages_sent += 1
            if self._timer is None:
                self._rep_from_oldest()

    def _want_ack(self, now: float) -> None:
        if self._ack_due is None:
            self._ack_due = now + self.ack_delay

    def _service(self, now: float, events: list[LinkEvent]) -> None:
        if self._timer is not None and now >= self._timer:
            if self.state is LinkState.ISTRT:
                self._emit(strt().encode(), now)
                self._timer = now + self.start_timeout
            elif self.state is LinkState.ASTRT:
                self._emit(stack().encode(), now)
                self._timer = now + self.start_timeout
            elif self.state is LinkState.RUNNING and self.outstanding:
                self._reps += 1
                self.counters.reps_sent += 1
                self._emit(rep(self._n).encode(), now)
                self._timer = now + self.rep_timeout
                events.append(RepTimeout(self._reps))
            else:
                self._timer = None
        if self._ack_due is not None and now >= self._ack_due and not self._hold_ack(now):
            if self.state is LinkState.RUNNING:
                self._emit(ack(self._r).encode(), now)
            self._ack_due = None

    def _hold_ack(self, now: float) -> bool:
        """LNK-11: hold the ACK that ``ack_delay`` made due, handled at ``now`` (t_a; later
        only after a stall of this station), for the data message scheduled at T_j
        (:attr:`data_due`) when T_j < t_a + W(ACK), or T_j has passed and the message is
        not sent yet, and every frame handed to the line has left by max(t_a, T_j); the
        ACK then goes at max(t_a, T_j) + W(ACK) unless the message, which carries it, went
        first (as the conformance suite's controller does). True if held."""
        due = self.data_due
        if due is None or self.state is not LinkState.RUNNING:
            return False
        w_ack, start = CONTROL_BYTES * self.line.tb, max(now, due)
        if due >= now + w_ack or self.line.free_at > start:
            return False
        self._ack_due, self.data_due = start + w_ack, None
        return True

    def _process_ack(self, resp: int, now: float) -> bool:
        """Apply an acknowledgement field; False if it lies outside the outstanding range."""
        count = _ahead(self._a, resp)
        if count > self.outstanding:
            return False
        if not count:
            return True  # nothing new: the REP timer keeps running, so a lost message is asked for
        for _ in range(count):
            self._a = (self._a + 1) & 0xFF
            del self._unacked[self._a]
            del self._cleared[self._a]
        self._reps = 0
        if self.outstanding:
            self._rep_from_oldest()
        else:
            self._timer = None
        return True

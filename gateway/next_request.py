"""When the next request's last byte is due, so that slack work started by a timer keeps
clear of it.

In wall clock the controller's requests come on its cycle grid: the next one's last byte
is due one cycle after the last one's, and the earliest reads show the grid best (a read
is late by the controller's, the line's or this host's delay, never early). So a read
later than its due time does not move the grid (by more than
:data:`DRIFT_PER_CYCLE_NS`, so that a controller clock slower than the host's is followed),
an earlier one moves it at once, and one over half a cycle away from it starts it anew
(a pause, a burst of requests read together). The sample tick (gateway.sample_feed) polls
and checks no samples from :data:`QUIET_BEFORE_REQUEST_NS` before that until
:data:`QUIET_AFTER_DUE_NS` after (at most a quarter and an eighth of the cycle): a check
it started then would still run when the request's last byte came (in the ten-minute
controller-view run of docs/benchmarks.md 217 responses over 1 ms had waited behind the
tick's sample check). The window's start is the
cut-off (:meth:`NextRequest.cutoff_ns`): the samples are polled and checked once more
then, and the request is answered with the latest of them; the slack checks the rest after
the reply. The window is wide because the grid is only estimated (from reads that are all
late by something) and a controller's requests jitter on it. A session's first request
has no window: its due time is known only once a reply was sent.
"""

from __future__ import annotations

#: the quiet window around the next request's due time (monotonic ns before and after),
#: at most a quarter and an eighth of the cycle: at 4 ms cycles (1.0 and 0.5 ms) the full
#: 3.5 ms window left the samples half a millisecond a cycle, too little to check 1 kHz
QUIET_BEFORE_REQUEST_NS = 2_500_000
QUIET_AFTER_DUE_NS = 1_000_000
QUIET_BEFORE_SHARE = 4
QUIET_AFTER_SHARE = 8
#: how much later a read may move the grid per cycle (ns): 20 us in 28 ms, 700 ppm
DRIFT_PER_CYCLE_NS = 20_000


class NextRequest:
    """The due time of the next request (monotonic ns; 0: not known). Only in
    ``wall_clock``: lockstep cycles keep no wall-clock grid."""

    def __init__(self, wall_clock: bool = True) -> None:
        self.wall_clock = wall_clock
        self.due_ns = 0
        #: the quiet window of the session's cycle (ns before the due time and after it)
        self.before_ns, self.after_ns = QUIET_BEFORE_REQUEST_NS, QUIET_AFTER_DUE_NS

    def replied(self, read_ns: int, cycle_us: int) -> None:
        """A request read at ``read_ns`` was answered; the session's cycle is ``cycle_us``."""
        if not self.wall_clock:
            return
        period, due = cycle_us * 1000, self.due_ns
        if due and abs(read_ns - due) < period // 2:
            read_ns = min(read_ns, due + DRIFT_PER_CYCLE_NS)
        self.due_ns = read_ns + period
        self.before_ns = min(QUIET_BEFORE_REQUEST_NS, period // QUIET_BEFORE_SHARE)
        self.after_ns = min(QUIET_AFTER_DUE_NS, period // QUIET_AFTER_SHARE)

    def reset(self) -> None:
        """No session: nothing is due."""
        self.due_ns = 0

    def cutoff_ns(self) -> int:
        """When the next request's quiet window starts (monotonic ns; 0: not known)."""
        return self.due_ns - self.before_ns if self.due_ns else 0

    def due_soon(self, now_ns: int) -> bool:
        """Whether ``now_ns`` is inside the quiet window of the next request."""
        if not self.due_ns:
            return False
        ahead = self.due_ns - now_ns
        return -self.after_ns <= ahead <= self.before_ns

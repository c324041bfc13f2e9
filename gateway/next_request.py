"""When the next request's last byte is due, so that slack work started by a timer keeps
clear of it.

In wall clock the controller's requests come on its cycle grid: the next one's last byte
is due one cycle after the last one was read. The sample tick (gateway.loop) polls and
checks no samples from :data:`QUIET_BEFORE_REQUEST_NS` before that until
:data:`QUIET_AFTER_DUE_NS` after: a check it started then would still run when the
request's last byte came (in the ten-minute controller-view run of docs/benchmarks.md 217
responses over 1 ms had waited behind the tick's sample check). The window's start is the
cut-off (:meth:`NextRequest.cutoff_ns`): the samples are polled and checked once more
then, and the request is answered with the latest of them; the slack checks the rest after
the reply. The window is wide because the prediction starts from when the last request was
read, which may itself have been late.
"""

from __future__ import annotations

#: the quiet window around the next request's due time (monotonic ns before and after)
QUIET_BEFORE_REQUEST_NS = 2_500_000
QUIET_AFTER_DUE_NS = 1_000_000


class NextRequest:
    """The due time of the next request (monotonic ns; 0: not known). Only in
    ``wall_clock``: lockstep cycles keep no wall-clock grid."""

    def __init__(self, wall_clock: bool = True) -> None:
        self.wall_clock = wall_clock
        self.due_ns = 0

    def replied(self, read_ns: int, cycle_us: int) -> None:
        """A request read at ``read_ns`` was answered; the session's cycle is ``cycle_us``."""
        if self.wall_clock:
            self.due_ns = read_ns + cycle_us * 1000

    def reset(self) -> None:
        """No session: nothing is due."""
        self.due_ns = 0

    def cutoff_ns(self) -> int:
        """When the next request's quiet window starts (monotonic ns; 0: not known)."""
        return self.due_ns - QUIET_BEFORE_REQUEST_NS if self.due_ns else 0

    def due_soon(self, now_ns: int) -> bool:
        """Whether ``now_ns`` is inside the quiet window of the next request."""
        if not self.due_ns:
            return False
        ahead = self.due_ns - now_ns
        return -QUIET_AFTER_DUE_NS <= ahead <= QUIET_BEFORE_REQUEST_NS

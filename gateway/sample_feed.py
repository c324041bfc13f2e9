"""When the gateway polls and checks its sensor samples (:mod:`gateway.intake` checks them).

Wall clock: only between requests, never on the reply path. In the slack after each reply
(:meth:`SampleFeed.drain`), at the loop's sample tick unless the next request is due soon
(:meth:`SampleFeed.tick`; the quiet window of :mod:`gateway.next_request`), and once more at
that window's start, the cut-off (:meth:`SampleFeed.arm_cutoff`, after each reply). A
request is answered with the latest sample checked by then
(:meth:`gateway.intake.SampleIntake.latest_valid`): a sample that arrives after the cut-off
serves the request after, up to the window's lead (gateway.next_request) later than it
could have, and no number of samples can make a reply wait for their checks: the cut-off
checks only the newest sample of each source (:meth:`SampleFeed.cut`), a drain in the
window runs one slice (:data:`gateway.slack.SLICE_BUDGET_NS`), and what they leave is
checked after the reply.
When a session starts, the samples are polled and checked at once and the tick goes from
its idle period to its running one (gateway.loop), so the first request's sample is no
older than the tick's period. Lockstep: the request's own sample is waited for
(:class:`gateway.intake.LockstepWait`), so the loop polls and checks at once.

While a backlog waits (a check slice leaves samples queued, or more wait in Zenoh's queue
than a poll takes), each slice also checks the newest sample of each source ahead of it
(:meth:`gateway.intake.SampleIntake.ahead`, from the bus's ``newest``): a backlog that clears only
slowly (the checks barely faster than the probe) no longer leaves every request a sample
older than ``max_age_ms``, which had ended sessions for data loss.

Bounded: a poll takes at most :data:`gateway.telemetry.POLL_LIMIT` samples a source and
happens only while fewer than :data:`REFILL_BELOW` wait to be checked, so under a flood
the rest stays in Zenoh's bounded queue (its oldest overwritten) and the gateway's own
queue stays short.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, Protocol

from gateway.intake import SampleIntake
from gateway.next_request import NextRequest
from gateway.slack import SLICE_BUDGET_NS, Slack
from gateway.telemetry import POLL_LIMIT, SensorMessage

if TYPE_CHECKING:
    from gateway.correction import Measurement

#: poll only while fewer samples than this wait to be checked (one poll's worth)
REFILL_BELOW = POLL_LIMIT
#: runs ``work`` after ``delay_s`` (s) under the loop's timer name ``name``
CallLater = Callable[[float, str, Callable[[], None]], object]


class SampleSource(Protocol):
    """What the feed takes samples from (:class:`gateway.telemetry.Telemetry`)."""

    def poll(self) -> Iterable[SensorMessage]:
        """The samples received since the last call, oldest first (a bounded number)."""

    def newest(self) -> Iterable[SensorMessage]:
        """Per source, the newest sample received, if no poll has taken it yet."""


class SampleFeed:
    """Polls the ``bus`` (None until Zenoh is up) into ``intake``; the checks run as
    ``slack`` items. ``active``: whether an ALTER session runs;
    ``propose``: given the latest checked sample at the cut-off, to compute the next reply
    ahead (its sample is then known)."""

    def __init__(
        self,
        intake: SampleIntake,
        bus: Callable[[], SampleSource | None],
        slack: Slack,
        next_request: NextRequest,
        call_later: CallLater,
        active: Callable[[], bool],
        propose: Callable[[Measurement | None], None],
    ) -> None:
        self.intake, self.bus, self.slack = intake, bus, slack
        self.next_request, self.call_later, self.active = next_request, call_later, active
        self._propose = propose
        self._tick: Any = None  # the loop's next sample tick (a timer handle) and its work
        self._tick_work: Callable[[], None] | None = None

    def next_tick(self, delay_s: float, work: Callable[[], None]) -> None:
        """Arm the loop's sample tick ``work`` in ``delay_s`` (s)."""
        self._tick, self._tick_work = self.call_later(delay_s, "sample_tick", work), work

    def session_started(self, period_s: float) -> None:
        """ALTER started: poll and check now, and tick every ``period_s`` from now (the
        idle tick's period would leave the first request's sample up to that old)."""
        self.slack.add(self.drain)
        if self._tick is not None and self._tick_work is not None:
            self._tick.cancel()
            self.next_tick(period_s, self._tick_work)

    def poll(self) -> None:
        """Queue what the source received since the last poll (nothing checked), unless
        :data:`REFILL_BELOW` samples or more already wait."""
        self._poll(self.bus())

    def _poll(self, bus: SampleSource | None) -> None:
        if bus is not None and len(self.intake) < REFILL_BELOW:
            self.intake.take(bus.poll())

    def drain(self) -> bool:
        """Poll, then check and record the queue for one slice, and the newest samples
        ahead of what is left; True while more is left, except in the next request's quiet
        window: the rest then waits for the reply (which queues this again), so the checks
        never run into the request."""
        bus = self.bus()
        self._poll(bus)
        more = self.intake.drain(SLICE_BUDGET_NS)
        # at most one check a source; lockstep serves each request its own cycle's sample
        if bus is not None and self.next_request.wall_clock:
            self.intake.ahead(bus.newest())
        return more and not self.next_request.due_soon(time.monotonic_ns())

    def tick(self, now_ns: int, at_once: bool) -> None:
        """The loop's sample tick (monotonic ``now_ns``): with ``at_once`` (no session, or
        a lockstep request waiting) poll and check now; else a check in the slack, unless
        the next request is due soon."""
        if at_once:
            self.poll()
            self.intake.drain()
        elif not self.next_request.due_soon(now_ns):
            self.slack.add(self.drain)

    def arm_cutoff(self) -> None:
        """After a reply: poll and check once more when the next request's quiet window
        starts (wall clock; lockstep keeps no due time)."""
        at_ns = self.next_request.cutoff_ns()
        if at_ns:
            self.call_later(max(0.0, (at_ns - time.monotonic_ns()) / 1e9), "cutoff", self.cutoff)

    def cutoff(self) -> None:
        if self.active():
            self.slack.add_urgent(self.cut)

    def cut(self) -> None:
        """The cut-off's check, urgent work in the slack (gateway.slack): poll, check the
        newest sample of each source (:meth:`gateway.intake.SampleIntake.ahead`; the older
        ones wait for the drain after the reply), then hand the latest checked sample to
        ``propose``, fresh or not (the request decides whether it is used; nothing is
        counted here)."""
        bus = self.bus()
        self._poll(bus)
        if bus is not None:
            self.intake.ahead(bus.newest())
        self._propose(self.intake.latest())

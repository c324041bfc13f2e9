"""When the gateway polls and checks its sensor samples (:mod:`gateway.intake` checks them).

Wall clock: only between requests, never on the reply path. In the slack after each reply
(:meth:`SampleFeed.drain`), at the loop's sample tick unless the next request is due soon
(:meth:`SampleFeed.tick`; the quiet window of :mod:`gateway.next_request`), and once more at
that window's start, the cut-off (:meth:`SampleFeed.arm_cutoff`, after each reply). A
request is answered with the latest sample checked by then
(:meth:`gateway.intake.SampleIntake.latest_valid`): a sample that arrives after the cut-off
serves the next request, about 2.5 ms later than it could have, and no number of samples
can make a reply wait for their checks. Lockstep: the request's own sample is waited for
(:class:`gateway.intake.LockstepWait`), so the loop polls and checks at once.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

from gateway.intake import SampleIntake
from gateway.next_request import NextRequest
from gateway.slack import SLICE_BUDGET_NS, Slack
from gateway.telemetry import SensorMessage

#: runs ``work`` after ``delay_s`` (s) under the loop's timer name ``name``
CallLater = Callable[[float, str, Callable[[], None]], object]


class SampleFeed:
    """Polls ``source`` (the samples received since its last call) into ``intake``; the
    checks run as ``slack`` items. ``active``: whether an ALTER session runs."""

    def __init__(
        self,
        intake: SampleIntake,
        source: Callable[[], Iterable[SensorMessage]],
        slack: Slack,
        next_request: NextRequest,
        call_later: CallLater,
        active: Callable[[], bool],
    ) -> None:
        self.intake, self.source, self.slack = intake, source, slack
        self.next_request, self.call_later, self.active = next_request, call_later, active

    def poll(self) -> None:
        """Queue what the source received since the last poll (nothing checked)."""
        self.intake.take(self.source())

    def drain(self) -> bool:
        """Poll, then check and record the queue for one slice; True while more is left."""
        self.poll()
        return self.intake.drain(SLICE_BUDGET_NS)

    def tick(self, now_ns: int) -> None:
        """The loop's sample tick while a session runs: a check, unless the next request is
        due soon (monotonic ``now_ns``)."""
        if not self.next_request.due_soon(now_ns):
            self.slack.add(self.drain)

    def arm_cutoff(self) -> None:
        """After a reply: poll and check once more when the next request's quiet window
        starts (wall clock; lockstep keeps no due time)."""
        at_ns = self.next_request.cutoff_ns()
        if at_ns:
            self.call_later(max(0.0, (at_ns - time.monotonic_ns()) / 1e9), "cutoff", self.cutoff)

    def cutoff(self) -> None:
        if self.active():
            self.slack.add(self.drain)

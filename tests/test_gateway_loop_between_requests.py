"""What the loop does between requests so that a request's reply does not (gateway/loop.py):
while ALTER runs, the sample tick checks the samples it polls (gateway/intake.py), so a
request only tests the freshness of the latest valid one (no sample checked twice, none
on the reply path); and the link's timer is armed for the earliest time the link has work, kept
when that time moves later (as each reply moves the REP timer), re-armed when earlier."""

from __future__ import annotations

import asyncio
import time

from gateway.config import build_config
from gateway.loop import Gateway
from gateway.telemetry import SensorMessage
from tests.test_gateway_intake import KEY, _sample


class Bus:
    """The telemetry the tick talks to: samples to hand out, nothing to serve."""

    def __init__(self) -> None:
        self.waiting: list[SensorMessage] = []

    def poll(self) -> list[SensorMessage]:
        out, self.waiting = self.waiting, []
        return out

    def newest(self) -> list[SensorMessage]:
        return []  # a poll takes everything

    def serve(self) -> None:
        pass


def test_samples_polled_between_requests_are_checked_before_the_next_request() -> None:
    gw = Gateway(build_config({"port": "mem"}))
    gw._loop, gw._stop = asyncio.new_event_loop(), asyncio.Event()
    try:
        gw.books.telemetry = bus = Bus()
        gw.session.alter = object()  # type: ignore[assignment]  # ALTER runs
        now = time.monotonic_ns()
        bus.waiting = [
            SensorMessage(KEY, _sample(seq), now, time.time_ns(), None, None, None, 300)
            for seq in (1, 2, 3)
        ]
        gw._sample_tick()
        gw.slack.run_all()
        gate = gw.intake.gate
        assert len(gw.intake) == 0 and gate.accepted == 3 and gate.latest.seq == 3

        def checked_on_the_reply_path(message):
            raise AssertionError(f"sample {message} checked again")

        gate.offer = checked_on_the_reply_path  # type: ignore[method-assign]
        chosen = gw.intake.latest_valid(time.monotonic_ns(), gw._max_age_ns)
        assert chosen is not None and chosen.seq == 3
    finally:
        gw._loop.close()


def test_the_link_timer_is_kept_when_the_link_is_due_later_and_moved_when_earlier() -> None:
    gw = Gateway(build_config({"port": "mem"}))
    gw._loop = asyncio.new_event_loop()
    try:
        link = gw.session.link
        gw.session.start(time.monotonic())  # STRT, repeated after start_timeout
        gw._flush()
        first = gw._timer
        assert first is not None and gw._timer_due == link.next_deadline()
        link._timer = link.next_deadline() + 0.5  # later: the armed timer fires first
        gw._flush()
        assert gw._timer is first and not first.cancelled()
        link._timer = gw._timer_due - 0.2  # earlier: armed anew
        gw._flush()
        assert first.cancelled() and gw._timer is not first
        assert gw._timer_due == link.next_deadline()
        gw._tick()  # early: nothing is due yet, and it is armed again
        assert gw._timer is not None and gw._timer_due == link.next_deadline()
    finally:
        gw._loop.close()

"""While ALTER runs, the loop's sample tick checks the samples it polls between requests
(gateway/loop.py, gateway/intake.py), so a request whose samples came earlier in the cycle
only tests the freshness of the latest valid one: no sample is checked twice, none on the
reply path that a tick could have checked."""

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
        chosen = gw.intake.newest_valid(time.monotonic_ns(), gw._max_age_ns)
        assert chosen is not None and chosen.seq == 3
    finally:
        gw._loop.close()

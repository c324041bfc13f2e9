"""The gateway's sample tick leaves the sample checks alone just before a request is due
(gateway.next_request): a check started then would still run when the
request's last byte came, and the request would wait for it. Driven in-process through the
reply-path bench's harness (a real Gateway, an in-memory line, a wall-clock session)."""

from __future__ import annotations

import asyncio
import time

from bench.bench_reply_path import _harness
from bench.gateway_rig import steady_sample
from gateway.next_request import QUIET_BEFORE_REQUEST_NS
from gateway.telemetry import SensorMessage

KEY = "valter/puma/sensor/ultrasound/ultrasound0"


def _queued_after_tick(gw, due_in_ns: int) -> list[str | None]:
    gw.next_request.due_ns = time.monotonic_ns() + due_in_ns
    gw._sample_tick()
    names = []
    while gw.slack.pending:
        names.append(gw.slack.next_name())
        gw.slack.run_one()
    return names


def test_the_sample_tick_checks_samples_except_just_before_a_request() -> None:
    gw, one, _ = _harness(28_000, late_samples=True)
    gw._stop = asyncio.Event()
    for cycle in range(1, 30):
        one(cycle)
    assert gw.next_request.due_ns > 0  # each reply sets when the next request is due
    seq = 1000

    def samples() -> None:
        nonlocal seq
        for _ in range(3):
            seq += 1
            data = steady_sample(seq)
            now_ns, wall_ns = time.monotonic_ns(), time.time_ns()
            gw.intake.take([SensorMessage(KEY, data, now_ns, wall_ns, None, None, None, len(data))])

    samples()
    assert "_drain" in _queued_after_tick(gw, 10 * QUIET_BEFORE_REQUEST_NS)
    assert len(gw.intake) == 0
    samples()
    assert "_drain" not in _queued_after_tick(gw, QUIET_BEFORE_REQUEST_NS // 2)
    assert len(gw.intake) == 3  # left for the reply path and the slack after the reply
    gw._loop.close()

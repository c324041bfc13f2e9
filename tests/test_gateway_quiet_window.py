"""The gateway's samples in wall-clock mode (gateway.loop, gateway.next_request): polled and
checked between requests, never on the reply path. The sample tick leaves them alone in the
next request's quiet window (a check started then would still run when the request's last
byte came, and the request would wait for it); the window's start is the cut-off, where they
are polled and checked once more, and a request is answered with the latest sample checked
by then. Driven in-process through the reply-path bench's harness (a real Gateway, an
in-memory line, a wall-clock session)."""

from __future__ import annotations

import asyncio
import time

from bench.bench_reply_path import _harness
from bench.gateway_rig import steady_sample
from gateway.next_request import QUIET_BEFORE_REQUEST_NS
from gateway.telemetry import SensorMessage

KEY = "valter/puma/sensor/ultrasound/ultrasound0"


class Bus:
    """The telemetry the loop polls: samples published since the last poll."""

    def __init__(self) -> None:
        self.waiting: list[SensorMessage] = []
        self.seq = 1000

    def arrive(self, n: int = 3) -> None:
        for _ in range(n):
            self.seq += 1
            data = steady_sample(self.seq)
            now_ns, wall_ns = time.monotonic_ns(), time.time_ns()
            self.waiting.append(
                SensorMessage(KEY, data, now_ns, wall_ns, None, None, None, len(data))
            )

    def poll(self) -> list[SensorMessage]:
        out, self.waiting = self.waiting, []
        return out

    def newest(self) -> list[SensorMessage]:
        return []  # a poll takes everything: nothing is left behind it

    def serve(self) -> None:
        pass

    def publish(self, state) -> None:
        pass


def _settle(gw) -> list[str | None]:
    names = []
    while gw.slack.pending:
        names.append(gw.slack.next_name())
        gw.slack.run_one()
    return names


def _gateway():
    gw, one, _ = _harness(28_000)
    gw._stop = asyncio.Event()
    for cycle in range(1, 30):
        one(cycle)
    assert gw.next_request.due_ns > 0  # each reply sets when the next request is due
    gw.books.telemetry = bus = Bus()
    return gw, bus, one


def test_the_sample_tick_checks_samples_except_just_before_a_request() -> None:
    gw, bus, _one = _gateway()
    try:
        bus.arrive()
        gw.next_request.due_ns = time.monotonic_ns() + 10 * QUIET_BEFORE_REQUEST_NS
        gw._sample_tick()
        assert "drain" in _settle(gw)
        assert gw.intake.gate.latest.seq == bus.seq and not bus.waiting
        bus.arrive()
        gw.next_request.due_ns = time.monotonic_ns() + QUIET_BEFORE_REQUEST_NS // 2
        gw._sample_tick()
        assert "drain" not in _settle(gw)
        assert len(bus.waiting) == 3  # not even polled: they wait for the slack after the reply
    finally:
        gw._loop.close()


def test_a_request_is_answered_with_the_latest_sample_checked_before_it() -> None:
    """Samples that came before the cut-off are polled there and the newest is checked
    ahead of the others, so it serves the request; those after the cut-off are not polled
    before the request: they serve the next one. The rest is checked after the reply."""
    gw, bus, one = _gateway()
    try:
        cut, seen = gw.samples.cut, []

        def cut_between_arrivals() -> None:
            bus.arrive()  # before the cut-off: polled there, the newest checked at once
            seen.append(bus.seq)
            cut()
            bus.arrive()  # after the cut-off: for the next request

        gw.samples.cut = cut_between_arrivals
        chosen = []
        answer = gw._answer

        def spy(request, read_ns, m, extra):
            chosen.append((m.seq, len(bus.waiting)))
            answer(request, read_ns, m, extra)

        gw._answer = spy
        accepted = gw.intake.gate.accepted
        one(30)  # three samples checked, the cut-off, the request, its reply, the slack after it
        assert chosen == [(seen[0], 3)]
        assert gw.intake.gate.accepted == accepted + 9 and not bus.waiting  # the slack's
    finally:
        gw._loop.close()


def test_the_cutoff_is_armed_at_the_quiet_window_start_after_each_reply() -> None:
    gw, _bus, one = _gateway()
    try:
        gw.slack.run_one = _recording(gw.slack.run_one, names := [])
        one(30)
        assert "arm_cutoff" in names
        due = gw.next_request.due_ns
        assert gw.next_request.cutoff_ns() == due - QUIET_BEFORE_REQUEST_NS
        timers = [h for h in gw._loop._scheduled if not h.cancelled()]
        cutoffs = [h for h in timers if "cutoff" in repr(h._args)]
        assert len(cutoffs) == 30  # one per reply (the harness runs no loop to fire them)
        fire_ns = max(h.when() for h in cutoffs) * 1e9
        assert abs(fire_ns - (due - QUIET_BEFORE_REQUEST_NS)) < 1e6
    finally:
        gw._loop.close()


def _recording(run_one, names: list):
    def run() -> None:
        names.append(run.slack.next_name())
        run_one()

    run.slack = run_one.__self__
    return run

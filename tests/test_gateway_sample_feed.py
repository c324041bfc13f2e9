"""The sample feed (gateway/sample_feed.py, docs/gateway.md "Sample choice"), from a
review of it: a flood stays in Zenoh's bounded FIFO, the first request of a session gets a
sample polled after ALTER_START, and the cut-off polls and checks when it fires (and not
once the session is over). Driven in-process like tests/test_gateway_quiet_window.py."""

from __future__ import annotations

import asyncio
import inspect
import time

from bench.bench_reply_path import _harness
from gateway.config import build_config
from gateway.loop import Gateway
from gateway.telemetry import POLL_LIMIT, SensorMessage
from tests.test_gateway_intake import KEY, Verdict, _sample
from tests.test_gateway_quiet_window import Bus
from valter import protocol
from valter.protocol import CycleRequest


class Flood:
    """A Zenoh FIFO that always has more: each poll hands out POLL_LIMIT fresh samples
    (what Telemetry.poll returns under a flood on an accepted key)."""

    def __init__(self) -> None:
        self.seq = 0
        self.polls = 0

    def poll(self) -> list[SensorMessage]:
        self.polls += 1
        out = []
        for _ in range(POLL_LIMIT):
            self.seq += 1
            data = _sample(self.seq)
            out.append(
                SensorMessage(KEY, data, time.monotonic_ns(), time.time_ns(), None, None, b"x",
                              len(data))
            )  # fmt: skip
        return out

    def newest(self) -> list[SensorMessage]:
        return []  # its samples are all alike: the one behind the flood changes nothing


class SlowVerifier:
    """A signature check that takes 40 us (valter's HMAC check plus the gate's parse cost
    about 43 us a sample here: /tmp/review_cost.py); refuses everything (a forged flood)."""

    def verify(self, key_expr, payload, attachment, now_ns) -> Verdict:
        end = time.perf_counter_ns() + 40_000
        while time.perf_counter_ns() < end:
            pass
        return Verdict(False, "bad_signature")


def test_a_sample_flood_stays_in_zenohs_bounded_fifo_not_in_the_gateways_inbox() -> None:
    """Telemetry.poll: 'a flood stays in Zenoh's FIFO (whose back-pressure then applies)'.
    SampleFeed.drain polls POLL_LIMIT more on every slice it re-queues itself for,
    but checks only about a dozen in that slice: the Python deque grows without bound."""
    gw = Gateway(build_config({"port": "mem"}), SlowVerifier())
    gw._loop, gw._stop = asyncio.new_event_loop(), asyncio.Event()
    try:
        gw.books.telemetry = flood = Flood()
        gw.session.alter = object()  # type: ignore[assignment]  # ALTER runs
        gw.slack.add(gw.samples.drain)
        for _ in range(300):  # 300 slack turns, about 0.15 s of loop time
            gw.slack.run_one()
        assert len(gw.intake) <= 4 * POLL_LIMIT, (
            f"{len(gw.intake)} samples queued in the gateway after {flood.polls} polls"
        )
    finally:
        gw._loop.close()


def test_the_first_request_of_a_session_gets_a_sample_polled_after_alter_start() -> None:
    """docs/gateway.md: samples are polled and checked 'at the 5 ms sample tick except in
    the next request's quiet window', so a sample is 'at most about 2.5 ms older than it
    could be'. At ALTER_START the tick is on its idle period (50 ms) and nothing else polls
    before the first reply: the first request is answered with the sample the last idle
    tick checked, tens of ms old, while a 1 kHz sensor has published ~28 newer ones."""
    gw, one, _ = _harness(28_000)  # a session runs; its requests are answered
    for cycle in range(1, 5):
        one(cycle)
    closure = inspect.getclosurevars(one).nonlocals
    ctl, q = closure["ctl"], closure["q"]
    loop = gw._loop
    gw._stop = asyncio.Event()
    gw.books.telemetry = bus = Bus()
    try:
        ctl.send(protocol.AlterEnd(4, protocol.EndReason.PROGRAM).encode(), 0.0)
        gw._on_data(ctl.data_to_send(), time.monotonic_ns())
        assert gw.session.alter is None
        loop.run_until_complete(asyncio.sleep(0.03))  # the last session's cut-offs fire
        bus.arrive(3)
        gw._sample_tick()  # the last idle tick before ALTER_START: next one in 50 ms
        gw.slack.run_all()
        idle_seq = gw.intake.gate.latest.seq
        ctl.send(protocol.AlterStart(protocol.AlterMode(3), cycle_us=28_000).encode(), 0.0)
        gw._on_data(ctl.data_to_send(), time.monotonic_ns())
        assert gw.session.alter is not None

        def sensor() -> None:  # a 1 kHz probe
            bus.arrive(1)
            loop.call_later(0.001, sensor)

        sensor()
        loop.run_until_complete(asyncio.sleep(0.028))  # one cycle to the first request
        chosen = []
        answer = gw._answer

        def spy(request, read_ns, m, extra):
            chosen.append(m)
            answer(request, read_ns, m, extra)

        gw._answer = spy
        ctl.send(CycleRequest(1, first_joint=2, joints=(q[2], q[3])).encode(), 0.0)
        gw._on_data(ctl.data_to_send(), time.monotonic_ns())
        (m,) = chosen
        age_ms = (time.monotonic_ns() - m.mono_ns) / 1e6 if m is not None else None
        assert m is not None and m.seq > idle_seq, (
            f"first request answered with seq {m and m.seq} ({age_ms} ms old), the idle"
            f" tick's; newest published {bus.seq}, {len(bus.waiting)} never polled"
        )
    finally:
        loop.close()


def test_the_cutoff_polls_and_checks_at_the_quiet_windows_start_and_not_after_the_session(
    monkeypatch,
) -> None:
    """Each reply arms the cut-off; when it fires, the samples that came are polled and
    checked (so the request after it uses them), and not once ALTER is over. No test in
    the change fired a cut-off: making SampleFeed.cutoff a no-op left them all green."""
    from gateway.next_request import QUIET_BEFORE_REQUEST_NS

    # the one-slice rule is the next test's; here a loaded machine's slow first checks
    # (three in over 0.5 ms, seen once under two workers) must not leave a sample over
    monkeypatch.setattr("gateway.sample_feed.SLICE_BUDGET_NS", 10**9)

    gw = Gateway(build_config({"port": "mem"}))
    gw._loop, gw._stop = loop, _ = asyncio.new_event_loop(), asyncio.Event()
    try:
        gw.books.telemetry = bus = Bus()
        gw.session.alter = object()  # type: ignore[assignment]  # ALTER runs
        for ended in (False, True):
            gw.next_request.due_ns = time.monotonic_ns() + QUIET_BEFORE_REQUEST_NS + 3_000_000
            gw.samples.arm_cutoff()
            bus.arrive(3)
            if ended:
                gw.session.alter = None
            loop.run_until_complete(asyncio.sleep(0.010))
            if ended:
                assert len(bus.waiting) == 3  # the session is over: nothing polled
            else:
                assert not bus.waiting and gw.intake.gate.latest.seq == bus.seq
    finally:
        loop.close()


def test_the_cutoff_checks_one_sample_and_a_drain_in_the_quiet_window_one_slice() -> None:
    """docs/gateway.md: no number of samples can make a reply wait for their checks. Under
    a flood the cut-off's drain had more than a slice of work, and its slices ran on into
    the request's arrival (up to 4.4 ms in the controller-view bench). The cut-off now
    checks only the newest sample of each source and proposes the next reply, as one
    item; a drain in the window runs one slice and leaves the rest for after the reply;
    outside it the drain goes on slice by slice."""
    gw = Gateway(build_config({"port": "mem"}), SlowVerifier())
    gw._loop, gw._stop = asyncio.new_event_loop(), asyncio.Event()
    try:
        batch = Flood().poll()  # built once: signing 64 samples takes milliseconds
        gw.books.telemetry = type(
            "Fifo", (), {"poll": staticmethod(lambda: list(batch)), "newest": staticmethod(list)}
        )
        gw.session.alter = object()  # type: ignore[assignment]  # ALTER runs
        gw.next_request.due_ns = time.monotonic_ns() + 10_000_000_000  # the window open
        gw.next_request.before_ns = 20_000_000_000
        checked = sum(gw.intake.gate.rejected.values())
        gw.samples.cutoff()
        assert gw.slack.next_name() == "cut"
        gw.slack.run_one()
        assert sum(gw.intake.gate.rejected.values()) == checked + 1  # the newest, no more
        assert len(gw.intake) == POLL_LIMIT  # the rest waits for the drain
        gw.slack.add(gw.samples.drain)
        gw.slack.run_one()
        assert 0 < len(gw.intake) < POLL_LIMIT, "the flood fitted in one slice: proves nothing"
        assert gw.slack.pending == 0, f"{gw.slack.next_name()} queued inside the quiet window"
        gw.next_request.due_ns = 0  # no request due
        gw.slack.add(gw.samples.drain)
        gw.slack.run_one()
        assert gw.slack.pending == 1, "outside the window the drain stopped with work left"
    finally:
        gw._loop.close()

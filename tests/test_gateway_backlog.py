"""A backlog of samples, written from docs/gateway.md ("Sample choice"): while it is
checked oldest first, each slice also checks the newest sample of each source ahead of it,
so the requests are served fresh samples; every sample the loop takes is still checked,
counted and recorded once. Driven in-process like tests/test_gateway_sample_feed.py, with
a fake Zenoh queue (and the ring of one beside it) holding 300 samples 100-400 ms old."""

from __future__ import annotations

import asyncio
import time
from contextlib import contextmanager

import pytest

from gateway.config import build_config
from gateway.loop import Gateway
from gateway.telemetry import POLL_LIMIT, SensorMessage
from tests.test_gateway_intake import KEY, _sample

MAX_AGE_NS = 60_000_000  # the default max_age_ms


def _message(seq: int, age_ms: float) -> SensorMessage:
    data = _sample(seq, time.monotonic_ns() - int(age_ms * 1e6))
    return SensorMessage(
        KEY, data, time.monotonic_ns(), time.time_ns(), None, None, None, len(data)
    )


class Backlogged:
    """Zenoh's queue on one source with a backlog, and the ring of one beside it (what
    Telemetry.poll and Telemetry.newest return): ``arrive`` adds a fresh sample to both."""

    def __init__(self, old: int) -> None:
        self.fifo = [_message(k, 400.0 - k) for k in range(1, old + 1)]
        self.ring: SensorMessage | None = self.fifo[-1]
        self.seq = old
        self.queries: dict = {}

    def arrive(self) -> None:
        self.seq += 1
        self.ring = _message(self.seq, 0.0)
        self.fifo.append(self.ring)

    def poll(self) -> list[SensorMessage]:
        out, self.fifo = self.fifo[:POLL_LIMIT], self.fifo[POLL_LIMIT:]
        return out

    def newest(self) -> list[SensorMessage]:
        ring, self.ring = self.ring, None
        return [ring] if ring is not None and ring in self.fifo else []

    def serve(self) -> None:
        pass

    def refusals(self) -> dict:
        return {}


def test_a_backlog_serves_fresh_samples_and_loses_none(monkeypatch) -> None:
    monkeypatch.setattr("gateway.sample_feed.SLICE_BUDGET_NS", 1)  # one check a slice
    recorded: list[tuple[int, str]] = []
    gw = Gateway(build_config({"port": "mem"}))
    gw.intake.record = lambda message, verdict: recorded.append((message.data, verdict))
    gw._loop, gw._stop = asyncio.new_event_loop(), asyncio.Event()
    try:
        gw.books.telemetry = bus = Backlogged(300)
        gw.session.alter = object()  # type: ignore[assignment]  # ALTER runs
        served = []
        for _ in range(40):  # a 1 kHz probe, one slice of checks per new sample
            bus.arrive()
            gw.slack.add(gw.samples.drain)
            gw.slack.run_one()
            m = gw.intake.latest_valid(time.monotonic_ns(), MAX_AGE_NS)
            served.append(None if m is None else m.seq)
        assert None not in served, f"a request found no fresh sample: {served}"
        assert served == sorted(served) and served[-1] == bus.seq  # the newest, each time
        while gw.slack.pending or len(gw.intake) or bus.fifo:  # the backlog clears
            gw.slack.add(gw.samples.drain)
            gw.slack.run_one()
        sent = bus.seq
        assert gw.intake.gate.accepted == sent
        assert len(recorded) == sent and len(set(recorded)) == sent  # each once
        assert all(verdict == "accepted" for _, verdict in recorded)
        assert gw.summary()["samples_checked_ahead"] >= 40
    finally:
        gw._loop.close()


@contextmanager
def _linked(wake=None):
    """A gateway's Telemetry on real Zenoh (loopback, one source, its lockstep ``wake``)
    and a probe's publisher on its sample key (congestion control BLOCK, as the plugins
    publish), linked."""
    import zenoh

    from gateway.telemetry import Telemetry
    from valter.bus import GatewayStatus, free_port, loopback_config

    port = free_port()
    gateway_side = zenoh.open(loopback_config(port))
    probe = zenoh.open(loopback_config(None, [port]))
    status = GatewayStatus(
        robot="puma", stamp_ns=0, state="idle", uptime_s=0.0, cycles=0, counters={}, message=""
    )
    telemetry = Telemetry(
        gateway_side, "puma", ("ultrasound/ultrasound0",), lambda: status, time.monotonic(),
        lambda seen: None, wake,
    )  # fmt: skip
    publisher = probe.declare_publisher(KEY, congestion_control=zenoh.CongestionControl.BLOCK)
    time.sleep(0.5)  # the link
    try:
        yield telemetry, publisher
    finally:
        publisher.undeclare()
        telemetry.close()
        probe.close()
        gateway_side.close()


@pytest.fixture
def bus():
    """:func:`_linked`, closed after the test."""
    with _linked() as linked:
        yield linked


def test_a_loop_a_whole_queue_behind_still_finds_the_newest_sample(monkeypatch) -> None:
    """gateway/telemetry.py, "Samples": a loop that polls nothing while more samples come
    than a source's queue holds (here 16) still finds the newest one (the ring of one beside
    the queue is not held up), and its queue holds the newest 16, the older overwritten.
    With a FIFO the ring of one stopped at the 16th sample and every request found it
    stale, so the hold limit ended ALTER."""
    monkeypatch.setattr("gateway.telemetry.SAMPLE_QUEUE", 16)
    with _linked() as (telemetry, publisher):
        sent = [_sample(k) for k in range(1, 201)]
        for data in sent:
            publisher.put(data)
        deadline = time.monotonic() + 10.0
        newest: list[SensorMessage] = []
        while time.monotonic() < deadline and [m.data for m in newest] != [sent[-1]]:
            time.sleep(0.1)
            newest = telemetry.newest() or newest
        assert [m.data for m in newest] == [sent[-1]], "the newest sample never came"
        queued = telemetry.poll(limit=1000)
        assert [m.data for m in queued] == sent[-16:]


def test_telemetry_newest_is_the_newest_sample_a_poll_has_not_taken(bus) -> None:
    """gateway/telemetry.py, "Newest sample", on real Zenoh: with 100 samples waiting and a
    poll taking 64, the newest is the 100th; once a poll has taken it, there is none."""
    telemetry, publisher = bus
    sent = [_sample(k) for k in range(1, 101)]
    for data in sent:
        publisher.put(data)
    deadline = time.monotonic() + 10.0
    taken = telemetry.poll(limit=64)
    while len(taken) < 64 and time.monotonic() < deadline:
        time.sleep(0.05)
        taken += telemetry.poll(limit=64 - len(taken))
    assert [m.data for m in taken] == sent[:64]
    time.sleep(0.3)  # the rest has arrived
    newest = telemetry.newest()
    assert [m.data for m in newest] == [sent[-1]]
    assert telemetry.newest() == []  # a ring of one, emptied by the call
    rest = telemetry.poll()
    assert [m.data for m in rest] == sent[64:]
    publisher.put(extra := _sample(101))
    time.sleep(0.3)
    assert [m.data for m in telemetry.poll()] == [extra]
    assert telemetry.newest() == []  # the poll took it: its copy is not waiting


def test_a_forged_copy_checked_ahead_does_not_hide_the_genuine_sample() -> None:
    """Two copies are one sample only when key, payload, attachment and size are equal
    (docs/gateway.md): a copy of a genuine payload with a forged attachment, checked ahead
    and refused, must not make the genuine one queued before it skip its check."""
    from gateway.intake import SampleIntake
    from gateway.safety import SampleGate
    from tests.test_gateway_intake import Verdict

    class Verifier:
        def verify(self, key_expr, payload, attachment, now_ns) -> Verdict:
            return Verdict(attachment == b"good", "" if attachment == b"good" else "bad_signature")

    recorded: list[tuple[bytes | None, str]] = []
    intake = SampleIntake(
        SampleGate.from_config(build_config({"port": "mem"})),
        Verifier(),
        lambda message, verdict: recorded.append((message.attachment, verdict)),
    )
    data = _sample(1)
    now, wall = time.monotonic_ns(), time.time_ns()
    genuine = SensorMessage(KEY, data, now, wall, None, None, b"good", len(data))
    forged = SensorMessage(KEY, data, now, wall, None, None, b"forged", len(data))
    intake.take([genuine])
    intake.ahead([forged])  # the newest in the ring: the forgery
    assert intake.drain() is False
    rejected = {k: n for k, n in intake.gate.rejected.items() if n}
    assert intake.gate.accepted == 1 and rejected == {"bad_signature": 1}
    assert sorted(recorded) == [(b"forged", "bad_signature"), (b"good", "accepted")]


def test_the_signature_window_covers_what_may_wait_behind_a_sample_checked_ahead() -> None:
    """The verifier tells seq numbers apart REPLAY_WINDOW below the highest accepted: more
    than Zenoh's FIFO and the gateway's queue can hold behind a sample checked ahead."""
    from gateway.sample_feed import REFILL_BELOW
    from gateway.telemetry import SAMPLE_QUEUE
    from valter.security.verify import REPLAY_WINDOW

    assert REPLAY_WINDOW > SAMPLE_QUEUE + REFILL_BELOW + POLL_LIMIT


def test_a_sample_that_comes_during_a_poll_is_stamped_when_it_is_taken(bus) -> None:
    """docs/gateway.md: a sample whose ``mono_ns`` is more than 5 ms ahead of the
    receiver's clock when it arrived is refused as ``future``. A sample published while
    a poll is under way (here: the poll is held up 20 ms in the first source's FIFO, as a
    vCPU taken away would) arrived after the poll began: its receive time is not earlier
    than its own ``mono_ns``."""
    telemetry, publisher = bus
    sent: list[int] = []

    class HeldUp:
        """The first source's FIFO, which publishes a sample stamped now 20 ms into the
        poll and gives it once it is there."""

        def __init__(self, fifo) -> None:
            self.fifo, self.done = fifo, False

        def try_recv(self):
            if self.done:
                return self.fifo.try_recv()
            self.done = True
            time.sleep(0.02)
            sent.append(time.monotonic_ns())
            publisher.put(_sample(1, mono_ns=sent[0]))
            deadline = time.monotonic() + 5.0
            while (sample := self.fifo.try_recv()) is None and time.monotonic() < deadline:
                time.sleep(0.001)
            return sample

    fifo = telemetry._subscribers[0]
    telemetry._subscribers[0] = HeldUp(fifo)
    try:
        taken = telemetry.poll()
    finally:
        telemetry._subscribers[0] = fifo
    assert len(taken) == 1
    assert taken[0].received_mono_ns >= sent[0]


def test_a_foreign_key_behind_the_genuine_sample_does_not_hide_it_from_the_check_ahead() -> None:
    """docs/gateway.md, "Sample choice": each slice checks the newest sample of each
    source ahead of the backlog. A sample on a key no source has (a wildcard put reaches
    the source's subscriber under its own key) queued after the source's newest one is
    refused as unknown_source, and the genuine one is still checked ahead."""
    from gateway.intake import SampleIntake
    from gateway.safety import SampleGate

    intake = SampleIntake(SampleGate.from_config(build_config({})))
    genuine = _message(7, age_ms=1.0)
    foreign = SensorMessage(
        "valter/puma/sensor/ultrasound/*", genuine.data, genuine.received_mono_ns,
        genuine.received_wall_ns, None, None, None, genuine.size,
    )  # fmt: skip
    intake.take([_message(6, age_ms=2.0), genuine, foreign])
    intake.ahead([])
    assert intake.gate.accepted == 1 and intake.gate.latest.seq == 7
    assert intake.gate.rejected["unknown_source"] == 1


def test_each_sample_wakes_a_lockstep_gateway_and_still_waits_to_be_polled() -> None:
    """gateway/loop.py, lockstep: Zenoh's thread calls the wake once a sample, so that a
    request waiting for its sample is checked at once; the sample itself stays queued for
    the loop's poll (nothing is decoded on Zenoh's thread)."""
    import threading

    woken = threading.Semaphore(0)
    with _linked(woken.release) as (telemetry, publisher):
        sent = [_sample(k) for k in range(1, 6)]
        for data in sent:
            publisher.put(data)
        assert all(woken.acquire(timeout=5.0) for _ in sent), "a sample did not wake"
        assert [m.data for m in telemetry.poll()] == sent

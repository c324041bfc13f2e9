"""The emulator's line: frame splitting, deterministic fault injection, byte pacing."""

from __future__ import annotations

import pytest

from emulator.faults import LineFaultRates, LineFaults, split_frames
from emulator.ports import OutputLine
from valter.protocol import AlterData, Link
from valter.protocol.ddcmp import DataFrame, ack, strt


class Sink:
    """Stands in for the port's write(): records each write and its time."""

    def __init__(self) -> None:
        self.writes: list[tuple[float, bytes]] = []
        self.now = 0.0

    def write(self, data: bytes) -> int:
        self.writes.append((self.now, bytes(data)))
        return len(data)


def stream() -> tuple[list[bytes], bytes]:
    frames = [
        strt().encode(),
        DataFrame(num=1, resp=0, data=AlterData(3, dx=1.5).encode()).encode(),
        ack(1).encode(),
        DataFrame(num=2, resp=1, data=bytes(300)).encode(),
    ]
    return frames, b"".join(frames)


def test_split_frames_recovers_the_frames_a_link_wrote():
    frames, data = stream()
    assert split_frames(data) == frames
    assert split_frames(b"") == []


def test_line_faults_are_deterministic_per_seed_and_counted():
    _, data = stream()
    rates = LineFaultRates(drop=0.2, corrupt=0.3, duplicate=0.2, delay=0.2, delay_s=0.05)
    runs = [LineFaults(rates, seed) for seed in (5, 5, 6)]
    outputs = [[f.apply(data * 20, 1.0) for _ in range(5)] for f in runs]
    assert outputs[0] == outputs[1] and outputs[0] != outputs[2]
    counts = runs[0].counts
    assert counts.frames == 400
    assert counts.dropped and counts.corrupted and counts.duplicated and counts.delayed
    pieces = [p for batch in outputs[0] for p in batch]
    assert len(pieces) == counts.frames - counts.dropped + counts.duplicated
    # a delay holds that frame and everything after it: release times never go back
    releases = [release for release, _ in pieces]
    assert releases == sorted(releases) and releases[-1] == pytest.approx(1.05)


def test_corruption_flips_exactly_one_bit():
    _, data = stream()
    faults = LineFaults(LineFaultRates(corrupt=1.0), seed=1)
    for (_, out), frame in zip(faults.apply(data, 0.0), split_frames(data), strict=True):
        diff = [a ^ b for a, b in zip(out, frame, strict=True)]
        assert sum(bin(d).count("1") for d in diff) == 1


def test_rates_outside_0_1_are_refused():
    with pytest.raises(ValueError, match=r"'drop' is 1\.5; allowed: finite number in \[0, 1\]"):
        LineFaultRates(drop=1.5)


def test_paced_line_hands_over_each_byte_after_its_wire_time():
    line = OutputLine(19200, paced=True)  # 0.5208 ms per byte
    sink = Sink()
    line.put(bytes(19), release=1.0)
    for step in range(80):
        sink.now = 1.0 + step * 0.0005
        line.pump(sink, sink.now)
    written = b"".join(d for _, d in sink.writes)
    assert written == bytes(19)
    last_time = sink.writes[-1][0]
    assert last_time == pytest.approx(1.0 + 19 * 10 / 19200, abs=0.0006)
    # never ahead of the line: after t seconds at most t * 1920 bytes
    total = 0
    for t, d in sink.writes:
        total += len(d)
        assert total <= (t - 1.0) * 1920 + 1e-6


def test_unpaced_line_writes_at_the_release_time():
    line = OutputLine(19200, paced=False)
    sink = Sink()
    line.put(b"abc", release=2.0)
    line.pump(sink, 1.9)
    assert sink.writes == [] and line.next_time() == 2.0
    sink.now = 2.0
    line.pump(sink, 2.0)
    assert sink.writes == [(2.0, b"abc")] and line.pending == 0


def test_link_output_survives_the_line_unchanged_without_faults():
    link = Link()
    link.start(0.0)
    data = link.data_to_send()
    assert LineFaults(LineFaultRates(), 0).apply(data, 3.0) == [(3.0, data)]


def test_lateness_summary_from_the_histogram():
    from emulator.clock import Lateness, LockstepClock

    lateness = Lateness(0.028)
    for ms in [0.2] * 98 + [5.0, 40.0]:
        lateness.record(ms / 1e3)
    summary = lateness.summary()
    assert summary["cycles"] == 100 and summary["late"] == 1
    assert summary["max_ms"] == 40.0 and summary["p99_ms"] == pytest.approx(5.1, abs=0.01)
    assert summary["mean_ms"] == pytest.approx((98 * 0.2 + 45) / 100, abs=1e-3)
    clock = LockstepClock(0.028)
    clock.advance(10)
    clock.idle_until(0.5)
    clock.advance(11)
    assert clock.now() == pytest.approx(11 * 0.028 + (0.5 - 0.28))

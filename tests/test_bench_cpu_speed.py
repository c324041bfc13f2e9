"""The CPU-speed section of docs/benchmarks.md (bench/bench_cpu_speed.py): a window over
1.5 times the CPU's 10th percentile is slow; the longest stretch counts consecutive slow
windows; the probe runs on the CPU it names and reads that CPU's steal time."""

from __future__ import annotations

import os

import pytest

from bench.bench_cpu_speed import probe, speed_of, steal_ms


def test_slow_windows_and_the_longest_stretch_of_them() -> None:
    ms = [10, 10, 20, 21, 10, 10, 10, 22, 10, 10, 14, 10]  # 14: under 1.5 x 10, not slow
    s = speed_of([m / 1e3 for m in ms])
    assert s.windows == 12 and s.fast_ms == pytest.approx(10.0)
    assert s.slow_share == pytest.approx(3 / 12) and s.longest_slow == 2
    assert s.p50_ms == pytest.approx(10.0) and s.p90_ms == pytest.approx(21.0)


def test_too_few_windows_for_a_10th_percentile_are_an_error_naming_them() -> None:
    with pytest.raises(ValueError, match="3 windows; at least 10"):
        speed_of([0.01, 0.02, 0.01])


def test_the_probe_runs_on_each_cpu_and_restores_the_affinity() -> None:
    before = os.sched_getaffinity(0)
    cpu = min(before)
    times, spacing, stolen = probe(cpu, 0.5)
    assert len(times) >= 1 and all(t > 0 for t in times) and spacing > 0.2
    assert stolen >= 0 and steal_ms(cpu) >= 0
    assert os.sched_getaffinity(0) == before

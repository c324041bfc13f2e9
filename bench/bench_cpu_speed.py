"""How fast this machine runs Python, window by window, on each CPU.

A host can be slow without stalling: on this project's VM a fixed piece of Python work
takes about twice as long for seconds at a time, while the stall monitors see no gap and
the kernel counts no steal time (the vCPU runs, only slower). Every figure of the other
wall-clock sections (the gateway's reply time, what its loop fits into a 4 ms cycle) moves
with it, so this section measures it beside them: each CPU in turn, the same work (dict
updates, the interpreter's own speed rather than numpy's) with :data:`PAUSE_S` between
windows, the best of two tries a window; a window over :data:`SLOW_FACTOR` times the CPU's
fast speed (its 10th percentile, of at least :data:`MIN_WINDOWS` windows) counts as slow.
The longest slow stretch is the longest run of slow windows times their mean spacing.
Steal: the kernel's count for that CPU over the probe (/proc/stat), in milliseconds.

``python -m bench cpu_speed`` (``--quick``: 5 s a CPU; else 30 s) rewrites this section of
docs/benchmarks.md, as every ``python -m bench`` run does.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

TITLE = "Python speed of each CPU over time (host slowdowns without a stall)"
#: the work of one try: this many dict updates (about 15-30 ms of Python here)
WORK_ITEMS = 50_000
#: the sleep between windows (s)
PAUSE_S = 0.2
#: a window this many times slower than the CPU's 10th percentile is slow
SLOW_FACTOR = 1.5
#: fewer windows give no 10th percentile worth the name
MIN_WINDOWS = 10


def work_s(items: int = WORK_ITEMS) -> float:
    """Seconds of one try of the fixed work."""
    t0 = time.perf_counter()
    d: dict[int, float] = {}
    for i in range(items):
        d[i % 1000] = d.get(i % 1000, 0.0) + i * 2.5
    return time.perf_counter() - t0


@dataclass(frozen=True)
class Speed:
    """One CPU's windows: the fast time (10th percentile), the median and the 90th
    percentile (ms); the share of slow windows; the longest run of them (windows)."""

    windows: int
    fast_ms: float
    p50_ms: float
    p90_ms: float
    slow_share: float
    longest_slow: int


def speed_of(times_s: Sequence[float]) -> Speed:
    """Summarise the windows' times (s, in the order taken)."""
    if len(times_s) < MIN_WINDOWS:
        raise ValueError(
            f"{len(times_s)} windows; at least {MIN_WINDOWS} are needed for a 10th percentile"
        )
    xs = sorted(times_s)
    fast = xs[len(xs) // 10]
    slow = [t > SLOW_FACTOR * fast for t in times_s]
    longest = run = 0
    for s in slow:
        run = run + 1 if s else 0
        longest = max(longest, run)
    return Speed(
        len(xs), 1e3 * fast, 1e3 * xs[len(xs) // 2], 1e3 * xs[9 * len(xs) // 10],
        sum(slow) / len(xs), longest,
    )  # fmt: skip


def steal_ms(cpu: int) -> float:
    """The kernel's steal time of ``cpu`` so far (ms; /proc/stat, USER_HZ ticks)."""
    for line in Path("/proc/stat").read_text().splitlines():
        fields = line.split()
        if fields[0] == f"cpu{cpu}":
            return 1e3 * int(fields[8]) / os.sysconf("SC_CLK_TCK")
    raise ValueError(f"cpu{cpu} not in /proc/stat")


def probe(cpu: int, seconds: float) -> tuple[list[float], float, float]:
    """The windows' times (s) on ``cpu`` for ``seconds``, their mean spacing (s) and the
    steal meanwhile (ms)."""
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpu})
    try:
        stolen = steal_ms(cpu)
        start = time.monotonic()
        times = []
        while time.monotonic() < start + seconds:
            times.append(min(work_s(), work_s()))
            time.sleep(PAUSE_S)
        spacing = (time.monotonic() - start) / max(1, len(times))
        return times, spacing, steal_ms(cpu) - stolen
    finally:
        os.sched_setaffinity(0, before)


def run(quick: bool = False) -> str:
    seconds = 5.0 if quick else 30.0
    rows = []
    for cpu in sorted(os.sched_getaffinity(0)):
        times, spacing, stolen = probe(cpu, seconds)
        s = speed_of(times)
        rows.append(
            f"| {cpu} | {s.windows} | {s.fast_ms:.1f} | {s.p50_ms:.1f} | {s.p90_ms:.1f} | "
            f"{100 * s.slow_share:.0f} % | {s.longest_slow * spacing:.1f} "
            f"| {stolen:.0f} |"
        )
    return "\n".join(
        [
            f"Each CPU for {seconds:g} s in turn, nothing else of this project running: the "
            f"time of {WORK_ITEMS:,} dict updates (best of two tries), with {PAUSE_S:g} s "
            f"pauses between; slow: over {SLOW_FACTOR:g} times the CPU's 10th percentile.",
            "",
            "| CPU | windows | fast (p10) ms | p50 ms | p90 ms | slow windows | longest slow "
            "stretch s (run x mean spacing) | steal counted ms |",
            "|---|---|---|---|---|---|---|---|",
            *rows,
        ]
    )

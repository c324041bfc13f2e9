"""The data behind the per-CPU stall monitors' threshold (valter.stall.CpuStallMonitors).

Runs one monitor pinned to each allowed CPU with a 0.5 ms wake period and a threshold just
above it, so that nearly every late wake-up is kept, and prints how the gaps are spread:
a monitor that merely wakes a little late (timer slack, a GIL hand-over) makes gaps just
above the period; a vCPU taken away by the hypervisor makes gaps of milliseconds. The
threshold belongs between the two populations.

``python -m bench.stall_gaps [--seconds S] [--priority P]`` prints one JSON object: per
CPU, the wake-ups, the count of gaps in each bin (ms) and the worst gap.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time

from valter.stall import CpuStallMonitors

#: bin edges (ms) of the gap histogram; the last bin is open
EDGES_MS = (0.7, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 50.0)


def gaps(seconds: float, priority: int) -> dict:
    """Run the monitors for ``seconds``; per CPU: wakes, gaps per bin, worst (ms)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0001)  # the lowest threshold the monitor accepts is then 0.6 ms
    try:
        monitors = CpuStallMonitors(threshold_s=EDGES_MS[0] / 1e3, priority=priority)
        with monitors:
            time.sleep(seconds)
    finally:
        sys.setswitchinterval(old)
    out: dict = {"seconds": seconds, "period_ms": 0.5, "scheduling": monitors.scheduling}
    for m in monitors.monitors:
        bins = dict.fromkeys([f"{a:g}-{b:g}" for a, b in itertools.pairwise(EDGES_MS)], 0)
        bins[f">{EDGES_MS[-1]:g}"] = 0
        keys = list(bins)
        worst = 0.0
        for s in m.stalls():
            ms = s.duration_s * 1e3
            worst = max(worst, ms)
            i = sum(ms >= e for e in EDGES_MS[1:])
            bins[keys[i]] += 1
        out[f"cpu{m.cpu}"] = {"wakes": m.wakes, "gaps_ms": bins, "worst_ms": round(worst, 3)}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.stall_gaps", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--seconds", type=float, default=20.0, help="length of the run (s)")
    p.add_argument(
        "--priority",
        type=int,
        default=52 if os.geteuid() == 0 else 0,
        help="SCHED_FIFO priority of the monitors (0: normal; default 52 as root, one above "
        "the controller of bench_controller_view)",
    )
    args = p.parse_args(argv)
    print(json.dumps(gaps(args.seconds, args.priority)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The data behind the per-CPU stall monitors' threshold (valter.stall.CpuStallMonitors).

Runs one monitor pinned to each allowed CPU with a 0.5 ms wake period and a threshold just
above it, so that nearly every late wake-up is kept, and prints how the gaps are spread:
a monitor that merely wakes a little late (timer slack, a GIL hand-over) makes gaps just
above the period; a vCPU taken away by the hypervisor makes gaps of milliseconds. The
threshold belongs between the two populations.

``python -m bench.stall_gaps [--seconds S] [--priority P] [--switch-interval-ms I]``
prints one JSON object: per CPU, the wake-ups, the count of gaps in each bin (ms) and the
worst gap. The GIL switch interval decides how late a monitor's wake-up can be merely for
waiting on the other monitor's GIL: 0.1 ms (the default) shows the timer-slack population;
0.5 ms is the interval of the processes that use the monitors (the conformance suite,
bench_controller_view), where the monitor keeps only gaps above 1.0 ms (the interval plus
the period), so the bins below are empty by construction.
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


def gaps(seconds: float, priority: int, switch_interval_s: float = 0.0001) -> dict:
    """Run the monitors for ``seconds``; per CPU: wakes, gaps per bin, worst (ms)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(switch_interval_s)
    # the lowest threshold the monitor accepts: above the interval plus its 0.5 ms period
    threshold_s = max(EDGES_MS[0] / 1e3, switch_interval_s + 0.0005 + 1e-5)
    try:
        monitors = CpuStallMonitors(threshold_s=threshold_s, priority=priority)
        with monitors:
            time.sleep(seconds)
    finally:
        sys.setswitchinterval(old)
    out: dict = {
        "seconds": seconds, "period_ms": 0.5, "switch_interval_ms": switch_interval_s * 1e3,
        "kept_from_ms": round(threshold_s * 1e3, 3), "scheduling": monitors.scheduling,
    }  # fmt: skip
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
    p.add_argument(
        "--switch-interval-ms", type=float, default=0.1,
        help="the GIL switch interval during the run (ms; default 0.1; 0.5 as in use)",
    )  # fmt: skip
    args = p.parse_args(argv)
    if not 0.01 <= args.switch_interval_ms <= 5.0:
        p.error(f"--switch-interval-ms {args.switch_interval_ms}; allowed: 0.01..5 ms")
    print(json.dumps(gaps(args.seconds, args.priority, args.switch_interval_ms / 1e3)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""docs/gateway.md, deadline accounting: a miss is put down to a host stall when the stall
monitor saw a gap of 2.5 ms or more. The gateway's own work must never look like one: with
the loop under SCHED_FIFO on a single CPU (``--realtime-priority P --cpus N``), a loop that
computes for 30 ms without blocking (five times) leaves the monitor no gap, because the monitor runs
above the loop. (Without the right to SCHED_FIFO both run on the normal scheduler, which
shares the CPU; the same must hold.)"""

from __future__ import annotations

import os
import time

from gateway.config import build_config
from gateway.loop import _stall_monitor
from tests.scheduling import realtime
from valter import realtime as rt


def test_the_loops_own_work_is_not_a_host_stall_on_one_cpu_under_sched_fifo() -> None:
    flags = realtime(50)
    priority = int(flags[1]) if flags else 0
    cpu = min(os.sched_getaffinity(0))
    before_cpus, before_policy = os.sched_getaffinity(0), os.sched_getscheduler(0)
    before_param = os.sched_getparam(0)
    monitor = _stall_monitor(build_config({"port": "mem", "realtime_priority": priority}))
    try:
        rt.apply(priority, (cpu,))  # the loop thread: this one
        monitor.start()  # inherits the CPU, and asks for its own priority
        time.sleep(0.05)
        windows = []
        for _ in range(5):
            start = time.monotonic_ns()
            while time.monotonic_ns() < start + 30_000_000:  # the loop working, no blocking
                pass
            windows.append((start, time.monotonic_ns()))
            time.sleep(0.03)
        time.sleep(0.05)
    finally:
        os.sched_setscheduler(0, before_policy, before_param)
        os.sched_setaffinity(0, before_cpus)
        monitor.stop()
    long = [s for s in monitor.stalls() if s.duration_s > 0.025]
    stalled = [w for w in windows if any(s.overlaps(*w) for s in long)]
    # a VM pause may land in one window (they come a few times in 10 s), not in most
    assert len(stalled) <= 1, (monitor.scheduling, [s.duration_s for s in monitor.stalls()])
    if priority:
        assert f"SCHED_FIFO {priority + 1}" in monitor.scheduling, monitor.scheduling


def test_a_loop_priority_the_monitor_cannot_rise_above_is_refused() -> None:
    """99, the highest SCHED_FIFO priority, would leave the monitor at the loop's own."""
    import pytest

    from gateway.config import ConfigError

    with pytest.raises(ConfigError, match="98"):
        build_config({"port": "mem", "realtime_priority": 99})

"""Deadline accounting: latency, margin and the three miss classes."""

from __future__ import annotations

import random
import time

from gateway.deadline import DeadlineTracker, latency_summary
from valter.protocol import CycleRequest, Status
from valter.protocol.messages import NO_STATUS
from valter.stall import StallMonitor

MS = 1_000_000
DEADLINE_S = 0.00617
CYCLE_S = 0.028


def _record(tracker, cycle, read_ns, latency_ms, status=NO_STATUS):
    return tracker.record(
        CycleRequest(cycle, status), read_ns, read_ns + int(latency_ms * MS), DEADLINE_S,
        CYCLE_S, 1,
    )  # fmt: skip


def test_in_time_late_and_controller_flags():
    tracker = DeadlineTracker(None)
    t = 10**12
    ok = _record(tracker, 0, t, 0.4)
    assert ok.miss is None and abs(ok.margin_ms - (6.17 - 0.4)) < 1e-6
    late = _record(tracker, 1, t + 28 * MS, 7.0)
    assert late.miss == "gateway" and late.margin_ms < 0
    # REPLY_MISSED in request 3 is about the reply to 2 (lead 1), which was in time
    _record(tracker, 2, t + 56 * MS, 0.5)
    flagged = _record(tracker, 3, t + 84 * MS, 0.5, Status.REPLY_MISSED)
    assert flagged.miss == "controller"
    # REPLY_MISSED about our late reply is not counted twice
    _record(tracker, 4, t + 112 * MS, 7.0)
    again = _record(tracker, 5, t + 140 * MS, 0.5, Status.REPLY_MISSED)
    assert again.miss is None
    # a request 9 ms off its 28 ms grid: the controller was late
    off = _record(tracker, 6, t + 177 * MS, 0.5)
    assert off.off_grid and off.miss == "controller"
    assert tracker.misses == {"gateway": 2, "controller": 2, "host_stall": 0}


def test_lockstep_has_no_wall_deadline():
    tracker = DeadlineTracker(None, wall_clock=False)
    timing = _record(tracker, 0, 10**12, 300.0)
    assert timing.miss is None and timing.margin_ms < 0 and not timing.off_grid


def test_a_real_host_stall_is_classified_as_such():
    with StallMonitor() as monitor:
        time.sleep(0.05)
        tracker = DeadlineTracker(monitor)
        start = time.monotonic_ns()
        values = [random.random() for _ in range(3_000_000)]
        values.sort()  # one C call holding the GIL: the monitor thread cannot run
        end = time.monotonic_ns()
        time.sleep(0.05)
        timing = tracker.record(CycleRequest(0), start, end, DEADLINE_S, CYCLE_S, 1)
    assert (end - start) / MS > 6.17
    assert monitor.stalls_between(start, end)
    assert timing.miss == "host_stall"


def test_latency_summary_percentiles():
    s = latency_summary([float(i) for i in range(1, 1001)])
    assert s["latency_p50_ms"] == 500.5 and s["latency_max_ms"] == 1000.0
    assert 990 < s["latency_p99_ms"] < s["latency_p999_ms"] <= 1000.0
    assert latency_summary([])["latency_p99_ms"] is None


def test_the_loop_thread_off_the_cpu_is_a_host_stall():
    """A late reply whose thread ran for a fraction of its latency was descheduled (the
    stall monitor, on another vCPU, saw nothing); one that computed all along is ours."""
    monitor = StallMonitor(threshold_s=0.006, period_s=0.0005)  # not started: sees no gap
    tracker = DeadlineTracker(monitor)
    t = 10**12
    read, written = t, t + 7 * MS

    def record(cycle, cpu_ms):
        return tracker.record(
            CycleRequest(cycle), read + cycle * 28 * MS, written + cycle * 28 * MS,
            DEADLINE_S, CYCLE_S, 1, cpu_ns=int(cpu_ms * MS),
        )  # fmt: skip

    assert record(0, 0.3).miss == "host_stall"  # 6.7 ms off the CPU
    assert record(1, 6.9).miss == "gateway"  # computed for 6.9 ms
    assert record(2, 2.0).miss == "gateway"  # 5 ms off the CPU: below the 6 ms threshold
    assert tracker.percentiles()["cpu_max_ms"] == 6.9

"""Host-stall monitor: real forced gaps are detected with their duration."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest

from valter.stall import CpuStallMonitors, Stall, StallMonitor

CHILD = """
import json, sys, time
from valter.stall import StallMonitor
cpu = int(sys.argv[2]) if len(sys.argv) > 2 else None
with StallMonitor(threshold_s=0.02, cpu=cpu) as m:
    print("ready", flush=True)
    time.sleep(float(sys.argv[1]))
print(json.dumps({"stalls": [[s.start_ns, s.end_ns] for s in m.stalls()], "wakes": m.wakes}))
"""


def test_sigstop_of_a_process_is_one_stall_of_the_stopped_time() -> None:
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "1.2"], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    time.sleep(0.3)
    t_stop = time.monotonic_ns()
    os.kill(proc.pid, signal.SIGSTOP)
    time.sleep(0.3)
    t_cont = time.monotonic_ns()
    os.kill(proc.pid, signal.SIGCONT)
    out, _ = proc.communicate(timeout=20)
    report = json.loads(out)
    stopped = [Stall(a, b) for a, b in report["stalls"] if Stall(a, b).overlaps(t_stop, t_cont)]
    assert len(stopped) == 1
    stall = stopped[0]
    # the child stopped within a wake period after t_stop and resumed after t_cont
    assert stall.start_ns <= t_stop + 5_000_000 and stall.end_ns >= t_cont
    assert 0.29 <= stall.duration_s <= 0.3 + 0.25  # plus at most one VM pause
    assert report["wakes"] > 300


def test_a_c_call_holding_the_gil_is_a_stall() -> None:
    data = [random.random() for _ in range(1_500_000)]
    with StallMonitor() as monitor:
        time.sleep(0.05)
        t0 = time.monotonic_ns()
        data.sort()  # list.sort keeps the GIL for the whole sort of floats
        t1 = time.monotonic_ns()
        time.sleep(0.05)
    held_s = (t1 - t0) / 1e9
    assert held_s > 0.1, "the sort was too quick to make a stall"
    overlapping = monitor.stalls_between(t0, t1)
    assert overlapping, f"no stall seen during a {held_s:.3f} s GIL hold"
    assert max(s.duration_s for s in overlapping) >= 0.8 * held_s
    summary = monitor.summary()
    assert summary.count >= 1 and summary.worst_s >= 0.8 * held_s


def test_quiet_run_reports_only_stalls_the_whole_host_saw() -> None:
    """Without a forced gap, every stall the monitor reports must also be seen by an
    independent monitor in another process on the same CPU: only the host's stall of that
    CPU (this VM pauses a few times every 10 s, and takes one vCPU away at times) may
    show, never one made up by the monitor itself."""
    cpu = min(os.sched_getaffinity(0))
    witness = subprocess.Popen(
        [sys.executable, "-c", CHILD, "2.0", str(cpu)], stdout=subprocess.PIPE, text=True
    )
    assert witness.stdout is not None and witness.stdout.readline().strip() == "ready"
    with StallMonitor(cpu=cpu) as monitor:
        time.sleep(1.5)
    out, _ = witness.communicate(timeout=20)
    seen_by_witness = [Stall(a, b) for a, b in json.loads(out)["stalls"]]
    summary = monitor.summary()
    assert monitor.wakes > 500
    assert summary.monitored_s >= 1.4
    for stall in monitor.stalls():
        assert any(w.overlaps(stall.start_ns, stall.end_ns) for w in seen_by_witness), stall
    assert summary.count == len(monitor.stalls())


def test_ring_is_bounded_but_counts_everything() -> None:
    data = [random.random() for _ in range(600_000)]
    monitor = StallMonitor(capacity=2)
    with monitor:
        for _ in range(4):
            time.sleep(0.03)
            sorted(data)  # a C call holding the GIL for well over 20 ms
    assert monitor.summary().count >= 4
    assert len(monitor.stalls()) == 2


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"threshold_s": 0.001, "period_s": 0.001}, "0 < period_s < threshold_s"),
        ({"threshold_s": 0.005}, "switch interval"),
        ({"capacity": 0}, "capacity"),
    ],
)
def test_bad_parameters_are_refused(kwargs: dict, needle: str) -> None:
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.005)  # Python's default; another test in this process may lower it
    try:
        with pytest.raises(ValueError, match=needle):
            StallMonitor(**kwargs)
    finally:
        sys.setswitchinterval(old)


def test_a_paused_monitor_does_not_wake_and_counts_no_gap():
    monitor = StallMonitor(threshold_s=0.02, period_s=0.001).start()
    try:
        time.sleep(0.05)
        monitor.pause()
        wakes = -1
        while wakes != monitor.wakes:  # the last wake-up in flight (a host stall may delay it)
            wakes = monitor.wakes
            time.sleep(0.02)
        quiet_from = time.monotonic_ns()
        time.sleep(0.2)  # far longer than the threshold: not a stall while paused
        assert monitor.wakes == wakes
        quiet_to = time.monotonic_ns()
        monitor.resume()
        time.sleep(0.05)
        assert monitor.wakes > wakes
        # a host stall may happen around it; none may span the pause
        assert monitor.stalls_between(quiet_from, quiet_to) == []
    finally:
        monitor.stop()


def test_monitors_reach_every_cpu_asked_for_when_the_starting_thread_is_narrowed():
    """A controller kept off the gateway's CPU narrows its own thread's affinity before it
    starts the monitors (bench controller_view with BENCH_GATEWAY_CPUS): the monitor of
    each CPU asked for must still be pinned to it, not refused and left on the caller's
    CPU, where it would watch the wrong vCPU."""
    cpus = set(os.sched_getaffinity(0))
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(cpus)})
    try:
        with CpuStallMonitors(threshold_s=0.02, period_s=0.001, cpus=cpus) as monitors:
            time.sleep(0.05)
            pinned = {m.cpu: os.sched_getaffinity(m._thread.native_id) for m in monitors.monitors}
    finally:
        os.sched_setaffinity(0, before)
    assert pinned == {c: {c} for c in cpus}
    assert "refused" not in monitors.scheduling, monitors.scheduling


def test_one_monitor_pinned_to_each_cpu_each_sees_a_gil_hold():
    """CpuStallMonitors: one thread per allowed CPU, each pinned to it, each stall tagged
    with its CPU; a C call holding the GIL stalls all of them."""
    cpus = sorted(os.sched_getaffinity(0))
    data = [random.random() for _ in range(600_000)]
    with CpuStallMonitors(threshold_s=0.02, period_s=0.001) as monitors:
        time.sleep(0.05)
        pinned = {m.cpu: os.sched_getaffinity(m._thread.native_id) for m in monitors.monitors}
        t0 = time.monotonic_ns()
        sorted(data)
        t1 = time.monotonic_ns()
        time.sleep(0.05)
    assert (t1 - t0) / 1e9 > 0.04, "the sort was too quick to make a stall"
    assert pinned == {c: {c} for c in cpus}
    assert all(f"CPU {c}" in monitors.scheduling for c in cpus)
    assert {s.cpu for s in monitors.stalls_between(t0, t1)} == set(cpus)
    by_cpu = monitors.summary_by_cpu()
    assert monitors.summary().count == sum(s.count for s in by_cpu.values()) >= len(cpus)
    assert monitors.wakes > 20


def test_stalls_between_finds_what_a_full_scan_finds_in_a_full_ring() -> None:
    """src/valter/stall.py: the ring (in the order the stalls ended) is scanned from the
    newest; every query answers what checking each kept stall would."""
    rng = random.Random(5)
    monitor = StallMonitor(capacity=4096)
    t, kept = 0, []
    for _ in range(5000):  # more than the ring keeps: the oldest fall out
        start = t + rng.randrange(1, 3_000_000)
        t = start + rng.randrange(1_500_000, 20_000_000)
        kept.append(Stall(start, t))
    monitor._ring.extend(kept)  # the monitor thread's appends, without waiting for gaps
    kept = kept[-4096:]
    for _ in range(500):
        t0 = rng.randrange(0, t + 1)
        t1 = t0 + rng.randrange(0, 50_000_000)
        assert monitor.stalls_between(t0, t1) == [s for s in kept if s.overlaps(t0, t1)]
    assert monitor.stalls_between(t, t + 1) == []
    assert monitor.stalls_between(0, t + 1) == kept

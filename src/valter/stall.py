"""Host-stall monitor: measures this process's own scheduling gaps.

A daemon thread sleeps ``period_s`` (1 ms) at a time on the monotonic clock and, each
time it wakes, compares the time since its previous wake with ``threshold_s``
(20 ms): a longer gap means the thread could not run for that long, because the host
(VM pause, CPU starvation, SIGSTOP, swapping) or the process (a long GIL holder)
stalled. Each such gap is kept as a :class:`Stall` in a bounded ring, so that a late
ALTER reply can be classified as a "host stall" when a stall overlaps its cycle
(:meth:`StallMonitor.stalls_between`).

GIL caveat: the monitor is a Python thread, so it also has to wait for the GIL. A thread
holding it in pure Python is made to release it every ``sys.getswitchinterval()``
(5 ms), so such waits stay below the threshold; a C call that keeps the GIL for a long
time (e.g. ``list.sort`` of a huge list) is reported as a stall, which is right for a
gateway whose loop runs in the same interpreter: it was delayed just the same. The
threshold must stay well above the switch interval plus the sleep period; a process that
lowers the switch interval can use a lower threshold (valter-gateway: 0.5 ms interval,
0.5 ms period, 2.5 ms threshold).

A thread sees the gaps of the CPU it runs on: a hypervisor that deschedules one vCPU of
several stalls only the threads on it. :class:`CpuStallMonitors` therefore runs one
monitor pinned to each allowed CPU (``os.sched_setaffinity`` on its own thread), under
SCHED_FIFO above the watched loop when allowed, so that a steal of any vCPU is seen and
each :class:`Stall` says which CPU it hit. A caller that needs its own thread's gaps also
compares that thread's CPU time with the wall time (gateway.deadline does).

Threshold, from data (``python -m bench.stall_gaps``: two pinned SCHED_FIFO monitors,
0.5 ms period, 20 s on this project's VM under load): 1087 gaps of 0.7-1.5 ms (timer
slack, the two monitors handing each other the GIL), then a valley (60 of 1.5-2 ms) and
a population of 2-50 ms (59 gaps: vCPUs taken away). The per-CPU monitors default to
1.5 ms; with the normal scheduler the same run saw thousands of gaps of every length
(other runnable threads), which is why the monitors should run above everything they
watch.

Times are ``time.monotonic_ns()`` values (CLOCK_MONOTONIC, shared by all processes on the
host, so other processes' readings can be compared with them).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class Stall:
    """One gap: the monitor's last wake before it (``start_ns``) and its first wake after
    it (``end_ns``), monotonic nanoseconds; ``cpu``: the CPU the monitor was pinned to
    (None: not pinned)."""

    start_ns: int
    end_ns: int
    cpu: int | None = None

    @property
    def duration_s(self) -> float:
        """The gap in seconds."""
        return (self.end_ns - self.start_ns) / 1e9

    def overlaps(self, t0_ns: int, t1_ns: int) -> bool:
        """True when the stall and the interval [t0_ns, t1_ns] share any time."""
        return self.start_ns < t1_ns and t0_ns < self.end_ns


@dataclass(frozen=True)
class StallSummary:
    """Counts for reports: stalls seen (including those that fell out of the ring), the
    worst gap and the total stalled time, seconds; how long the monitor ran."""

    count: int
    worst_s: float
    total_s: float
    monitored_s: float
    threshold_s: float


class StallMonitor:
    """Background thread recording every scheduling gap longer than ``threshold_s``.

    Use as a context manager or call :meth:`start` and :meth:`stop`. ``capacity`` bounds
    the ring of kept stalls (oldest dropped first); the counts cover all of them. ``cpu``
    pins the thread to that CPU; ``priority`` > 0 puts it under SCHED_FIFO (if refused,
    it stays on the normal scheduler: :attr:`scheduling` says which it got).
    """

    def __init__(
        self,
        threshold_s: float = 0.020,
        period_s: float = 0.001,
        capacity: int = 4096,
        *,
        cpu: int | None = None,
        priority: int = 0,
    ) -> None:
        if not 0 < period_s < threshold_s:
            raise ValueError(
                f"period_s {period_s!r} and threshold_s {threshold_s!r}; "
                "allowed: 0 < period_s < threshold_s"
            )
        if capacity < 1:
            raise ValueError(f"capacity {capacity!r}; allowed: >= 1")
        if threshold_s <= sys.getswitchinterval() + period_s:
            raise ValueError(
                f"threshold_s {threshold_s!r} is not above the GIL switch interval "
                f"({sys.getswitchinterval()} s) plus period_s; ordinary GIL waits would count"
            )
        self.threshold_s, self.period_s = threshold_s, period_s
        self._threshold_ns = int(threshold_s * 1e9)
        self._ring: deque[Stall] = deque(maxlen=capacity)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._running = threading.Event()
        self._running.set()
        self._thread: threading.Thread | None = None
        self._count = 0
        self._worst_ns = 0
        self._total_ns = 0
        self._started_ns = 0
        self._last_ns = 0
        self._wakes = 0
        self.cpu, self.priority = cpu, priority
        #: the monitor thread's scheduling once it runs, e.g. "CPU 1, SCHED_FIFO 52"
        self.scheduling = ""

    def start(self) -> StallMonitor:
        """Start the monitor thread (once)."""
        if self._thread is not None:
            raise RuntimeError("StallMonitor already started")
        self._started_ns = self._last_ns = time.monotonic_ns()
        name = "stall-monitor" if self.cpu is None else f"stall-monitor-cpu{self.cpu}"
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()
        return self

    def pause(self) -> None:
        """Stop watching (the thread sleeps without waking) until :meth:`resume`: for a
        process that needs the monitor only at times (the gateway while ALTER runs), so
        that it costs no CPU in between. Gaps while paused are not stalls."""
        self._running.clear()

    def resume(self) -> None:
        """Watch again; the first gap counts from now."""
        self._running.set()

    def stop(self) -> None:
        """Stop the thread and wait for it."""
        self._stop.set()
        self._running.set()
        if self._thread is not None:
            self._thread.join()

    def __enter__(self) -> StallMonitor:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    def _place(self) -> None:
        """Pin and prioritise the calling (monitor) thread as asked, each part on its own,
        so a refused CPU still leaves the priority; never raises."""
        from valter import realtime

        done = []
        if self.cpu is not None:
            # Straight to the kernel, not realtime.apply: that checks the CPU against the
            # creating thread's affinity, which a controller kept off the gateway's CPU has
            # narrowed; the monitor must still reach the CPU it watches (the kernel allows
            # any CPU of the process's cpuset).
            try:
                os.sched_setaffinity(0, {self.cpu})
                done.append(f"CPU {self.cpu}")
            except OSError as exc:
                done.append(f"CPU {self.cpu} refused ({exc.strerror or exc})")
        if self.priority > 0:
            try:
                realtime.apply(self.priority, ())
                done.append(f"SCHED_FIFO {self.priority}")
            except OSError:
                done.append("normal scheduler (SCHED_FIFO refused)")
        self.scheduling = ", ".join(done) or "inherited"

    def _run(self) -> None:
        self._place()
        last = self._last_ns = time.monotonic_ns()
        while not self._stop.is_set():
            if not self._running.is_set():
                self._running.wait()
                last = time.monotonic_ns()
                continue
            time.sleep(self.period_s)
            now = time.monotonic_ns()
            gap = now - last
            if gap > self._threshold_ns:
                with self._lock:
                    self._ring.append(Stall(last, now, self.cpu))
                    self._count += 1
                    self._total_ns += gap
                    self._worst_ns = max(self._worst_ns, gap)
            last = now
            with self._lock:
                self._last_ns = now
                self._wakes += 1

    @property
    def wakes(self) -> int:
        """How many times the monitor thread woke up (shows that it ran)."""
        with self._lock:
            return self._wakes

    def stalls(self) -> list[Stall]:
        """The stalls kept in the ring, oldest first."""
        with self._lock:
            return list(self._ring)

    def stalls_between(self, t0_ns: int, t1_ns: int) -> list[Stall]:
        """The kept stalls overlapping [t0_ns, t1_ns] (monotonic ns), oldest first. A stall
        still in progress is not known yet: call after ``t1_ns`` plus the threshold to be
        sure. The ring holds the stalls in the order they ended, so the scan goes from the
        newest and stops at the first that ended by ``t0_ns``: the gateway asks about its
        last cycle after each late or off-grid reply, and a scan of a full ring (4096
        stalls, under the lock the monitor thread needs) takes about 0.9 ms of its loop
        on this project's VM, per monitor."""
        found: list[Stall] = []
        with self._lock:
            for stall in reversed(self._ring):
                if stall.end_ns <= t0_ns:
                    break
                if stall.overlaps(t0_ns, t1_ns):
                    found.append(stall)
        found.reverse()
        return found

    def summary(self) -> StallSummary:
        """Counts, worst and total gap so far."""
        with self._lock:
            return StallSummary(
                count=self._count,
                worst_s=self._worst_ns / 1e9,
                total_s=self._total_ns / 1e9,
                monitored_s=(self._last_ns - self._started_ns) / 1e9,
                threshold_s=self.threshold_s,
            )


class CpuStallMonitors:
    """One :class:`StallMonitor` pinned to each CPU in ``cpus`` (default: every CPU this
    process may run on), so that a vCPU taken away by the hypervisor is seen whichever
    vCPU it was. ``priority`` > 0: each monitor under SCHED_FIFO at that priority (give
    one above the loop it watches), else the normal scheduler. Same interface as
    :class:`StallMonitor`; the stalls of all CPUs come back merged in start order, each
    with its ``cpu``, and :meth:`summary` counts them all (a host-wide pause seen on both
    CPUs counts twice; :meth:`summary_by_cpu` separates them).
    """

    def __init__(
        self,
        threshold_s: float = 0.0015,
        period_s: float = 0.0005,
        capacity: int = 65536,
        *,
        cpus: set[int] | None = None,
        priority: int = 0,
    ) -> None:
        chosen = sorted(os.sched_getaffinity(0) if cpus is None else cpus)
        if not chosen:
            raise ValueError("cpus is empty; allowed: CPU numbers of os.sched_getaffinity(0)")
        self.threshold_s, self.period_s = threshold_s, period_s
        self.monitors = [
            StallMonitor(threshold_s, period_s, capacity, cpu=c, priority=priority) for c in chosen
        ]

    def start(self) -> CpuStallMonitors:
        for m in self.monitors:
            m.start()
        return self

    def pause(self) -> None:
        for m in self.monitors:
            m.pause()

    def resume(self) -> None:
        for m in self.monitors:
            m.resume()

    def stop(self) -> None:
        for m in self.monitors:
            m.stop()

    def __enter__(self) -> CpuStallMonitors:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    @property
    def wakes(self) -> int:
        """Wake-ups of the monitor that woke least (shows that every one ran)."""
        return min(m.wakes for m in self.monitors)

    @property
    def scheduling(self) -> str:
        return "; ".join(m.scheduling for m in self.monitors)

    def stalls(self) -> list[Stall]:
        return sorted((s for m in self.monitors for s in m.stalls()), key=lambda s: s.start_ns)

    def stalls_between(self, t0_ns: int, t1_ns: int) -> list[Stall]:
        found = (s for m in self.monitors for s in m.stalls_between(t0_ns, t1_ns))
        return sorted(found, key=lambda s: s.start_ns)

    def summary_by_cpu(self) -> dict[int, StallSummary]:
        return {m.cpu: m.summary() for m in self.monitors}  # type: ignore[misc]

    def summary(self) -> StallSummary:
        """All CPUs' stalls counted together; the worst of any; monitored time of the
        shortest-running monitor."""
        parts = [m.summary() for m in self.monitors]
        return StallSummary(
            count=sum(p.count for p in parts),
            worst_s=max(p.worst_s for p in parts),
            total_s=sum(p.total_s for p in parts),
            monitored_s=min(p.monitored_s for p in parts),
            threshold_s=self.threshold_s,
        )

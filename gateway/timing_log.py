"""``--timing-log``: the loop's own times of every reply, one JSON line each.

For attributing the response time the controller sees (valter.response_attribution) the
gateway's side of each cycle is needed on the controller's clock: CLOCK_MONOTONIC, which
all processes of the host share. Each line is ``{"cycle": C, "idle_ns": I, "read_ns": R,
"written_ns": W, "idle_after": NAME}``: ``idle_ns`` when the loop thread last finished one
of its callbacks before the read (a request whose last byte came earlier waited for the
loop), ``idle_after`` which (``read``, ``link_timer``, ``sample_tick`` or the name of a
slack item, gateway.slack), ``read_ns``
when the read of the request's last byte returned, ``written_ns`` when the reply was
handed to the port. The reply path only appends a tuple; the lines are written in the
slack after the replies and at close.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

#: under SCHED_FIFO, how long the loop sleeps after writing a read's replies before its
#: slack work (s): on a pty the reply's bytes reach the controller through kernel work
#: (the tty flip buffer's kworker, a normal-priority thread) that is often woken on the
#: writer's CPU, and a SCHED_FIFO thread that keeps computing holds it off for as long
#: (``python -m bench.pty_floor --priority 50 --busy-after-ms 2``: the reply's first byte
#: p50 2.1-2.3 ms; with ``--idle-after-ms 0.2``: 0.13-0.21 ms). A blocking sleep, since
#: uvloop's timers have a 1 ms grain.
AFTER_REPLY_IDLE_S = 0.0002
#: under SCHED_FIFO, the longest the loop runs callbacks back to back (ns) before it
#: sleeps :data:`BUSY_YIELD_S`: the controller's request reaches the gateway through the
#: same kind of worker, woken on the loop's CPU too, and while the loop worked off its
#: slack after a host stall the worker ran only when the loop next slept or the scheduler
#: moved it to the other CPU, 5-9 ms later (a perf record of the kworkers' sched_wakeup
#: and sched_switch over a 4 ms run of bench.bench_controller_view: the misses the stall
#: monitors did not explain were requests waiting so, with the loop's thread on its CPU
#: all the while, its CPU time advancing at 85-90 % of the wall clock)
BUSY_LIMIT_NS = 1_000_000
#: the pause (s) after :data:`BUSY_LIMIT_NS` of work: the worker's flush takes 10-20 us
BUSY_YIELD_S = 0.00005
#: a gap between two callbacks longer than this (ns) means the loop slept in between
IDLE_GAP_NS = 50_000


class TimingLog:
    """Appends to ``path`` (created or truncated when opened)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = self.path.open("w", encoding="utf-8")
        self._pending: list[tuple[int, int, int, int, str]] = []

    def add(self, cycle: int, idle_ns: int, read_ns: int, written_ns: int, after: str) -> None:
        """One reply's times (monotonic ns); cheap: the reply path calls it."""
        self._pending.append((cycle, idle_ns, read_ns, written_ns, after))

    def flush(self) -> None:
        """Write the pending lines (slack work)."""
        if not self._pending:
            return
        rows, self._pending = self._pending, []
        self._file.write(
            "".join(
                json.dumps(
                    {"cycle": c, "idle_ns": i, "read_ns": r, "written_ns": w, "idle_after": a}
                )
                + "\n"
                for c, i, r, w, a in rows
            )
        )
        self._file.flush()

    def close(self) -> None:
        self.flush()
        self._file.close()


def read_timing_log(path: str | Path) -> list[dict[str, int]]:
    """The lines of a timing log, in order (a truncated last line is skipped)."""
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


class LoopTimes:
    """The loop thread's own times for ``log`` (None: no log, whose flush goes to
    ``slack``): when it last finished a callback and which (:meth:`_end`; the callbacks
    go through :meth:`timed`, :meth:`run` and :meth:`reader`), their values at the read
    of a request, the pause after a read's replies (``after_reply_s``, 0: none) and the
    pause after :data:`BUSY_LIMIT_NS` of callbacks back to back (``busy_yield_s``, 0:
    none; ``yields`` counts them). ``clock`` gives monotonic ns."""

    def __init__(
        self, log: TimingLog | None, after_reply_s: float, slack=None, *,
        busy_yield_s: float = 0.0, clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:  # fmt: skip
        self.log, self.after_reply_s, self.slack = log, after_reply_s, slack
        self.busy_yield_s, self.clock = busy_yield_s, clock
        self.idle_ns = self._read_idle_ns = 0
        self.idle_after = self._read_idle_after = ""
        self._replied = False
        #: when the latest reply was written (monotonic ns; 0: none yet)
        self.last_reply_ns = 0
        #: the start of the current run of callbacks back to back, the end of the last one
        self._busy_from_ns = self._end_ns = 0
        self.yields = 0

    @classmethod
    def of(cls, timing_log: str, realtime_priority: int, slack) -> LoopTimes:
        """The gateway's: a log at ``timing_log`` (empty: none), the pauses after a read's
        replies and after 1 ms of work under SCHED_FIFO (``realtime_priority`` > 0)."""
        log = TimingLog(timing_log) if timing_log else None
        fifo = realtime_priority > 0
        return cls(
            log, AFTER_REPLY_IDLE_S if fifo else 0.0, slack,
            busy_yield_s=BUSY_YIELD_S if fifo else 0.0,
        )  # fmt: skip

    def timed(self, name: str, callback: Callable[[], None]) -> None:
        """Run ``callback`` (a timer's), then note the loop free after ``name``."""
        self._begin()
        try:
            callback()
        finally:
            self._end(name)

    def reader(self, on_data: Callable[[bytes, int], None]) -> Callable[[bytes, int], None]:
        """``on_data`` noting when the loop was last free before each read, pausing after
        the read's replies and noting the loop free after ``read``."""

        def read(data: bytes, read_ns: int) -> None:
            self._read_idle_ns, self._read_idle_after = self.idle_ns, self.idle_after
            self._begin()
            try:
                on_data(data, read_ns)
            finally:
                self.leave_cpu_after_reply()
                self._end("read")

        return read

    def run(self, slack, work: Callable[[], None]) -> None:
        """Run ``work`` (``slack``'s next item), then note the loop free after it."""
        name = (slack.next_name() or "slack") if self.log is not None else ""
        self._begin()
        try:
            work()
        finally:
            self._end(name)

    def replied(self, cycle: int, read_ns: int, written_ns: int) -> None:
        """A reply was written: its line queued, its flush handed to the slack."""
        self._replied, self.last_reply_ns = True, written_ns
        if self.log is not None:
            self.log.add(cycle, self._read_idle_ns, read_ns, written_ns, self._read_idle_after)
            if self.slack is not None:
                self.slack.add(self.log.flush)

    def leave_cpu_after_reply(self) -> None:
        """Once a read's replies are out, sleep ``after_reply_s`` (see
        :data:`AFTER_REPLY_IDLE_S`), so the kernel's work carrying them runs first."""
        if self._replied:
            self._replied = False
            if self.after_reply_s:
                time.sleep(self.after_reply_s)
                self._busy_from_ns = self.clock()  # it slept: a new run of work begins

    def _begin(self) -> None:
        """A callback starts: after a gap of :data:`IDLE_GAP_NS` (the loop slept) a new run
        of callbacks back to back begins."""
        now = self.clock()
        if now - self._end_ns > IDLE_GAP_NS:
            self._busy_from_ns = now

    def _end(self, name: str) -> None:
        """A callback named ``name`` ended: the loop is free (noted for the log only:
        without one, nothing reads it); after :data:`BUSY_LIMIT_NS` of callbacks back to
        back, sleep ``busy_yield_s``, so that the kernel's normal-priority work woken on
        this CPU (the request's bytes on their way to the port) runs before the loop goes
        on."""
        now = self.clock()
        if self.log is not None:
            self.idle_ns, self.idle_after = now, name
        if self.busy_yield_s and now - self._busy_from_ns >= BUSY_LIMIT_NS:
            time.sleep(self.busy_yield_s)
            self.yields += 1
            now = self._busy_from_ns = self.clock()
        self._end_ns = now

    def close(self) -> None:
        if self.log is not None:
            self.log.close()

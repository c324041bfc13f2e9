"""The after-reply scheduler: the work that follows the replies, one item per loop turn.

After every request of a read is answered, the loop hands its work (the next cycle's
preparation, accounting, sample checks, recording, garbage collection) to :class:`Slack`.
Each item runs in its own loop iteration (``call_soon``), so a request that arrives
meanwhile waits for one item at most; an item that returns True has more to do (it
stopped after :data:`SLICE_BUDGET_NS`) and goes to the back of the queue. An item is queued
once however often it is asked for.

Urgent items (:meth:`Slack.add_urgent`: what the next reply needs, the next cycle's
preparation and the cut-off's sample check) go to the front, and one that returns True
stays at the front, so the preparation's two halves run right after the reply. Behind the
queue, in the 4 ms controller-view bench, the preparation's second half had run into 395
of 15,000 requests, which then had to finish it before their reply
(bench.bench_controller_view).

Every item is isolated: an exception it raises is logged (the first of each item and kind
with its traceback, then at most one line per :data:`ERROR_LOG_INTERVAL_S`), counted per
item in :attr:`Slack.errors`, and the next item runs; a failing item is dropped from the
queue and runs again the next time it is asked for. No input can stop the bookkeeping.

:class:`SliceTimes` keeps how long the items took (wall and loop-thread CPU time): the
longest is how long a request could have waited before it was read. The
:data:`LONG_SLICES_KEPT` longest items over :data:`LONG_SLICE_NS` are kept with their start
(monotonic), so a run's long items can be laid beside its cycles and stalls: an item whose
CPU time is near its wall time worked; one with little CPU time waited (preempted, a lock,
the disk).
"""

from __future__ import annotations

import gc
import heapq
import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

log = logging.getLogger("gateway.slack")

#: how long one item may run before it yields (ns): a request that comes meanwhile waits
#: for the rest of the item (a sample check takes 0.1-0.15 ms on this project's VM)
SLICE_BUDGET_NS = 200_000
#: at most one log line per failing item in this interval (s)
ERROR_LOG_INTERVAL_S = 10.0
#: an item longer than this (ns) may be kept in :attr:`SliceTimes.long` (the longest)
LONG_SLICE_NS = 2_000_000
LONG_SLICES_KEPT = 64

Work = Callable[[], bool | None]


@dataclass
class SliceTimes:
    """Durations (ns) of the items: count, the longest (wall and CPU), those over 1 ms
    and the longest per item name."""

    count: int = 0
    longest_ns: int = 0
    over_1ms: int = 0
    longest_cpu_ns: int = 0
    longest_by_work: dict[str, int] = field(default_factory=dict)
    #: (wall ns, start monotonic ns, name, CPU ns) of the longest items over
    #: LONG_SLICE_NS, a heap (the shortest of them first)
    long: list[tuple[int, int, str, int]] = field(default_factory=list)

    def record(self, work: str, duration_ns: int, cpu_ns: int, start_ns: int) -> None:
        """One item: its name, wall and loop-thread CPU time (ns), its start (monotonic
        ns)."""
        if duration_ns > LONG_SLICE_NS:
            entry = (duration_ns, start_ns, work, cpu_ns)
            if len(self.long) < LONG_SLICES_KEPT:
                heapq.heappush(self.long, entry)
            elif entry > self.long[0]:
                heapq.heapreplace(self.long, entry)
        self.count += 1
        self.longest_ns = max(self.longest_ns, duration_ns)
        self.longest_cpu_ns = max(self.longest_cpu_ns, cpu_ns)
        self.over_1ms += duration_ns > 1_000_000
        if duration_ns > self.longest_by_work.get(work, 0):
            self.longest_by_work[work] = duration_ns

    def summary(self) -> dict[str, Any]:
        return {
            "loop_slices": self.count,
            "loop_slice_max_ms": round(self.longest_ns / 1e6, 4),
            "loop_slice_max_cpu_ms": round(self.longest_cpu_ns / 1e6, 4),
            "loop_slices_over_1ms": self.over_1ms,
            "loop_slice_max_ms_by_work": {
                k: round(v / 1e6, 4) for k, v in sorted(self.longest_by_work.items())
            },
            "loop_long_slices": [
                {
                    "work": w,
                    "start_mono_ns": t,
                    "ms": round(d / 1e6, 3),
                    "cpu_ms": round(c / 1e6, 3),
                }
                for d, t, w, c in sorted(self.long, key=lambda e: e[1])
            ],
        }


class Slack:
    """Run queued work items one per ``call_soon`` turn (asyncio's, or any callable that
    runs its argument later)."""

    def __init__(self, call_soon: Callable[[Callable[[], None]], Any]) -> None:
        self._call_soon = call_soon
        self._urgent: deque[Work] = deque()  # run before any of the ordinary ones
        self._queue: deque[Work] = deque()
        self._scheduled = False
        self.times = SliceTimes()
        #: exceptions per item name
        self.errors: dict[str, int] = {}
        self._logged_at: dict[tuple[str, str], float] = {}

    def add(self, *work: Work) -> None:
        """Queue ``work`` (each item once) and make sure a turn is scheduled."""
        for item in work:
            if item not in self._urgent and item not in self._queue:
                self._queue.append(item)
        self._schedule()

    def add_urgent(self, work: Work) -> None:
        """Queue ``work`` ahead of the ordinary items (behind other urgent ones); an
        ordinary item already queued becomes urgent."""
        if work not in self._urgent:
            if work in self._queue:
                self._queue.remove(work)
            self._urgent.append(work)
        self._schedule()

    def _schedule(self) -> None:
        if not self._scheduled and (self._urgent or self._queue):
            self._scheduled = True
            self._call_soon(self.run_one)

    @property
    def pending(self) -> int:
        return len(self._urgent) + len(self._queue)

    def next_name(self) -> str | None:
        """The name of the item :meth:`run_one` will run next (None: nothing queued)."""
        queue = self._urgent or self._queue
        return getattr(queue[0], "__name__", None) if queue else None

    def run_one(self) -> None:
        """Run the next item (the loop calls this; tests and benches may too)."""
        self._scheduled = False
        queue = self._urgent or self._queue
        if not queue:
            return
        t0, c0 = time.monotonic_ns(), time.thread_time_ns()
        work = queue.popleft()
        name = getattr(work, "__name__", repr(work))
        try:
            if work() and work not in self._urgent and work not in self._queue:
                if queue is self._urgent:  # more of it before the others
                    queue.appendleft(work)
                else:  # more of it after the others
                    queue.append(work)
        except Exception as exc:  # isolation: one item's failure must not stop the others
            self._failed(name, exc)
        self.times.record(name, time.monotonic_ns() - t0, time.thread_time_ns() - c0, t0)
        self._schedule()

    def run_all(self) -> None:
        """Run items until none is queued (not for the live loop: it would not yield)."""
        while self._urgent or self._queue:
            self.run_one()

    def _failed(self, name: str, exc: Exception) -> None:
        self.errors[name] = self.errors.get(name, 0) + 1
        key = (name, type(exc).__name__)
        now = time.monotonic()
        last = self._logged_at.get(key)
        if last is not None and now - last < ERROR_LOG_INTERVAL_S:
            return
        self._logged_at[key] = now  # bounded: item names and exception types are code's
        log.error(
            "after-reply work %s failed (%d so far): %s: %s",
            name,
            self.errors[name],
            type(exc).__name__,
            str(exc)[:200],
            exc_info=last is None,
        )

    def summary(self) -> dict[str, Any]:
        return {**self.times.summary(), "work_errors": dict(self.errors)}


#: a full collection every this many replies (60 s at 4 ms cycles, 7 min at 28 ms)
FULL_COLLECTION_EVERY = 15_000


class GarbageCollection:
    """Garbage collection as slack work (automatic collection is off in the gateway):
    young objects after every reply, the middle generation every 10th, all every
    :data:`FULL_COLLECTION_EVERY`-th, none inside a reply.

    A full collection is rare because it costs far more than its few objects (the start-up
    ones are frozen: gateway.loop): in a 4 ms run of bench.bench_controller_view each took
    0.63-0.99 ms for about 300 objects and freed none (a scratch log of every one, 120 s);
    in a slower phase of this VM, with one every 1000th reply (4 s), the loop was busy
    9.6-19 ms after a reply five times in 22 s, each time ending with a full collection,
    and those spans cost 7 of the 8 misses of that ten-minute run that no stall explained.
    Python's full collection also empties its free lists, giving memory back, which may
    cost more on a busy host than the traversal."""

    def __init__(self) -> None:
        self.replies = 0

    def collect(self) -> None:
        self.replies += 1
        n = self.replies
        gc.collect(2 if n % FULL_COLLECTION_EVERY == 0 else 1 if n % 10 == 0 else 0)

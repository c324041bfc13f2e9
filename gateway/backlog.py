"""A backlog of requests is read whole before any of it is answered (CYC-9).

After a stall of this machine (or of the controller, which then sends the requests of the
cycles it missed back to back) one read can hold several requests, and more are on their
way. CYC-9 lets the host leave out the reply to request k once request k + L has come:
it can only be a miss. That rule only helps if the later requests are read before the
earlier ones are answered. Right after a stall each reply costs about a millisecond (the
next cycle's preparation runs cold, gateway.correction's ``prepared_late``), so answering
a backlog piece by piece as it is read made the one request that could still be on time
wait behind replies that could not (bench.bench_controller_view, 4 ms: two misses in
ten minutes that the stall monitors did not cover, docs/benchmarks.md).

So when a read holds two or more requests the loop pauses :data:`GATHER_PAUSE_S`, reads
what has come meanwhile and hands it to the session, and goes on while a read brings
bytes, for at most :data:`GATHER_LIMIT_NS`; then the requests are answered in order,
those left behind by CYC-9 not at all. The pause is a sleep, not a spin: under
SCHED_FIFO the kernel's work that carries the controller's bytes to the port runs on this
CPU only while the loop sleeps (gateway.timing_log). A read of one request, the steady
state, costs nothing more.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from valter.protocol import CycleRequest

#: the pause before each further read of a backlog (s)
GATHER_PAUSE_S = 50e-6
#: a backlog is gathered for at most this long (ns) from its first read
GATHER_LIMIT_NS = 1_000_000


def requests_in(events: list) -> int:
    return sum(isinstance(ev, CycleRequest) for ev in events)


def gather(
    first: list,
    first_ns: int,
    read: Callable[[], bytes],
    feed: Callable[[bytes, int], list],
    *,
    pause: Callable[[float], None] = time.sleep,
    clock: Callable[[], int] = time.monotonic_ns,
) -> list[tuple[list, int]]:
    """The events of every read of a backlog, each with its read time (monotonic ns):
    ``first`` (the session's events of the read at ``first_ns``) and, if it holds two or
    more requests, those of the reads that follow while each brings bytes, until
    :data:`GATHER_LIMIT_NS` after ``first_ns``. ``read``: what is waiting now, without
    blocking (b"": nothing); ``feed(data, read_ns)``: the session's events for it."""
    out = [(first, first_ns)]
    if len(first) < 2 or requests_in(first) < 2:  # the steady state: no count per read
        return out
    end = first_ns + GATHER_LIMIT_NS
    while clock() < end:
        pause(GATHER_PAUSE_S)
        data = read()
        if not data:
            break
        read_ns = clock()
        out.append((feed(data, read_ns), read_ns))
    return out


class Readable(Protocol):
    def read_now(self) -> bytes: ...


class RequestReads:
    """What the loop's data callback hands on: the session's events of its read and, on
    the wall clock, of the reads :func:`gather` adds after a backlog (counted as
    ``backlog_reads`` when they brought bytes). ``feed(data, read_ns)``: the session's
    events; ``line()``: the open line, or None."""

    def __init__(
        self,
        feed: Callable[[bytes, int], list],
        line: Callable[[], Readable | None],
        wall_clock: bool,
        count: Callable[[str], None],
    ) -> None:
        self.feed, self.line, self.wall_clock, self.count = feed, line, wall_clock, count

    def of(self, data: bytes, read_ns: int) -> list[tuple[list, int]]:
        """The events of the read of ``data`` at ``read_ns``, then of any that follow it."""
        reads = [(self.feed(data, read_ns), read_ns)]
        line = self.line()
        if self.wall_clock and line is not None:
            reads = gather(*reads[0], line.read_now, self.feed)
            if len(reads) > 1:
                self.count("backlog_reads")
        return reads

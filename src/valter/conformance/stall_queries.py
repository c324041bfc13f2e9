"""What the conformance suite asks its stall monitor: was this machine stalled in a
window, for how long, and how much of a frame's lateness this process caused (times:
``time.monotonic`` seconds; the monitor's stalls are in ns)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from valter.stall import CpuStallMonitors, StallMonitor
from valter.stall_spans import Spans, overlap


class StallQueries:
    """Mixed into :class:`valter.conformance.suite.Suite`, which sets ``stalls``."""

    stalls: StallMonitor | CpuStallMonitors
    #: the stalls indexed for judging after a run (:meth:`stalls_indexed`), or None
    _indexed: Spans | None = None

    def stalled(self, t0: float, t1: float) -> bool:
        """Whether the stall monitor saw any stall during [t0, t1] (monotonic s); a stall
        that only touches the window (ends at ``t0`` or starts at ``t1``) is not in it."""
        if self._indexed is not None:
            return self._indexed.meets(t0, t1)
        return bool(self.stalls.stalls_between(int(t0 * 1e9), int(t1 * 1e9)))

    def stall_time(self, t0: float, t1: float) -> float:
        """How long (s) this machine was stalled during [t0, t1]: a lateness longer than
        that is not explained by the stalls."""
        if self._indexed is not None:
            return self._indexed.overlap(t0, t1)
        lo, hi = int(t0 * 1e9), int(t1 * 1e9)
        spans = [(s.start_ns / 1e9, s.end_ns / 1e9) for s in self.stalls.stalls_between(lo, hi)]
        return overlap(spans, t0, t1)  # a pause seen by every CPU's monitor counts once

    @contextlib.contextmanager
    def stalls_indexed(self) -> Iterator[None]:
        """Judging after a run: :meth:`stalled` and :meth:`stall_time` answer from the
        stalls seen so far, indexed once (:class:`~valter.stall_spans.Spans`), so that a
        long streak of misses, each asking about the whole streak, costs a binary search a
        miss instead of a scan of every stall since the streak began."""
        self._indexed = Spans((s.start_ns / 1e9, s.end_ns / 1e9) for s in self.stalls.stalls())
        try:
            yield
        finally:
            self._indexed = None

    def own_delay(self, t0: float, first: float, read: float, chain: float) -> float:
        """How much of the lateness of a frame from the device (``first``: the line time of
        its first byte; ``read``, ``chain``: see :class:`Received`) this process caused
        since ``t0`` (s): the time it was stalled before reading it, plus, when the run of
        stamps it belongs to began with the first read after a stall, the time the line
        model then held it behind the backlog (the bytes that waited unread during the
        stall are stamped one after another from the moment they were read)."""
        delay = self.stall_time(t0, read)
        if self.stalled(chain - 0.005, chain):
            delay += max(0.0, first - read)
        return delay

"""How much of a time window stall spans cover, each instant counted once.

Times are seconds on one clock (``time.monotonic``). :func:`overlap` walks spans sorted by
start; :class:`Spans` indexes them once for many queries. Used to excuse a lateness by the
host's stalls (:mod:`valter.response_attribution`, the conformance suite's verdicts, the
gateway's timing log).
"""

from __future__ import annotations

import bisect
import itertools
from collections.abc import Iterable, Sequence


def overlap(spans: Sequence[tuple[float, float]], t0: float, t1: float) -> float:
    """Total time (s) of ``spans`` (sorted by start, may overlap each other) inside
    [t0, t1], each instant counted once."""
    total, reach = 0.0, t0
    for start, end in spans:
        if start >= t1:
            break
        lo, hi = max(start, reach), min(end, t1)
        if hi > lo:
            total += hi - lo
            reach = hi
    return total


class Spans:
    """Stall spans (they may overlap each other: one pause seen by every CPU's monitor),
    merged once into disjoint intervals with the time covered before each, so that an
    overlap query is two binary searches whatever the window (a 10-minute run has
    thousands of stalls and 150 000 cycles, and a streak of misses asks about all of it)."""

    def __init__(self, spans: Iterable[tuple[float, float]]) -> None:
        merged: list[list[float]] = []
        for a, b in sorted(spans):
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
            elif b > a:
                merged.append([a, b])
        self._starts = [a for a, _ in merged]
        self._ends = [b for _, b in merged]
        self._before = list(itertools.accumulate((b - a for a, b in merged), initial=0.0))

    def _covered(self, t: float) -> float:
        """Time (s) the spans cover before ``t``."""
        i = bisect.bisect_right(self._starts, t) - 1
        return 0.0 if i < 0 else self._before[i] + min(t, self._ends[i]) - self._starts[i]

    def meets(self, t0: float, t1: float) -> bool:
        """Whether a span starts before ``t1`` and ends after ``t0`` (s): one that only
        touches the window is not in it (:meth:`valter.stall.Stall.overlaps`)."""
        i = bisect.bisect_left(self._starts, t1) - 1  # the merged spans' ends rise too
        return i >= 0 and self._ends[i] > t0

    def overlap(self, t0: float, t1: float) -> float:
        """:func:`overlap` of the spans with [t0, t1] (s)."""
        return max(0.0, self._covered(t1) - self._covered(t0)) if t1 > t0 else 0.0

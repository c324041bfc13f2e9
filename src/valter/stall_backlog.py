"""The host's time on a stall's backlog: the replies a stall left with no chance.

After a stall the controller sends the requests of the cycles it missed back to back, and
some come after their reply's due time: no host can answer them on time, yet CYC-9
(protocols/val2-alter.md) makes the host answer each one it reads before the request
L cycles later. The time the host spends on those replies is the stall's, and so is the
lateness it causes the replies behind them (:mod:`valter.response_attribution`, cause 1).

A reply counts here when its request's last byte came later than its due time less the
limit (as for a missing reply: less than the limit was left to answer in) and its miss
is a stall's; its span is from the host's read of the request to its reply written, at
most the cycle's own budget (due time less boundary: what a host may take for any reply),
so a host slow on these replies is excused only as long as it may be on any. Times:
seconds, ``time.monotonic``.
"""

from __future__ import annotations

import bisect

from valter.stall_spans import Spans


class StallBacklog:
    """The spans (s) the host spent on replies a stall left with no chance, merged, in the
    order the host read their requests (:meth:`add`)."""

    def __init__(self) -> None:
        self._starts: list[float] = []
        self._ends: list[float] = []

    def __len__(self) -> int:
        return len(self._starts)

    def add(self, read: float, written: float, budget: float) -> None:
        """The host read such a request at ``read`` and wrote its reply at ``written``;
        ``budget``: the most of that span that counts (s)."""
        end = min(written, read + max(0.0, budget))
        if end <= read:
            return
        starts, ends = self._starts, self._ends
        i = bisect.bisect_left(starts, read)
        if i > 0 and read <= ends[i - 1]:  # joins the span before it
            i -= 1
            end = max(end, ends[i])
            read = starts[i]
            del starts[i], ends[i]
        while i < len(starts) and starts[i] <= end:  # and swallows those it reaches
            end = max(end, ends[i])
            del starts[i], ends[i]
        starts.insert(i, read)
        ends.insert(i, end)

    def unstalled(self, t0: float, t1: float, stalls: Spans) -> float:
        """The spans' time (s) inside [t0, t1] that ``stalls`` do not cover already (a stall
        of another CPU while the host ran: counted once)."""
        total = 0.0
        i = max(0, bisect.bisect_right(self._starts, t0) - 1)
        while i < len(self._starts) and self._starts[i] < t1:
            lo, hi = max(self._starts[i], t0), min(self._ends[i], t1)
            if hi > lo:
                total += (hi - lo) - stalls.overlap(lo, hi)
            i += 1
        return total

"""Arrival times of what a controller reads from a line it cannot see (TIM-10), sans-I/O.

Two models, both in seconds on the controller's clock:

- :class:`ReceiveTimes` (wall clock, and every byte): the bytes read at ``now`` are
  stretched to line speed from when they were read;
- :class:`LockstepArrivals` (lockstep, CYC-10): virtual time stands still while the
  controller waits, so only the data messages take line time, each starting no earlier
  than the last byte of the controller's latest data message. A host's control frames
  (ACK, NAK, REP) are driven by its wall-clock timers, which run on while virtual time
  does not: a stall of either process would otherwise put them, in a pile, in front of a
  reply and make it late in virtual time, which a lockstep run exists to rule out (the
  controller's own control frames are kept off its line model likewise:
  ``Link(control_on_line=False)``).
"""

from __future__ import annotations

import math
from collections import deque

from valter.protocol.timing import DDCMP_OVERHEAD, byte_time


class ReceiveTimes:
    """The arrival time of each byte read from a line the reader cannot see (TIM-10).

    ``feed(n, now)``: ``n`` bytes were read at ``now``. A byte is handed over once its last
    bit has crossed the line (PHY-4), so the first of them completed no later than ``now``:
    it is taken as completing at ``now``, or one byte time after the previous byte where
    that is later; each further byte completes one byte time after the one before.
    A paced writer's bytes, read as they come, therefore arrive when they are read (the
    wire time is not counted twice); an unpaced writer's frame, read at once, is stretched
    to line speed. ``arrival(end)`` is the time the byte before stream offset ``end``
    (bytes counted since the start) arrived."""

    def __init__(self, baud: int | None) -> None:
        self.tb = 0.0 if baud is None else byte_time(baud)
        self.received = 0
        self._last_end = -math.inf  # when the last byte fed so far completed
        self._chunks: deque[tuple[int, float]] = deque()  # (first offset, its first byte's end)

    def feed(self, nbytes: int, now: float) -> None:
        if nbytes <= 0:
            return
        first_end = max(now, self._last_end + self.tb)
        self._last_end = first_end + (nbytes - 1) * self.tb
        self._chunks.append((self.received, first_end))
        self.received += nbytes
        while len(self._chunks) > 64:
            self._chunks.popleft()

    def arrival(self, end: int) -> float:
        """Arrival time of the last byte of a frame ending at stream offset ``end``."""
        for first, first_end in reversed(self._chunks):
            if first < end:
                return first_end + (end - first - 1) * self.tb
        return self._chunks[0][1] if self._chunks else -math.inf


class LockstepArrivals:
    """Arrival times of data messages in lockstep (TIM-10, CYC-10).

    ``arrival(payload_bytes, now, not_before)``: a data message of ``payload_bytes`` was
    read at virtual time ``now``; ``not_before`` is when the last byte of the latest data
    message the controller sent arrives at the host. Its first byte completes at
    ``max(now, e + tb, not_before + tb)``, ``e`` the last byte of the data message before
    it, and its frame (payload plus :data:`DDCMP_OVERHEAD`) takes one byte time a byte."""

    def __init__(self, baud: int) -> None:
        self.tb = byte_time(baud)
        self._last_end = -math.inf

    def arrival(self, payload_bytes: int, now: float, not_before: float) -> float:
        first_end = max(now, self._last_end + self.tb, not_before + self.tb)
        self._last_end = first_end + (payload_bytes + DDCMP_OVERHEAD - 1) * self.tb
        return self._last_end

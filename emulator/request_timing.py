"""How late each wall-clock cycle's output reached the port, by the emulator's own doing.

The cycle's start lateness (:class:`emulator.clock.Lateness`) is only part of it: the
cycle's work, and the wake-up that hands the paced bytes to the port, come after it, and a
vCPU taken from this process in either makes the request start late on the line while
the start looked punctual. Here the first byte of what a cycle queued is followed to the
port: its lateness is the time it was handed over less the time it could have been at the
earliest, ``max(line free, deadline + fault hold) + one byte time`` (the line busy with
bytes queued before it, and a delay fault, hold it by design; a byte is handed over when
its last bit would have crossed the line, or dropped when a pty nobody reads is full).
Seconds on the monotonic clock.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

from emulator.clock import Lateness
from emulator.serial_side import SerialSide


class RequestTiming:
    """The first byte of each cycle's output, followed from the queue to the port of
    ``serial``; ``clock``: the monotonic clock (s) the hand-overs are timed on."""

    def __init__(
        self, serial: SerialSide, cycle_s: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.serial = serial
        self.clock = clock
        self.lateness = Lateness(cycle_s)
        self._marks: deque[tuple[int, float]] = deque()  # (first byte's index, earliest)

    def send(self, data: bytes, now: float, deadline: float | None) -> None:
        """``serial.send(data, now)``; ``deadline``: ``data`` is the output of the wall-clock
        cycle due then, whose first byte is followed (None: other output, e.g. a link
        timer's, or none: a hand-over of what is due; always None in lockstep)."""
        output = self.serial.output
        if deadline is None:  # most sends: a hand-over, no queue state to take
            self.serial.send(data, now)
        else:
            index, free = output.handed + output.pending, output.free_at()
            release = self.serial.send(data, now)
            if release is not None:
                # a hold runs from when the cycle queued it, and a held chunk still queued
                # is part of ``free`` already: the two overlap, as in OutputLine.pump
                self._marks.append((index, max(free, deadline + release - now) + output.byte_s))
        handed, marks = output.handed, self._marks
        if marks and handed > marks[0][0]:
            at = self.clock()
            while marks and handed > marks[0][0]:
                self.lateness.record(max(0.0, at - marks.popleft()[1]))

    def forget(self) -> None:
        """The queue was dropped (the port reopened): its bytes never reach the port."""
        self._marks.clear()

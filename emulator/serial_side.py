"""The serial port as the emulator's cycle loop uses it: the line faults and the pacing on
what is written, the mute of both directions, and closing and reopening the port.

Bytes written go through :class:`~emulator.faults.LineFaults` (per DDCMP frame) into an
:class:`~emulator.ports.OutputLine` (paced at the line rate, release times of delayed
frames), which hands them to the port as the line would carry them. While muted
(``--mute-at``) nothing is sent and every received byte is discarded, and counted.
Times are seconds on the emulator's clock (virtual in lockstep).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from emulator.faults import FaultSchedule, LineFaults
from emulator.ports import OutputLine, Port


class SerialSide:
    """``port`` with ``faults`` and pacing (``output``); ``schedule`` gives the mute,
    ``emit(name)`` records its start and end as events."""

    def __init__(
        self,
        port: Port,
        output: OutputLine,
        faults: LineFaults,
        schedule: FaultSchedule,
        emit: Callable[[str], None],
    ) -> None:
        self.port = port
        self.emit = emit
        self.output = output
        self.faults = faults
        self.schedule = schedule
        self.muted = False
        self.discarded = 0  # bytes not sent or not taken because of the mute

    @property
    def path(self) -> str:
        return self.port.path

    def fileno(self) -> int | None:
        """The descriptor to select on, or None when the port must be polled."""
        return self.port.fileno()

    def read(self) -> bytes:
        """The bytes received (b"" if none, or all of them discarded while muted)."""
        data = self.port.read()
        if data and self.muted:
            self.discarded += len(data)
            return b""
        return data

    def poll(self, seconds: float) -> bytes:
        """Read in a busy loop for up to ``seconds`` (wall): the first bytes, or b""."""
        end = time.perf_counter() + seconds
        while True:
            data = self.read()
            if data or time.perf_counter() > end:
                return data

    def send(self, data: bytes, now: float) -> float | None:
        """Queue ``data`` written at ``now`` through the faults; hand over what is due.
        Returns when the first byte queued may start on the line (later than ``now`` if a
        delay fault holds it), or None if nothing was queued (no data, or muted)."""
        first: float | None = None
        if data:
            if self.muted:
                self.discarded += len(data)
            else:
                for release, piece in self.faults.apply(data, now):
                    self.output.put(piece, release)
                    if first is None and piece:
                        first = release
        self.output.pump(self.port, now)
        return first

    def next_time(self) -> float | None:
        """When queued bytes are next due on the line, or None."""
        return self.output.next_time()

    @property
    def pending(self) -> int:
        """Bytes queued and not yet handed to the port."""
        return self.output.pending

    def update_mute(self, cycle: int, standing_still: bool) -> None:
        """Mute during cycles [mute_at, mute_at + mute_cycles) (``cycle``: the one running
        or about to). ``standing_still``: lockstep with no program running, when cycles do
        not advance and nothing else would end the mute."""
        schedule = self.schedule
        if schedule.mute_at is None:
            return
        muted = schedule.mute_at <= cycle < schedule.end_of_mute and not standing_still
        if muted != self.muted:
            self.muted = muted
            self.emit("mute_start" if muted else "mute_end")

    def reopen(self) -> tuple[str, int]:
        """Close the port and open it again: its path, and the queued bytes dropped."""
        dropped = self.output.clear()
        return self.port.reopen(), dropped

    def close(self) -> None:
        self.port.close()

    def summary(self) -> dict[str, Any]:
        counts = self.faults.counts
        return {
            "faults": {name: getattr(counts, name) for name in counts.__slots__},
            "muted_bytes_discarded": self.discarded,
            "line": {"written": self.output.written, "overrun": self.output.overrun},
        }

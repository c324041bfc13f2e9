"""What one run of the full loop (bench/loop_harness.py) is asked to do, :class:`LoopSpec`,
and what it left, :class:`LoopRun`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: what a SIGKILLed gateway's recording may lose: the messages of its last second (the
#: recorder flushes a chunk once its oldest message is 0.5 s old; src/valter/recording/writer.py)
RECORDING_LOSS_S = 1.0


@dataclass
class LoopSpec:
    """One run of the loop. Extra arguments go to each process as given."""

    clock: str = "lockstep"
    rings: int = 1
    points: int = 24
    speed: float = 20.0
    relay: bool = True
    #: run the scan (APPRO, ALTON, the rings, ALTOFF, DEPARTS) this many times, in a FOR loop
    repeat: int = 1
    #: the probe signs its samples and the gateway checks them (keys from `valter keys init`)
    signed: bool = True
    emulator_args: tuple[str, ...] = ()
    sensor_args: tuple[str, ...] = ()
    gateway_args: tuple[str, ...] = ()
    timeout_s: float = 120.0


@dataclass
class LoopRun:
    """What a run left: the gateway's summary (None if it gave none), the emulator's
    events and summary, the recording, the relay's counts, each process's exit code."""

    summary: dict[str, Any] | None
    events: list[dict[str, Any]]
    emulator_summary: dict[str, Any] | None
    recording: Path
    #: every recording of the run, the killed gateway's first (``recording`` is the last)
    recordings: list[Path]
    #: for the recording of each SIGKILLed gateway, the cycles it must hold: those whose
    #: telemetry the harness had received ``RECORDING_LOSS_S`` before the kill
    must_hold: dict[Path, int]
    line: dict[str, dict[str, int]]
    exit_codes: dict[str, int | None]
    notes: list[str] = field(default_factory=list)
    #: the last line of the log of each process that exited with an error (its reason)
    exit_reasons: dict[str, str] = field(default_factory=dict)

    def exit_problem(self, name: str) -> str | None:
        """``"<name> exited <code>: <its last log line>"`` if ``name`` exited with an
        error, else None."""
        code = self.exit_codes.get(name)
        if code in (0, None):
            return None
        reason = self.exit_reasons.get(name)
        return f"{name} exited {code}" + (f": {reason}" if reason else "")

    def controller_misses(self) -> list[int]:
        """Cycles whose due reply the controller did not have (its own view)."""
        return [e["cycle"] for e in self.events if e.get("event") == "reply_missed"]

    def controller_errors(self) -> list[str]:
        return [str(e.get("name")) for e in self.events if e.get("event") == "error"]

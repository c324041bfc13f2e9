"""What ``valter-emulator`` is started with: one frozen record, built from the command line
(:mod:`emulator.cli`) or directly by a test or another program, and read by
:func:`emulator.setup.build` and :class:`emulator.runner.Emulator` only (never the argparse
Namespace). docs/emulator.md describes every option; the names are the flags' names.

Units: seconds (``lockstep_grace``), milliseconds (``delay_ms``), mm and degrees (limits,
``tool``: X, Y, Z, O, A, T of the tool point relative to the flange), percent (``speed``),
probabilities in [0, 1] per written DDCMP frame (``*_rate``), controller cycles
(``mute_at``, ``estop_at``, ``reopen_at``, ``mute_cycles``, ``timeout_cycles``).
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

from valter.protocol.timing import DEFAULT_BAUD


@dataclass(frozen=True, slots=True)
class EmulatorOptions:
    """The emulator's options; see the module docstring for units."""

    # ports: the serial port is a pty (``pty``) or a device / pyserial URL (``port``)
    pty: bool = True
    port: str | None = None
    pty_link: str | None = None
    baud: int = DEFAULT_BAUD
    no_pacing: bool = False
    # clock
    clock: str = "wall"  # "wall" or "lockstep"
    realtime_priority: int = 0
    cpus: tuple[int, ...] = ()
    lockstep_grace: float = 2.0
    # controller
    program: str | None = None
    execute: str | None = None
    tool: tuple[float, ...] | None = None
    no_wrist_limits: bool = False
    tool_frame_flaw: bool = False
    speed: float = 100.0
    exit_when_done: bool = False
    # external ALTER, announced in ALTER_START
    timeout_cycles: int | None = None  # None: the line budget's default (spec TIM-9)
    feedback_joints: int = 2
    reply_lead: int | None = None
    step_limit_mm: float = 2.0
    step_limit_deg: float = 0.5
    total_limit_mm: float = 20.0
    total_limit_deg: float = 5.0
    # ground truth over Zenoh
    robot: str = "puma"
    no_truth: bool = False
    zenoh_config: str | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    insecure: bool = False
    # fault injection
    fault_seed: int = 0
    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    duplicate_rate: float = 0.0
    delay_rate: float = 0.0
    delay_ms: float = 50.0
    mute_at: int | None = None
    mute_cycles: int = 10
    estop_at: int | None = None
    reopen_at: int | None = None
    # rule-breaking faults (protocols/conformance.md)
    break_wrong_cycle: int | None = None
    break_drop_acks: bool = False
    break_late_first_request: float | None = None  # ms
    break_version_1: bool = False
    # output
    json_events: bool = False

    @classmethod
    def from_namespace(cls, args: argparse.Namespace) -> EmulatorOptions:
        """The options of parsed flags (lists become tuples)."""
        values = {}
        for f in dataclasses.fields(cls):
            value = getattr(args, f.name)
            values[f.name] = tuple(value) if isinstance(value, list) else value
        return cls(**values)

    @property
    def lockstep(self) -> bool:
        return self.clock == "lockstep"

    @property
    def paced(self) -> bool:
        """Written bytes are paced at the line rate: a pty in wall-clock mode."""
        return self.pty and not self.lockstep and not self.no_pacing

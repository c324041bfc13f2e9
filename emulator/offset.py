"""The path offset ALTER applies to the nominal set-point every 28 ms cycle (the arithmetic;
the wire session that carries the host's data is :mod:`emulator.session`).

The host (external mode) or ALTOUT (internal mode) supplies an :class:`AlterIncrement`
per cycle: dx, dy, dz in mm and rx, ry, rz in degrees (a rotation vector). The mode bits
are V+'s (ALTON): bit 0 CUMULATIVE, bit 1 WORLD (:class:`~valter.protocol.messages.AlterMode`);
clear, TOOL and non-cumulative.

- Cumulative: the offset is the literal sum of all increments received since ALTON.
- Non-cumulative: the offset is the latest data only.
- WORLD: p' = p + d, R' = exp([r]) R (rotation about WORLD axes, about the tool point).
- TOOL: p' = p + R d, R' = R exp([r]) (resolved in the moving tool frame R).
- ``tool_frame_flaw``: TOOL data resolved in the tool frame R0 as it was when ALTER started
  (p' = p + R0 d, R' = R0 exp([r]) R0^T R), the undocumented VAL-II behaviour reported in
  the comp.robotics FAQ, section 12; off by default.

Limits (the project's model, announced to the host in ALTER_START): each axis of the
per-cycle change of the offset is clamped to the step limit (flag STEP_CLAMPED) and each
axis of the offset to the total limit (flag TOTAL_CLAMPED). In non-cumulative mode the
per-cycle change is the difference between the new and the previous offset, so the step
limit bounds how fast the offset moves in either mode. A missing reply is tolerated for
``timeout_cycles`` consecutive cycles (flag REPLY_MISSED; cumulative: no increment,
non-cumulative: the offset is kept); one more raises :class:`AlterTimeout`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, NamedTuple

from valter.kinematics.rigid import IDENTITY, Mat3, Rigid, mat_mul, mat_t_mul, mat_vec
from valter.protocol.messages import NO_STATUS, AlterMode, Status
from valter.protocol.wire_types import STEP_MAX_DEG, STEP_MAX_MM, TOTAL_MAX_DEG, TOTAL_MAX_MM
from valter.schema import Float, Record, spec


class AlterIncrement(NamedTuple):
    """One cycle's ALTER data: dx, dy, dz in mm, rx, ry, rz in degrees (rotation vector)."""

    dx: float = 0.0
    dy: float = 0.0
    dz: float = 0.0
    rx: float = 0.0
    ry: float = 0.0
    rz: float = 0.0


class _Missing:
    """The host's reply for this cycle did not arrive in time."""

    _instance: _Missing | None = None

    def __new__(cls) -> _Missing:
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "MISSING"


MISSING: Final = _Missing()
ZERO: Final = AlterIncrement()


@dataclass(frozen=True)
class AlterLimits(Record):
    """Per-axis ALTER limits: per-cycle step and total offset, in mm and degrees.

    One set serves external and internal ALTER alike; external ALTER announces it in
    ALTER_START, so its range is what that message carries: from the wire's resolution
    (0.01 mm, 0.001 deg) to the largest ALTER_DATA step and ALTER_START total
    (protocols/val2-alter.md section 3)."""

    SCHEMA = "ALTER limits"

    step_mm: float = spec(
        Float(0.01, STEP_MAX_MM, "mm"), "per-cycle limit of each of dx, dy, dz", default=2.0
    )
    step_deg: float = spec(
        Float(0.001, STEP_MAX_DEG, "deg"), "per-cycle limit of each of rx, ry, rz", default=0.5
    )
    total_mm: float = spec(
        Float(0.01, TOTAL_MAX_MM, "mm"),
        "limit of each component of the total translation offset",
        default=20.0,
    )
    total_deg: float = spec(
        Float(0.001, TOTAL_MAX_DEG, "deg"),
        "limit of each component of the total rotation offset",
        default=5.0,
    )


class AlterTimeout(Exception):
    """More consecutive missing replies than ``timeout_cycles``."""

    def __init__(self, missed: int, allowed: int) -> None:
        self.missed, self.allowed = missed, allowed
        super().__init__(
            f"*ALTER communication time-out*: {missed} consecutive replies missing "
            f"(more than {allowed})"
        )


def rotation_from_vector(rx: float, ry: float, rz: float) -> Mat3:
    """exp([r]): the rotation (rows) of the rotation vector (rx, ry, rz) in degrees (Rodrigues)."""
    x, y, z = math.radians(rx), math.radians(ry), math.radians(rz)
    theta = math.sqrt(x * x + y * y + z * z)
    if theta < 1e-12:
        return IDENTITY[0]
    kx, ky, kz = x / theta, y / theta, z / theta
    c, s = math.cos(theta), math.sin(theta)
    v = 1.0 - c
    return (
        (c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s),
        (ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s),
        (kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v),
    )


def _clamp(value: float, limit: float) -> tuple[float, bool]:
    if value > limit:
        return limit, True
    if value < -limit:
        return -limit, True
    return value, False


class PathOffset:
    """The offset of one ALTON ... ALTOFF: its mode, limits, current value and missed data.

    ``start_rotation`` is the tool frame's rotation (rows, WORLD) when ALTER started; it is
    used only with ``tool_frame_flaw``.
    """

    def __init__(
        self,
        mode: AlterMode,
        *,
        internal: bool,
        limits: AlterLimits,
        timeout_cycles: int,
        start_rotation: Mat3,
        tool_frame_flaw: bool = False,
    ) -> None:
        self.mode = AlterMode(mode)
        self.internal = internal
        self.limits = limits
        self.timeout_cycles = timeout_cycles
        self.cumulative = bool(self.mode & AlterMode.CUMULATIVE)
        self.world = bool(self.mode & AlterMode.WORLD)
        self.start_rotation = start_rotation
        self.tool_frame_flaw = tool_frame_flaw
        self.offset: list[float] = [0.0] * 6
        self._shift: tuple[float, float, float] = (0.0, 0.0, 0.0)  # metres
        self._turn: Mat3 = IDENTITY[0]
        self.missed = 0

    def take(self, data: AlterIncrement | _Missing) -> Status:
        """Take this cycle's data (or MISSING) and update the offset; returns status flags.

        Raises :class:`AlterTimeout` on the ``timeout_cycles + 1``-th consecutive MISSING.
        """
        if data is MISSING:
            self.missed += 1
            if self.missed > self.timeout_cycles:
                raise AlterTimeout(self.missed, self.timeout_cycles)
            return Status.REPLY_MISSED
        self.missed = 0
        assert isinstance(data, AlterIncrement)
        if self.cumulative and not any(data):
            return NO_STATUS  # the usual "no correction" reply leaves the offset as it is
        lim = self.limits
        flags = NO_STATUS
        offset = self.offset
        for axis in range(6):
            step_limit = lim.step_mm if axis < 3 else lim.step_deg
            total_limit = lim.total_mm if axis < 3 else lim.total_deg
            value = data[axis]
            change = value if self.cumulative else value - offset[axis]
            change, step_clamped = _clamp(change, step_limit)
            total, total_clamped = _clamp(offset[axis] + change, total_limit)
            offset[axis] = total
            if step_clamped:
                flags |= Status.STEP_CLAMPED
            if total_clamped:
                flags |= Status.TOTAL_CLAMPED
        self._shift = (offset[0] * 1e-3, offset[1] * 1e-3, offset[2] * 1e-3)
        self._turn = rotation_from_vector(offset[3], offset[4], offset[5])
        return flags

    def apply(self, pose: Rigid) -> Rigid:
        """The altered tool pose ``(R, p)`` (rows, metres, WORLD) of the nominal ``pose``."""
        rotation, (px, py, pz) = pose
        turn = self._turn
        if self.world:
            dx, dy, dz = self._shift
            return mat_mul(turn, rotation), (px + dx, py + dy, pz + dz)
        frame = self.start_rotation if self.tool_frame_flaw else rotation
        dx, dy, dz = mat_vec(frame, self._shift)
        if self.tool_frame_flaw:
            # R0 exp([r]) R0^T R: the rotation about the axes of the frame at ALTON
            altered = mat_mul(mat_mul(frame, turn), mat_t_mul(frame, rotation))
        else:
            altered = mat_mul(rotation, turn)
        return altered, (px + dx, py + dy, pz + dz)

    @property
    def active_offset(self) -> bool:
        return any(self.offset)

"""The correction's linearisation at a pose, prepared in the slack for the next reply.

For fixed joints, steps 1-3 of :mod:`gateway.correction` are linear in the three measured
numbers (standoff error e_s in mm, tilt t_u and t_v in deg about the TOOL axes u and v).
:class:`Linearization` holds the PUMA 560's kinematics and the command generator of the
ALTER session and computes, at the joints predicted for a request, the Jacobian, ``K' J+``
(paper eq. 6 with the Tustin gain), the roll's motion (eq. 6's secondary term,
:mod:`gateway.redundancy`) and the mode's rotation; with the surface terms of
:mod:`gateway.surface_terms` (the estimated tilt, the standoff prediction per sample age
and the feed-forward) they make one :class:`Prepared`: plain tuples the reply path reads
with Python arithmetic, no numpy call.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gateway.config import GatewayConfig
from gateway.modes import Rows
from gateway.redundancy import puma_secondary, roll_scale
from valter.protocol import AlterStart
from valter.protocol.messages import DEG
from valter.protocol.timing import cycle_stride

#: WORLD twist (m, rad) -> ALTER units (mm, deg)
UNITS = np.array([1000.0] * 3 + [math.degrees(1.0)] * 3)
#: the most roll velocities computed a second: every cycle at 28 ms, every 5th at 4 ms,
#: the velocity held in between (the secondary task of a multi-rate loop: a slow null-space
#: motion whose joint velocity changes little in 20 ms, while the primary task, the
#: standoff, is linearised every cycle). At 4 ms cycles the roll was a third of the loop's
#: preparation, and the whole loop more than this VM's CPU gave it.
ROLL_RATE_HZ = 50.0


def beam_axes(beam_tool: tuple[float, float, float]) -> tuple[np.ndarray, ...]:
    """The beam ``b`` and the plugin's perpendicular TOOL axes ``u``, ``v = b x u``."""
    b = np.asarray(beam_tool, dtype=float)
    b = b / np.linalg.norm(b)
    x = np.array([1.0, 0.0, 0.0]) if abs(b[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = x - (x @ b) * b
    u /= np.linalg.norm(u)
    return b, u, np.cross(b, u)


def tool_from_location(location, joints_deg) -> object:
    """The TOOL transform (a :class:`valter.kinematics.Location`, flange frame) implied by a
    LOCATION_REPORT: the reported tool pose in WORLD against the flange at its joints."""
    from valter.kinematics import tool_from_pose

    pose = (location.x, location.y, location.z, location.o, location.a, location.t)
    return tool_from_pose(pose, joints_deg)


@dataclass(frozen=True, slots=True)
class Prepared:
    """The correction's linearisation for the request of ``cycle`` (mod 2**16) at
    ``joints_deg``: per WORLD component (mm, deg) the change of offset per mm of standoff
    error and per deg of tilt u and v (``gain``), the roll's change plus the feed-forward
    (``roll``), the roll about the beam alone (``roll_deg``), the error in the mode's
    frame per measured unit (``error``), and the mode's rotation ``nominal`` and its
    transpose ``nominal_t`` (rows of R and R^T, TOOL modes; None in WORLD), the tilt (deg,
    u and v) and incidence (deg) of the estimated surface at the pose, and the standoff
    prediction r(P_{c+L}) - r(P_k) of eq. S6 for a sample aged 0, 1, 2, 3 cycles
    (``range_change``, mm)."""

    cycle: int
    joints_deg: tuple[float, ...]
    gain: Rows
    roll: tuple[float, ...]
    roll_deg: float
    error: Rows
    nominal: Rows | None
    nominal_t: Rows | None
    tilt_deg: tuple[float, float] = (0.0, 0.0)
    incidence_deg: float | None = None
    range_change: tuple[float, ...] = ()


@dataclass(frozen=True, slots=True)
class SurfaceAt:
    """What the surface estimate gives at a prepared pose (:mod:`gateway.surface_terms`):
    the tilt (deg, u and v), the incidence (deg, None without an estimate), the standoff
    predictions per sample age (mm) and the feed-forward (WORLD, mm)."""

    tilt_deg: tuple[float, float]
    incidence_deg: float | None
    range_change: tuple[float, ...]
    feed_mm: np.ndarray


#: the surface terms at a pose: (cycle, tool point in mm, rotation; WORLD) -> SurfaceAt
SurfaceFn = Callable[[int, np.ndarray, np.ndarray], SurfaceAt]


def rows(a: np.ndarray) -> Rows:
    return tuple(tuple(row) for row in a.tolist())


class Linearization:
    """The kinematics and the generators of one ALTER session: ``tool`` is the TOOL
    transform (:func:`tool_from_location`); the generator runs at ``start.cycle_us``."""

    def __init__(self, config: GatewayConfig, start: AlterStart, tool) -> None:
        import pinocchio as pin

        from valter.generator import AxisTask, CommandGenerator, FrameKinematics, GeneratorConfig
        from valter.kinematics import load_puma560_model

        self.config, self.start = config, start
        self.period_s = start.cycle_us / 1e6
        self.roll_every = cycle_stride(self.period_s, ROLL_RATE_HZ)
        self.b, self.u, self.v = beam_axes(config.beam_tool)
        axis = int(np.argmax(np.abs(self.b)))
        self._others = [i for i in (0, 1, 2) if i != axis]
        self.model, self.frame_id = load_puma560_model(tool=tool, wrist_limits=False)
        frame = self.model.frames[self.frame_id].name
        self.kin = FrameKinematics(self.model, frame)
        gen_config = GeneratorConfig(gain=config.gain, period=self.period_s, pinv="normal")
        self.generator = CommandGenerator(self.kin, AxisTask(axis), gen_config)
        self.roll_generator = None
        if config.redundancy:
            roll_kin = FrameKinematics(self.model, frame)
            self.roll_generator = CommandGenerator(
                roll_kin,
                AxisTask(axis),
                gen_config,
                puma_secondary(config.objective, config.roll_speed_deg_s, roll_kin),
            )
        self._zero_error = np.zeros(5)
        self._exp3 = pin.exp3

    def roll_velocity(self, joints_deg) -> tuple[np.ndarray, float] | None:
        """The null-space roll's joint velocity (rad/s) and the objective Phi at
        ``joints_deg`` (degrees); None without redundancy. The generator's secondary term
        keeps state (its reversal damping), so call this once per roll update (every
        :attr:`roll_every` replies)."""
        if self.roll_generator is None:
            return None
        q = np.radians(np.asarray(joints_deg, dtype=float))
        res = self.roll_generator.step_error(q, self._zero_error)
        return res.secondary.copy(), float(res.phi)

    def prepare(
        self,
        joints_deg,
        cycle: int,
        surface: SurfaceFn,
        roll_qdot: np.ndarray | None,
        roll_total_deg: float,
        sent_counts: list[int],
    ) -> Prepared:
        """The linearisation at ``joints_deg`` (degrees) for the request of ``cycle``, with
        the roll velocity ``roll_qdot`` (None: no roll), the roll so far (deg) and the
        offset sent so far (wire counts, mode axes) whose rotation the TOOL modes take out
        of the actual tool rotation to get the nominal one."""
        q = np.radians(np.asarray(joints_deg, dtype=float))
        primary = self.generator.primary_map(q)  # also evaluates self.kin at q
        rotation, J6 = self.kin.rotation, self.kin.J6
        b, u, v, others = self.b, self.u, self.v, self._others
        task = np.zeros((5, 3))  # task error per mm of standoff error, per deg of tilt
        task[:3, 0] = rotation @ b / 1000.0
        task[3:, 1] = np.radians(u[others])
        task[3:, 2] = np.radians(v[others])
        gain = UNITS[:, None] * (J6 @ (self.period_s * primary @ task))
        at = surface(cycle, 1000.0 * self.kin.position, rotation)
        roll, roll_deg = np.zeros(6), 0.0
        if roll_qdot is not None:
            twist = UNITS * (J6 @ (self.period_s * roll_qdot))
            step_deg = float(twist[3:] @ (rotation @ b))
            scale = roll_scale(roll_total_deg, step_deg, self.config.roll_limit_deg)
            roll, roll_deg = scale * twist, scale * step_deg
        roll[:3] += at.feed_mm
        error = np.zeros((6, 3))
        if self.start.world:
            error[:3, 0] = rotation @ b
            error[3:, 1], error[3:, 2] = rotation @ u, rotation @ v
            nominal = nominal_t = None
        else:
            error[:3, 0] = b
            error[3:, 1], error[3:, 2] = u, v
            applied = np.radians(np.asarray(sent_counts[3:], float) / DEG)
            turned = rotation @ self._exp3(-applied)
            nominal, nominal_t = rows(turned), rows(turned.T)
        return Prepared(
            cycle & 0xFFFF,
            tuple(float(a) for a in joints_deg),
            rows(gain),
            tuple(roll.tolist()),
            roll_deg,
            rows(error),
            nominal,
            nominal_t,
            at.tilt_deg,
            at.incidence_deg,
            at.range_change,
        )

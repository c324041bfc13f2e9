"""Sensor measurement -> tool error -> command generator -> clamps -> ALTER data.

Per cycle (:meth:`Corrector.step`):

1. **Error** (TOOL frame, then WORLD for the generator): the standoff error
   ``e_s = standoff - standoff_mm`` (mm) along the beam ``b`` (a TOOL axis), and the tilt
   rotation ``r = tilt_u u + tilt_v v`` (rad) that aligns the beam with the surface
   normal, ``u``/``v`` the TOOL axes perpendicular to the beam built as the ultrasound
   plugin builds them. The 5-D task error of :class:`valter.generator.AxisTask` is
   ``[R e_s b (m, WORLD); r on the two TOOL axes other than b (rad)]``.
2. **PV law** (paper eq. 6, Tustin step of :mod:`valter.generator.generator`): the
   generator gives ``qdot = K' J+ e + K alpha (I - J+ J) grad Phi`` at the joints ``q``;
   the joint step ``dq = T qdot`` (T the ALTER period) is mapped to the tool's motion
   through the frame Jacobian, ``[dp; dr] = J6 dq`` (mm and deg, WORLD; dr a rotation
   vector). With J of full rank this is the PV law's Cartesian step ``K' T e`` in the task
   directions plus the null-space roll about the beam (:mod:`.redundancy`): the offset
   the ALTER facility applies is Cartesian, so the curvature of the joint-space line
   (``p(q + dq) - p(q) - J dq``, second order, below 0.01 mm at the step caps) is not
   part of it.
3. **Integration and mode frame**: ``(dp, dr)`` is added to the offset kept in WORLD axes,
   which is then expressed in the mode's axes: WORLD as is; TOOL ``R^T d``, ``R^T r`` with
   R the cycle's nominal tool rotation (the actual one with the applied rotation offset
   taken out). Keeping the integrator in WORLD makes the four modes give the same motion
   (the offset a TOOL-mode loop would integrate rotates with the tool).
4. **Clamps** (:func:`gateway.caps.clamp_to_caps`), in wire counts (0.01 mm, 0.001 deg)
   so every value is exact, per component and as translation and rotation vectors:
   the change of offset to ``+-step``, the offset to ``+-total`` (the smaller of the
   configured caps, the controller's limits from ALTER_START and the wire range); after a
   clamp the WORLD integrator is reset to what was sent (anti-windup).
5. **Mode**: cumulative sends the change (this cycle's increment), non-cumulative the
   whole offset. Both give the controller the same offset sequence.

Prepared in the slack, used in the reply: for fixed joints, steps 1-3 are linear in the
three measured numbers (e_s, tilt_u, tilt_v). After a reply is written,
:meth:`Corrector.prepare_roll` computes the null-space roll velocity and
:meth:`Corrector.linearize`, at the joints predicted for the next request, the Jacobian,
``K' J+``, the roll's motion, the surface terms and the mode's rotation, kept as a 6 x 3
matrix (:mod:`gateway.linearize`, :mod:`gateway.surface_terms`). The reply path
(:meth:`Corrector.step`) is then about sixty float multiply-adds in plain Python, the
clamp (:mod:`gateway.caps`, integer tests unless a cap is hit) and the encoding; what only
the record needs (the error in the mode's frame, the change and offset in mm and deg) is
computed when the record is consumed, after the reply (:class:`Correction`). numpy's
per-call overhead, and the cache misses of a process that slept for most of the cycle,
cost more than the arithmetic (docs/benchmarks.md, "Gateway reply path"). Using the
joints predicted from the feedback's rate (:class:`gateway.feedback.JointFeedback`)
instead of the request's own changes J by the change of that rate in one cycle, far below
the wire's 0.01 mm. A request for a cycle that was not prepared (the first, or after a
gap) is prepared in the reply path, flagged ``prepared_late``.

Computed ahead (wall clock): once the sample a request will be answered with is known (the
quiet window's cut-off, gateway.sample_feed), :meth:`Corrector.propose` computes its reply;
the request then only checks that it is the cycle prepared for, that its sample is that one
and that nothing in the corrector changed since, and sends it. The reply is the one
:meth:`Corrector.step` would compute at the request (one computation, :meth:`_compute`,
and one commit for both), so ``--replay`` and lockstep runs, which never propose, give the
same replies.

Without a valid measurement the corrector holds: no change, so cumulative sends zero and
non-cumulative repeats the offset.

**Honest sensing** (docs/sensing.md). A single-element probe measures no tilt: the tilt
fed to step 1 is then the one of the surface estimated from the measured surface points
(:mod:`gateway.surface_terms`), computed at the pose prepared for, and the standoff error
is predicted to the cycle the reply applies to (eq. S6). A probe that measures its tilt
(the tripod model) has it used as measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gateway.caps import Limits, clamp_to_caps
from gateway.config import GatewayConfig
from gateway.linearize import Linearization, Prepared
from gateway.modes import SCALE, Rows, from_mode, rotate
from gateway.surface_terms import SurfaceTerms
from valter.estimation import SurfaceEstimator, make_estimator
from valter.protocol import AlterData, AlterStart

_MM, _DEG = SCALE[0], SCALE[3]


@dataclass(frozen=True, slots=True)
class Measurement:
    """A validated sensor sample: the source key, its sequence number and ground-truth
    cycle (or None), standoff (mm) along the beam, tilt (deg) about the TOOL axes u and v
    when the probe measures it (None for a single transducer), the monotonic time of the
    measurement (ns) and the echo amplitude (relative to normal incidence)."""

    key: str
    seq: int
    cycle: int | None
    standoff_mm: float
    tilt_deg: tuple[float, float] | None
    mono_ns: int
    amplitude: float = 1.0


@dataclass(frozen=True, slots=True)
class Correction:
    """One cycle's result: the reply, the offset sent before and after it (wire counts,
    mode axes), the measured numbers fed in (standoff error in mm with the prediction,
    tilt u and v in deg; None while holding) and the map from them to the error in the
    mode's frame, the objective Phi, the roll added (deg), the joints (deg) the correction
    was linearised at, what happened (``flags``), the incidence (deg) between the beam and
    the estimated surface normal at the prepared pose (None without an estimate) and the
    standoff prediction added to the measured error (mm, eq. S6).

    The reply path fills it with what it has; :attr:`error`, :attr:`change` and
    :attr:`total` are computed when read, after the reply."""

    reply: AlterData
    before: list[int]
    after: list[int]
    inputs: tuple[float, float, float] | None
    error_map: Rows | None
    phi: float
    roll_deg: float
    joints_deg: tuple[float, ...]
    flags: tuple[str, ...]
    incidence_deg: float | None = None
    predicted_mm: float = 0.0

    @property
    def error(self) -> tuple[float, ...] | None:
        """The error fed in, in the mode's frame (mm along the beam, deg about u and v)."""
        if self.inputs is None or self.error_map is None:
            return None
        e_s, t_u, t_v = self.inputs
        return tuple(a * e_s + b * t_u + c * t_v for a, b, c in self.error_map)

    @property
    def change(self) -> tuple[float, ...]:
        """The change of offset (mode frame, mm and deg)."""
        return tuple((t - p) / s for t, p, s in zip(self.after, self.before, SCALE, strict=True))

    @property
    def total(self) -> tuple[float, ...]:
        """The offset after this reply (mode frame, mm and deg)."""
        return tuple(t / s for t, s in zip(self.after, SCALE, strict=True))


class Corrector:
    """The correction pipeline of one ALTER session (see the module docstring).

    ``tool`` is the TOOL transform (:func:`gateway.linearize.tool_from_location`); the
    generator runs at the session's period ``start.cycle_us``; ``estimator`` (default:
    the configured one) gives the surface terms when the probe measures no tilt.
    """

    def __init__(
        self,
        config: GatewayConfig,
        start: AlterStart,
        tool,
        estimator: SurfaceEstimator | None = None,
    ) -> None:
        self.config, self.start = config, start
        self.limits = Limits.effective(config, start)
        self.lin = Linearization(config, start, tool)
        self.period_s = self.lin.period_s
        self.generator = self.lin.generator
        # the PV law's loop gain per cycle, K' T = K T / (1 + K T / 2) (Tustin)
        kt = config.gain * self.period_s
        estimator = estimator or make_estimator(
            config.estimator, config.nominal, config.estimator_noise_mm
        )
        lin = self.lin
        self.surface = SurfaceTerms(
            estimator,
            lin.model,
            lin.frame_id,
            (lin.b, lin.u, lin.v),
            start.reply_lead,
            kt / (1.0 + 0.5 * kt),
        )
        self._correct = config.correct
        self._cumulative = start.cumulative
        self._standoff_mm = config.standoff_mm
        self._step = self.limits.step
        self._total_cap = self.limits.total
        self.prepared: Prepared | None = None
        self._roll_qdot: np.ndarray | None = None
        self._roll_calls = 0
        self._phi = math.nan
        #: the offset sent so far, wire counts in the mode's axes
        self.total = [0] * 6
        #: the PV law's integrated offset, WORLD axes, mm and deg
        self.world_offset = [0.0] * 6
        self.roll_total_deg = 0.0
        #: the reply :meth:`propose` computed; dropped by any change of the state it was
        #: computed from (the roll, the linearisation, a reply sent)
        self._ahead: _Step | None = None
        #: replies sent as :meth:`propose` computed them
        self.ahead_used = 0

    def prepare_roll(self, joints_deg) -> None:
        """Compute the null-space roll velocity (eq. 6's secondary term) at ``joints_deg``
        (degrees), for the next cycle; call after the reply is written, once per reply.
        Computed on the first of every ``roll_every`` calls and held for the others
        (:data:`gateway.linearize.ROLL_RATE_HZ`: every call at 28 ms cycles). No-op
        without redundancy."""
        self._roll_calls += 1
        if (self._roll_calls - 1) % self.lin.roll_every:
            return
        rolled = self.lin.roll_velocity(joints_deg)
        if rolled is not None:
            self._roll_qdot, self._phi = rolled
            self._ahead = None

    def linearize(self, joints_deg, cycle: int) -> Prepared:
        """Linearise the correction at ``joints_deg`` (degrees) for the request of
        ``cycle``: call after :meth:`prepare_roll`, with the joints predicted for the next
        request. Depends only on its arguments and the state the last step left (the
        offset, the roll so far, the roll velocity, the samples used), so a replay gets
        the same result."""

        def surface(c: int, position_mm: np.ndarray, rotation: np.ndarray):
            return self.surface.at(c, position_mm, rotation, self.world_offset)

        self.prepared = self.lin.prepare(
            joints_deg, cycle, surface, self._roll_qdot, self.roll_total_deg, self.total
        )
        self._ahead = None
        return self.prepared

    def propose(self, measurement: Measurement) -> None:
        """Compute ahead the reply to the request the linearisation was prepared for, with
        ``measurement`` (wall clock: in the quiet window before that request, once no
        other sample will be checked). :meth:`step` sends it unchanged when it is called
        for that cycle with that measurement and nothing in the corrector changed since;
        else it computes the reply itself. No-op until the linearisation is prepared."""
        prep = self.prepared
        if prep is not None and self._correct:
            self._ahead = self._compute(None, measurement, prep.cycle)

    def step(self, joints_deg, measurement: Measurement | None, cycle: int) -> Correction:
        """The reply to the request of ``cycle``: with the linearisation prepared for it,
        else prepared now at ``joints_deg`` (degrees); computed ahead when
        :meth:`propose` could."""
        key = cycle & 0xFFFF
        ahead, self._ahead = self._ahead, None
        if ahead is None or ahead.cycle != key or ahead.measurement is not measurement:
            ahead = self._compute(joints_deg, measurement, cycle)
        else:
            self.ahead_used += 1
        return self._commit(ahead, joints_deg)

    def _compute(self, joints_deg, measurement: Measurement | None, cycle: int) -> _Step:
        """The reply to ``cycle`` and the state after it, from the state now (changes
        nothing but a late linearisation); ``joints_deg`` None: the linearisation is
        prepared for ``cycle`` and the measurement is not None (:meth:`propose`)."""
        key = cycle & 0xFFFF
        previous = total = self.total
        world = self.world_offset
        flags: tuple[str, ...] = ()
        inputs = error_map = incidence = observed = None
        roll = predicted = 0.0
        if measurement is None:
            flags = ("hold",)
            used_joints = tuple(float(a) for a in joints_deg)
        elif not self._correct:
            used_joints = tuple(float(a) for a in joints_deg)
        else:
            prep = self.prepared
            if prep is None or prep.cycle != key:
                prep = self.linearize(joints_deg, cycle)
                flags = ("prepared_late",)
            taken = measurement.cycle
            if taken is not None:
                observed = (taken & 0xFFFF, measurement.standoff_mm, measurement.amplitude)
                age = (cycle - taken) & 0xFFFF
                ranges = prep.range_change
                predicted = ranges[age] if age < len(ranges) else 0.0
            e_s = measurement.standoff_mm - self._standoff_mm + predicted
            t_u, t_v = measurement.tilt_deg or prep.tilt_deg
            world = _integrate(world, prep.gain, prep.roll, e_s, t_u, t_v)
            mode = world if prep.nominal_t is None else rotate(prep.nominal_t, world)
            m0, m1, m2, m3, m4, m5 = mode
            wanted = [
                round(m0 * _MM), round(m1 * _MM), round(m2 * _MM),
                round(m3 * _DEG), round(m4 * _DEG), round(m5 * _DEG),
            ]  # fmt: skip
            total, clamped_step, clamped_total = clamp_to_caps(
                previous, wanted, self._step, self._total_cap
            )
            if clamped_step or clamped_total:  # anti-windup: hold what was actually sent
                flags += ("step_clamped",) * clamped_step + ("total_clamped",) * clamped_total
                sent = [t / s for t, s in zip(total, SCALE, strict=True)]
                world = from_mode(sent, prep.nominal)
            roll = prep.roll_deg
            inputs, error_map = (e_s, t_u, t_v), prep.error
            used_joints, incidence = prep.joints_deg, prep.incidence_deg
        t0, t1, t2, t3, t4, t5 = total
        if self._cumulative:
            p0, p1, p2, p3, p4, p5 = previous
            t0, t1, t2, t3, t4, t5 = t0 - p0, t1 - p1, t2 - p2, t3 - p3, t4 - p4, t5 - p5
        reply = AlterData(
            cycle & 0xFF, t0 / _MM, t1 / _MM, t2 / _MM, t3 / _DEG, t4 / _DEG, t5 / _DEG
        )
        correction = Correction(
            reply, previous, total, inputs, error_map, self._phi, roll, used_joints, flags,
            incidence, predicted,
        )  # fmt: skip
        return _Step(key, measurement, correction, world, observed)

    def _commit(self, done: _Step, joints_deg) -> Correction:
        """Make ``done`` the corrector's state: the offset sent, the WORLD integrator, the
        roll so far, and what the surface estimator is told (the joints the request was
        answered at, the sample's surface point, the offset's change)."""
        correction = done.correction
        before = self.world_offset
        if correction.inputs is not None:
            self.surface.answered(done.cycle, joints_deg)
            if done.observed is not None:
                self.surface.observed(*done.observed)
            self.roll_total_deg += correction.roll_deg
        after = done.world
        self.total, self.world_offset = correction.after, after
        self.surface.sent((after[0] - before[0], after[1] - before[1], after[2] - before[2]))
        return correction


@dataclass(frozen=True, slots=True)
class _Step:
    """One cycle computed (:meth:`Corrector._compute`): the request's cycle (mod 2**16),
    the measurement used, the correction, the WORLD offset after it (mm, deg) and the
    sample's surface point for the estimator (its cycle, standoff in mm, amplitude;
    None: none)."""

    cycle: int
    measurement: Measurement | None
    correction: Correction
    world: list[float]
    observed: tuple[int, float, float] | None


def _integrate(
    world: list[float], gain: Rows, roll: tuple[float, ...], e_s: float, t_u: float, t_v: float
) -> list[float]:
    """The PV law's step added to the WORLD offset (mm, deg): ``w + G [e_s t_u t_v] + roll``
    per component, in this order (a replay must round the same way)."""
    w0, w1, w2, w3, w4, w5 = world
    (a0, b0, c0), (a1, b1, c1), (a2, b2, c2), (a3, b3, c3), (a4, b4, c4), (a5, b5, c5) = gain
    r0, r1, r2, r3, r4, r5 = roll
    return [
        w0 + a0 * e_s + b0 * t_u + c0 * t_v + r0,
        w1 + a1 * e_s + b1 * t_u + c1 * t_v + r1,
        w2 + a2 * e_s + b2 * t_u + c2 * t_v + r2,
        w3 + a3 * e_s + b3 * t_u + c3 * t_v + r3,
        w4 + a4 * e_s + b4 * t_u + c4 * t_v + r4,
        w5 + a5 * e_s + b5 * t_u + c5 * t_v + r5,
    ]

"""The surface estimate's part of the correction, computed in the slack (docs/sensing.md).

A single-element probe measures no tilt: the tilt fed to the PV law is the one of the
surface estimated by :mod:`valter.estimation` from the measured surface points (the
beam's origin at the pose of the sample's cycle plus the standoff along the beam, eq. S1),
and the standoff error is predicted to the cycle the reply applies to (eq. S6,
:mod:`valter.estimation.latency`). :class:`SurfaceTerms` keeps what that needs across
cycles (the joints each reply used, the beam's poses, the samples not yet fed to the
estimator, the WORLD translation each reply sent) and, at the pose prepared for the next
request (:meth:`SurfaceTerms.at`), feeds the estimator, refits it and gives the tilt, the
incidence, the prediction table per sample age and the feed-forward of eq. S8. The reply
path only records (:meth:`answered`, :meth:`observed`, :meth:`sent`): appending to a
dict or a deque.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from gateway.linearize import SurfaceAt
from valter.estimation import SurfaceEstimator
from valter.estimation.dither import AmplitudeDither
from valter.estimation.latency import extrapolate, standoff_prediction

#: Sample ages (cycles) the standoff prediction is prepared for; older samples get none.
AGES = 4
#: Cycles of joints and poses kept to pair a sample with the cycle it was taken in.
POSE_HISTORY = 64
#: Cycles over which the tool's velocity is averaged for the standoff prediction.
VELOCITY_CYCLES = 6
#: Share per cycle of the offset across the beam still missing that the model's
#: feed-forward adds (eq. S8), and the most it adds per cycle (mm).
FEED_RATE = 0.05
FEED_MAX_MM = 0.1


class SurfaceTerms:
    """The estimator's terms of one ALTER session: ``model`` and ``frame_id`` the
    Pinocchio model and tool frame (pairing a sample with its pose), ``axes`` the beam b
    and the TOOL axes u, v, ``reply_lead`` L and ``loop_gain`` the PV law's gain per
    cycle K' T (the feed-forwards are divided by it)."""

    def __init__(
        self,
        estimator: SurfaceEstimator,
        model,
        frame_id: int,
        axes: tuple[np.ndarray, ...],
        reply_lead: int,
        loop_gain: float,
    ) -> None:
        import pinocchio as pin

        self.estimator = estimator
        self._model, self._frame_id, self._fk = model, frame_id, model.createData()
        self._fk_pose = pin.framesForwardKinematics
        self._b, self._u, self._v = axes
        self._lead, self._loop_gain = reply_lead, loop_gain
        self._poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # cycle: beam origin, dir
        self._origins: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=VELOCITY_CYCLES + 1)
        self._joints: dict[int, list[float]] = {}  # cycle: joints (deg) of its reply
        self._observed: deque[tuple[int, float, float]] = deque()  # cycle, standoff, echo
        self._sent: deque[tuple[float, float, float]] = deque(maxlen=AGES)  # WORLD mm
        self._dither = AmplitudeDither()
        self._dithering = False
        self._dither_axis: np.ndarray | None = None

    # --- what the reply path records ---------------------------------------------------
    def answered(self, cycle: int, joints_deg: list[float]) -> None:
        """The reply to the request of ``cycle`` (mod 2**16) was computed at ``joints_deg``
        (kept, not copied: the reply path's joints are never changed afterwards)."""
        self._joints[cycle] = joints_deg

    def observed(self, taken: int, standoff_mm: float, amplitude: float) -> None:
        """A sample taken in cycle ``taken`` (mod 2**16) was used: fed in at the next
        :meth:`at`."""
        self._observed.append((taken, standoff_mm, amplitude))

    def sent(self, change_mm: tuple[float, float, float]) -> None:
        """The WORLD translation (mm) a reply added to the offset."""
        self._sent.append(change_mm)

    # --- what the slack prepares -------------------------------------------------------
    def at(
        self, cycle: int, position_mm: np.ndarray, rotation: np.ndarray, world_offset: list[float]
    ) -> SurfaceAt:
        """The surface estimate at the pose of ``cycle`` (tool point in mm, rotation, WORLD;
        the offset so far, WORLD mm and deg): feed the samples observed since the last
        call, each with the pose of its cycle from the joints its reply used (eq. S1),
        refit, then the tilt and incidence of the estimated normal, the standoff
        predictions of eq. S6 per sample age and the feed-forward of eq. S8."""
        key = cycle & 0xFFFF
        origin, beam = position_mm.copy(), rotation @ self._b
        self._poses[key] = (origin, beam)
        self._origins.append((origin, beam))
        for history in (self._poses, self._joints):
            while len(history) > POSE_HISTORY:
                del history[next(iter(history))]
        est = self.estimator
        self._feed(est)
        est.update()
        tilt, incidence = (0.0, 0.0), None
        normal, aim = est.normal_and_aim(origin, beam)
        if normal is not None:
            incidence = math.degrees(math.acos(min(1.0, max(-1.0, -float(normal @ beam)))))
        if aim is not None:
            inward = rotation.T @ aim
            md, mu, mv = float(inward @ self._b), float(inward @ self._u), float(inward @ self._v)
            tilt = (math.degrees(math.atan2(-mv, md)), math.degrees(math.atan2(mu, md)))
        tilt = self._with_dither(cycle, beam, rotation, tilt)
        ranges = self._predictions(key, origin, beam)
        return SurfaceAt(tilt, incidence, ranges, self._feed_forward(origin, beam, world_offset))

    def _feed(self, est: SurfaceEstimator) -> None:
        while self._observed:
            taken, standoff, amplitude = self._observed.popleft()
            self._dither.observe(taken, amplitude, self._lead)
            joints = self._joints.get(taken)
            if joints is not None:
                self._fk_pose(self._model, self._fk, np.radians(joints))
                placement = self._fk.oMf[self._frame_id]
                est.add(1000.0 * placement.translation + standoff * (placement.rotation @ self._b))

    def _predictions(self, key: int, origin: np.ndarray, beam: np.ndarray) -> tuple[float, ...]:
        """Eq. S6 for a sample aged 0 .. AGES - 1 cycles, plus the feed-forward of the
        surface's range change per cycle through the PV law's gain (eq. S6'), as Python
        floats whatever an estimator returns (the reply path's arithmetic on numpy
        scalars would cost several times more)."""
        lead = self._lead
        in_flight = sum(list(self._sent)[-(lead - 1) :] if lead > 1 else [], np.zeros(3))
        oldest = self._origins[0]
        spread = max(1, len(self._origins) - 1)
        rate = ((origin - oldest[0]) / spread, (beam - oldest[1]) / spread)
        here = (origin, beam)
        range_mm = _Ranges(self.estimator)  # the same beam comes up several times
        follow = standoff_prediction(range_mm, here, extrapolate(here, rate, 1), np.zeros(3))
        follow /= self._loop_gain
        ahead = extrapolate(here, rate, lead)
        ranges = []
        for age in range(AGES):
            then = self._poses.get((key - age) & 0xFFFF, here)
            ranges.append(standoff_prediction(range_mm, then, ahead, in_flight) + follow)
        return tuple(float(r) for r in ranges)

    def _feed_forward(
        self, origin: np.ndarray, beam: np.ndarray, world_offset: list[float]
    ) -> np.ndarray:
        """Eq. S8: a share of the part of the fitted shift the beam cannot see (WORLD mm,
        at most :data:`FEED_MAX_MM`)."""
        feed = np.zeros(3)
        shift = self.estimator.displacement(origin, beam)
        if shift is not None:
            missing = shift - np.asarray(world_offset[:3])
            missing -= float(missing @ beam) * beam
            feed = FEED_RATE * missing
            size = float(np.linalg.norm(feed))
            if size > FEED_MAX_MM:
                feed *= FEED_MAX_MM / size
        return feed

    def _with_dither(self, cycle: int, beam: np.ndarray, rotation: np.ndarray, tilt):
        """``tilt`` (deg, u and v) plus the amplitude dither's rotation about the axis the
        estimator cannot see yet (eq. S9), fed through the PV law's gain."""
        axis = self.estimator.dither_axis(beam)
        if axis is None and not self._dithering:
            return tilt
        if axis is None:
            change, self._dithering = self._dither.stop(), False
            axis = self._dither_axis
        else:
            change = self._dither.command(cycle, self._lead, self._loop_gain)
            self._dithering, self._dither_axis = True, axis
        local = rotation.T @ axis
        scale = change / self._loop_gain
        return (tilt[0] + scale * float(local @ self._u), tilt[1] + scale * float(local @ self._v))


class _Ranges:
    """``estimator.range_mm`` computed once per beam (origin and direction, WORLD): eq. S6
    asks for the range of the current beam with every sample age."""

    def __init__(self, estimator: SurfaceEstimator) -> None:
        self._range_mm = estimator.range_mm
        self._known: dict[bytes, float | None] = {}

    def __call__(self, origin_mm: np.ndarray, beam: np.ndarray) -> float | None:
        key = origin_mm.tobytes() + beam.tobytes()
        if key not in self._known:
            self._known[key] = self._range_mm(origin_mm, beam)
        return self._known[key]

"""Online estimators of the scanned surface from measured surface points (WORLD, mm).

A measured surface point is the beam's origin at the TOOL pose of the cycle the sample was
taken in plus the standoff along the beam (docs/sensing.md, eq. S1). An estimator takes
those points (:meth:`SurfaceEstimator.add`), refits in the slack after a reply
(:meth:`~SurfaceEstimator.update`) and answers, for a beam, the estimated outward surface
normal where it meets the surface (:meth:`~SurfaceEstimator.normal`) and the range to it
(:meth:`~SurfaceEstimator.range_mm`). Chosen per sensor by name (:data:`ESTIMATORS`):

- ``none``: no surface model; the correction moves the probe along the beam only;
- ``cylinder``: the rigid misplacement of the nominal cylinder fitted to all points
  (:mod:`valter.estimation.cylinder_fit`), plus a quadratic along-track fit of what remains
  on the same ring within an arc window (eq. S5), which turns the normal by the residual's
  slope.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from valter.estimation.cylinder_fit import CylinderFit, CylinderModel, fit_cylinder, load_solver
from valter.workpiece import Cylinder, Workpiece

ESTIMATORS = ("none", "cylinder")
#: The fit is used once its axis position is known to this (mm, one sigma).
READY_SIGMA_MM = 2.0
#: The fit knows the axis's slopes once their sigma is below this (about 0.1 degree).
SLOPE_KNOWN = 0.00175
#: Largest along-track slope the local fit may add (about 3 degrees).
MAX_LOCAL_SLOPE = 0.05


class SurfaceEstimator(ABC):
    """The interface the gateway's correction calls (see the module docstring)."""

    name: str

    @abstractmethod
    def add(self, point_mm: np.ndarray) -> None:
        """One measured surface point (WORLD, mm)."""

    @abstractmethod
    def update(self) -> None:
        """Refit if due; called in the slack after a reply, bounded in cost."""

    @abstractmethod
    def normal(self, origin_mm: np.ndarray, beam: np.ndarray) -> np.ndarray | None:
        """Estimated outward unit normal (WORLD) where the ray meets the surface, or None
        when there is no estimate."""

    @abstractmethod
    def range_mm(self, origin_mm: np.ndarray, beam: np.ndarray) -> float | None:
        """Estimated distance (mm) along the unit ``beam`` from ``origin_mm`` to the
        surface, or None."""

    def displacement(self, origin_mm: np.ndarray, beam: np.ndarray) -> np.ndarray | None:
        """How far (WORLD, mm) the estimated surface near the beam lies from the nominal
        one, in the directions the estimate observes (eq. S8), or None."""
        return None

    def dither_axis(self, beam: np.ndarray) -> np.ndarray | None:
        """The WORLD axis about which the beam's orientation is not yet observed, for the
        amplitude dither (eq. S9), or None where no dither is wanted."""
        return None

    def aim(self, origin_mm: np.ndarray, beam: np.ndarray) -> np.ndarray | None:
        """The unit beam direction (WORLD) from ``origin_mm`` that would meet the estimated
        surface at normal incidence (eq. S7), or None. The default turns the beam onto the
        inward normal where it meets the surface now; on a convex part that overshoots
        (turning about the beam's origin moves the hit point, whose normal turns further),
        so shapes that know better override :meth:`_aim_from`."""
        return self.normal_and_aim(origin_mm, beam)[1]

    def normal_and_aim(
        self, origin_mm: np.ndarray, beam: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """:meth:`normal` and :meth:`aim` of one beam, the normal computed once."""
        n = self.normal(origin_mm, beam)
        return n, None if n is None else self._aim_from(n, origin_mm)

    def _aim_from(self, normal: np.ndarray, origin_mm: np.ndarray) -> np.ndarray:
        """The aim (eq. S7) given the estimated ``normal`` where the beam meets the surface."""
        return -normal


class NoSurface(SurfaceEstimator):
    """``none``: knows nothing about the surface."""

    name = "none"

    def add(self, point_mm: np.ndarray) -> None:
        pass

    def update(self) -> None:
        pass

    def normal(self, origin_mm: np.ndarray, beam: np.ndarray) -> np.ndarray | None:
        return None

    def range_mm(self, origin_mm: np.ndarray, beam: np.ndarray) -> float | None:
        return None


class CylinderSurface(SurfaceEstimator):
    """``cylinder``: rigid fit of the nominal cylinder plus a local along-track fit.

    ``noise_mm``: the noise of a measured point the fit weighs with (the probe's and,
    larger, that of the pose computed from the joint feedback); the fit is redone every
    ``refit_every`` points on at most ``fit_points`` of them (the newest, and the older
    ones thinned evenly); the local fit uses points within ``ring_mm`` of the beam's
    height along the axis and ``window_mm`` of arc, at least ``min_local`` of them over at
    least a third of the window, among the newest ``local_points``; ``dither``: turn on
    the amplitude dither of eq. S9 until the slopes are known.
    """

    name = "cylinder"

    def __init__(
        self,
        nominal: Cylinder,
        noise_mm: float = 0.2,
        refit_every: int = 10,
        fit_points: int = 3000,
        ring_mm: float = 2.0,
        window_mm: float = 12.0,
        min_local: int = 8,
        local_points: int = 600,
        capacity: int = 200_000,
        dither: bool = False,
    ) -> None:
        load_solver()
        self.model = CylinderModel(nominal)
        self.noise_mm, self.refit_every, self.fit_points = noise_mm, refit_every, fit_points
        self.ring_mm, self.window_mm, self.min_local = ring_mm, window_mm, min_local
        self.local_points = local_points
        self.dither = dither
        self._points = np.empty((capacity, 3))
        self._n = 0
        self._since_fit = 0
        self.fit: CylinderFit | None = None
        self.surface: Cylinder = nominal
        self.local_slope = 0.0

    @property
    def points(self) -> np.ndarray:
        """The measured points so far (N x 3, WORLD mm)."""
        return self._points[: self._n]

    def add(self, point_mm: np.ndarray) -> None:
        if self._n == len(self._points):  # full: keep every other old point
            half = self._points[: self._n : 2]
            self._n = len(half)
            self._points[: self._n] = half
        self._points[self._n] = point_mm
        self._n += 1
        self._since_fit += 1

    def update(self) -> None:
        if self._since_fit < self.refit_every or self._n < 3:
            return
        self._since_fit = 0
        points = self.points
        if len(points) > self.fit_points:
            recent = self.fit_points // 2
            older = points[:-recent]
            step = max(1, len(older) // (self.fit_points - recent))
            points = np.concatenate([older[::step], points[-recent:]])
        x0 = self.fit.x if self.ready else None  # a fit not yet ready may have wandered
        self.fit = fit_cylinder(self.model, points, self.noise_mm, x0)
        self.surface = self.fit.cylinder

    @property
    def ready(self) -> bool:
        """True once the fit locates the axis, at the height of the newest point, within
        :data:`READY_SIGMA_MM`: before, the points (a short arc) leave it undetermined and
        the estimator answers None. (One ring locates the axis at its own height long
        before it tells the slopes, which move the axis at the base.)"""
        if self.fit is None:
            return False
        m, cov = self.model, self.fit.covariance
        h = float((self._points[self._n - 1] - m.b0) @ m.a0)
        var_x = cov[0, 0] + 2 * h * cov[0, 2] + h * h * cov[2, 2]
        var_y = cov[1, 1] + 2 * h * cov[1, 3] + h * h * cov[3, 3]
        return math.sqrt(max(var_x, var_y, 0.0)) < READY_SIGMA_MM

    def range_mm(self, origin_mm: np.ndarray, beam: np.ndarray) -> float | None:
        hit = self.surface.intersect(origin_mm, beam) if self.ready else None
        return None if hit is None else hit.distance_mm

    def normal(self, origin_mm: np.ndarray, beam: np.ndarray) -> np.ndarray | None:
        if not self.ready:
            return None
        hit = self.surface.intersect(origin_mm, beam)
        if hit is None or hit.face != "side":
            return None
        n = hit.normal
        self.local_slope = self._local_slope(hit.point_mm)
        if self.local_slope:
            tangent = np.cross(self.surface.axis, n)  # direction of increasing angle
            n = n - self.local_slope * tangent
            n = n / np.linalg.norm(n)
        return n

    def dither_axis(self, beam: np.ndarray) -> np.ndarray | None:
        """The tangent ``beam x a0`` (turning the beam along the axis) until the fit knows
        the axis's slopes within :data:`SLOPE_KNOWN` (one ring does not show them), when
        the estimator was made with ``dither`` (off by default: in the demo its own swing
        cost more incidence than it saved, docs/sensing.md)."""
        if not self.dither:
            return None
        if self.fit is not None and float(self.fit.sigma[2:4].max()) < SLOPE_KNOWN:
            return None
        t = np.cross(beam, self.model.a0)
        size = float(np.linalg.norm(t))
        return None if size < 1e-6 else t / size

    def displacement(self, origin_mm: np.ndarray, beam: np.ndarray) -> np.ndarray | None:
        """Eq. S8: the fitted axis minus the nominal one at the height of ``origin_mm``,
        perpendicular to the nominal axis (the fit does not observe a shift along it)."""
        if not self.ready:
            return None
        m, (c, a, _) = self.model, self.model.axis(self.fit.x)
        h = float((origin_mm - m.b0) @ m.a0)
        fitted = c + a * (h / float(a @ m.a0))  # the fitted axis where it crosses height h
        shift = fitted - (m.b0 + h * m.a0)
        return shift - float(shift @ m.a0) * m.a0

    def _aim_from(self, normal: np.ndarray, origin_mm: np.ndarray) -> np.ndarray:
        """Eq. S7: towards the fitted axis, perpendicular to it (the one direction from the
        origin that meets the side at normal incidence), turned along the track by the
        local slope that :meth:`normal` found where the beam meets the surface now."""
        s = self.surface
        w = origin_mm - s.base_mm
        radial = w - (w @ s.axis) * s.axis
        outward = radial / np.linalg.norm(radial)
        aim = -outward
        if self.local_slope:
            aim = aim + self.local_slope * np.cross(s.axis, outward)
            aim = aim / np.linalg.norm(aim)
        return aim

    def _local_slope(self, at_mm: np.ndarray) -> float:
        """Eq. S5: the slope d(res)/d(arc) at ``at_mm`` of the quadratic fitted to the
        residuals res of the recent points on the same ring within the arc window; 0 when
        it is not significant (below twice its standard error)."""
        if self._n < self.min_local:
            return 0.0
        recent = self.points[-self.local_points :]
        s = self.surface
        h, angle = s.surface_coords(recent)
        h0, angle0 = s.surface_coords(at_mm)
        arc = np.radians((angle - angle0 + 180.0) % 360.0 - 180.0) * s.radius_mm
        near = (np.abs(h - h0) < self.ring_mm) & (np.abs(arc) < self.window_mm)
        if int(near.sum()) < self.min_local or np.ptp(arc[near]) < self.window_mm / 3:
            return 0.0
        w = recent[near] - s.base_mm
        radial = w - np.outer(w @ s.axis, s.axis)
        res = np.sqrt(np.einsum("ij,ij->i", radial, radial)) - s.radius_mm
        a = arc[near]
        design = np.column_stack([np.ones_like(a), a, a * a])
        coef, *_ = np.linalg.lstsq(design, res, rcond=None)
        spread = res - design @ coef
        dof = max(1, len(a) - 3)
        # the slope's standard error; a slope not twice its error is noise, not shape
        sigma = math.sqrt(float(spread @ spread) / dof * np.linalg.pinv(design.T @ design)[1, 1])
        slope = float(coef[1])
        if not math.isfinite(slope) or abs(slope) < 2.0 * sigma:
            return 0.0
        return max(-MAX_LOCAL_SLOPE, min(MAX_LOCAL_SLOPE, slope))


def make_estimator(name: str, nominal: Workpiece | None, noise_mm: float = 0.2) -> SurfaceEstimator:
    """The estimator called ``name`` (one of :data:`ESTIMATORS`, or ``auto``: cylinder for
    a cylinder, else none) for the ``nominal`` part."""
    if name == "auto":
        name = "cylinder" if isinstance(nominal, Cylinder) else "none"
    if name == "none":
        return NoSurface()
    if name == "cylinder":
        if not isinstance(nominal, Cylinder):
            raise ValueError(f"estimator 'cylinder' needs a cylinder workpiece, got {nominal!r}")
        return CylinderSurface(nominal, noise_mm)
    raise ValueError(f"estimator {name!r}; allowed: {', '.join(ESTIMATORS)}")

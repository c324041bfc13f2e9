"""The rigid misplacement of a cylinder fitted to measured surface points (WORLD, mm).

The true axis is the nominal one moved by five parameters ``x = (dx, dy, ax, ay, dr)``
(docs/sensing.md, eq. S2): it passes through ``b0 + dx e1 + dy e2`` with direction
``a0 + ax e1 + ay e2`` (normalised), and the radius is ``r0 + dr``; ``b0``, ``a0``, ``r0``
are the nominal base centre, axis and radius, ``e1`` the nominal surface-angle reference
(:meth:`valter.workpiece.Cylinder.surface_coords`) and ``e2 = a0 x e1``. dx, dy and dr are
in mm, ax and ay the axis slopes (mm per mm, about radians for small tilts). A point's
residual is its distance from the axis minus the radius (eq. S3); :func:`fit_cylinder`
minimises the sum of squared residuals over the noise sigma plus a weak Gaussian prior on
x (eq. S4), so that a fit of a few points (one ring determines no slope) stays at the
nominal in the directions they do not observe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from valter.workpiece import Cylinder

#: Prior standard deviations of (dx, dy, ax, ay, dr): mm, mm, slope, slope, mm.
PRIOR_SIGMA = np.array([20.0, 20.0, 0.1, 0.1, 5.0])
PARAMETERS = ("dx_mm", "dy_mm", "ax", "ay", "dr_mm")


@dataclass(frozen=True)
class CylinderFit:
    """A fit: the parameters ``x`` (see the module docstring), their covariance (from the
    Jacobian at the solution, scaled by the residuals' variance), the residuals (mm) of
    the points used and the fitted cylinder."""

    x: np.ndarray
    covariance: np.ndarray
    residuals_mm: np.ndarray
    cylinder: Cylinder

    @property
    def sigma(self) -> np.ndarray:
        """Standard deviations of the parameters (their units)."""
        return np.sqrt(np.diag(self.covariance))

    def to_dict(self) -> dict:
        tilt = np.degrees(np.arctan(self.x[2:4]))
        return {
            "parameters": dict(zip(PARAMETERS, self.x.tolist(), strict=True)),
            "sigma": dict(zip(PARAMETERS, self.sigma.tolist(), strict=True)),
            "axis_tilt_deg": tilt.tolist(),
            "residual_rms_mm": float(np.sqrt(np.mean(self.residuals_mm**2))),
            "residual_max_mm": float(np.max(np.abs(self.residuals_mm))),
            "points": len(self.residuals_mm),
            "cylinder": self.cylinder.to_dict(),
        }


class CylinderModel:
    """The nominal cylinder and its frame (b0, a0, e1, e2, r0) for :func:`fit_cylinder`."""

    def __init__(self, nominal: Cylinder) -> None:
        self.nominal = nominal
        self.b0, self.a0, self.r0 = nominal.base_mm, nominal.axis, nominal.radius_mm
        ref = np.array([1.0, 0.0, 0.0]) if abs(self.a0[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = ref - (ref @ self.a0) * self.a0
        self.e1 = e1 / np.linalg.norm(e1)
        self.e2 = np.cross(self.a0, self.e1)

    def axis(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """The point on the axis at the nominal base, the unit axis and the radius of x."""
        a = self.a0 + x[2] * self.e1 + x[3] * self.e2
        return self.b0 + x[0] * self.e1 + x[1] * self.e2, a / np.linalg.norm(a), self.r0 + x[4]

    def residuals(self, x: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Eq. S3: the distance of each point (N x 3) from the axis of x minus its radius."""
        c, a, r = self.axis(x)
        w = points - c
        radial = w - np.outer(w @ a, a)
        return np.sqrt(np.einsum("ij,ij->i", radial, radial)) - r

    def cylinder(self, x: np.ndarray) -> Cylinder:
        """The fitted cylinder (flaws and material of the nominal one)."""
        c, a, r = self.axis(x)
        n = self.nominal
        return Cylinder(c, a, r, n.height_mm, n.flaws, n.sound_speed_m_s)


def load_solver() -> None:
    """Import scipy.optimize, which takes about a second: done by whoever builds an
    estimator that fits (the gateway's warm-up), so that neither a process without one
    nor the first fit on a loop thread pays it."""
    import scipy.optimize  # noqa: F401


def fit_cylinder(
    model: CylinderModel,
    points_mm: np.ndarray,
    noise_mm: float = 0.02,
    x0: np.ndarray | None = None,
) -> CylinderFit:
    """Eq. S4: the misplacement x minimising ``sum(res_i^2) / noise^2 + sum((x_j / p_j)^2)``
    (p the :data:`PRIOR_SIGMA`), Levenberg-Marquardt from ``x0`` (default: the nominal)."""
    from scipy.optimize import least_squares  # see load_solver

    points = np.asarray(points_mm, dtype=float).reshape(-1, 3)

    def objective(x: np.ndarray) -> np.ndarray:
        return np.concatenate([model.residuals(x, points) / noise_mm, x / PRIOR_SIGMA])

    start = np.zeros(5) if x0 is None else np.asarray(x0, dtype=float)
    result = least_squares(objective, start, method="lm", x_scale=PRIOR_SIGMA / 100.0)
    residuals = model.residuals(result.x, points)
    dof = max(1, len(points) - 5)
    variance = max(float(residuals @ residuals) / dof, 1e-12) / noise_mm**2
    jtj = result.jac.T @ result.jac
    covariance = np.linalg.pinv(jtj) * variance
    return CylinderFit(result.x, covariance, residuals, model.cylinder(result.x))

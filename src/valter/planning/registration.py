"""Registration of a mesh work piece from measured surface points: point-to-plane ICP.

The part is never exactly where its model says. Given surface points measured on the real
part (WORLD, mm: the probe face plus the measured standoff along the beam), find the rigid
motion ``p -> R p + t`` that moves the NOMINAL model onto them, minimising
``sum_i (n_i . (q_i - p_i))^2`` with ``q_i`` the measured point moved back by the current
estimate and ``p_i``, ``n_i`` its closest point on the nominal region and that face's
normal (point-to-plane; Chen and Medioni 1992). Each Gauss-Newton step solves for a small
twist ``x = (w L, tau)`` about the points' centroid ``c``, rotation scaled by ``L`` (the
points' RMS distance from ``c``) so that all six components are in mm.

Observability. With noise ``sigma`` (mm) the twist's covariance is
``sigma^2 (J^T J)^-1``; the reported ``sigma`` is the larger of the probe's noise and the
residual RMS at the solution (points measured from a recorded pose scatter more than the
probe's noise, and thousands of them would otherwise make a facet's slight tilt look like
information). An eigen-direction of ``J^T J`` whose standard deviation exceeds
``max_std_mm`` is reported as unobservable (a symmetry of the probed surface: a
cylinder's roll about its axis and shift along it, a panel bent about one axis sliding
along and about that axis, a twisted blade's screw along its span): the fit's motion
along it is whatever the damped steps left there, not a measurement, and the report
names it instead of giving a number. The fit and its uncertainty hold in the observable
directions only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh

from valter.kinematics import Location
from valter.paths.scan import ScanPath, unwrap_angles
from valter.planning.mesh_workpiece import MeshWorkpiece

DAMPING = 1e-6
"""Damping of the unobservable directions in each Gauss-Newton step, relative to the
largest eigenvalue."""


class RegistrationError(Exception):
    """Too few usable points, or the fit does not converge (exit 1)."""


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation of the rotation vector ``w`` (radians)."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-15:
        return np.eye(3) + _hat(w)
    k = _hat(w / angle)
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * k @ k


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """The rotation vector (radians) of a rotation matrix (angles below 180 degrees)."""
    angle = math.acos(max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0)))
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return axis / (2.0 * math.sin(angle)) * angle


@dataclass(frozen=True)
class Direction:
    """An eigen-direction of the fit: ``twist`` the unit 6-vector ``(w L, tau)`` (rotation
    vector scaled by ``L`` to mm, translation mm) and its standard deviation (mm)."""

    twist: tuple[float, float, float, float, float, float]
    std_mm: float

    @property
    def rotation_share(self) -> float:
        """The rotation's share of the direction (0: a pure shift, 1: a pure turn)."""
        return float(np.sum(np.square(self.twist[:3])))

    def describe(self, pivot: np.ndarray) -> str:
        w, tau = np.asarray(self.twist[:3]), np.asarray(self.twist[3:])
        share = self.rotation_share
        if share < 0.05:
            return f"translation along {np.round(tau / np.linalg.norm(tau), 3).tolist()}"
        axis = np.round(w / np.linalg.norm(w), 3).tolist()
        if share > 0.95:
            return f"rotation about {axis} through about {np.round(pivot, 1).tolist()} mm"
        return (
            f"screw: rotation about {axis} with a shift along "
            f"{np.round(tau / np.linalg.norm(tau), 3).tolist()} ({100 * share:.0f} % rotation)"
        )


@dataclass
class Registration:
    """The fit: ``rotation`` and ``translation_mm`` map the nominal model onto the real
    part (``p -> R p + t``, WORLD mm); ``residual_rms_mm`` over the ``used`` points;
    ``std_mm``/``std_deg`` the standard deviations of the observable part of the fit
    (translation mm, rotation degrees, largest over axes); ``unobservable`` the directions
    not estimated."""

    rotation: np.ndarray
    translation_mm: np.ndarray
    pivot_mm: np.ndarray
    scale_mm: float
    residual_rms_mm: float
    used: int
    iterations: int
    observable: list[Direction] = field(default_factory=list)
    unobservable: list[Direction] = field(default_factory=list)

    @property
    def angle_deg(self) -> float:
        return math.degrees(float(np.linalg.norm(rotation_vector(self.rotation))))

    def unobservable_basis(self) -> np.ndarray:
        """(k, 6) orthonormal twists ``(w L, tau)`` of the unobservable directions."""
        return np.array([d.twist for d in self.unobservable]).reshape(-1, 6)

    def twist_error(self, rotation: np.ndarray, translation_mm: np.ndarray) -> np.ndarray:
        """The twist ``(w L, v)`` (mm; the matrix logarithm about the pivot, so that a
        finite motion along a symmetry stays on it) from this fit to a given true pose,
        with the unobservable directions projected out."""
        from scipy.linalg import logm

        r_d = self.rotation.T @ rotation
        t_d = self.rotation.T @ (np.asarray(translation_mm) - self.translation_mm)
        motion = np.eye(4)
        motion[:3, :3], motion[:3, 3] = r_d, t_d + r_d @ self.pivot_mm - self.pivot_mm
        log = np.real(logm(motion))
        w = np.array([log[2, 1], log[0, 2], log[1, 0]])
        x = np.concatenate([w * self.scale_mm, log[:3, 3]])
        basis = self.unobservable_basis()
        return x - basis.T @ (basis @ x)

    def to_dict(self) -> dict:
        return {
            "rotation_vector_deg": np.degrees(rotation_vector(self.rotation)).tolist(),
            "translation_mm": self.translation_mm.tolist(),
            "pivot_mm": self.pivot_mm.tolist(),
            "residual_rms_mm": self.residual_rms_mm,
            "points_used": self.used,
            "iterations": self.iterations,
            "observable_std_mm": [d.std_mm for d in self.observable],
            "unobservable": [d.describe(self.pivot_mm) for d in self.unobservable],
        }


def _direction(vector: np.ndarray, std: float) -> Direction:
    largest = int(np.argmax(np.abs(vector)))
    unit = vector if vector[largest] >= 0 else -vector
    return Direction(tuple(float(v) for v in unit), std)  # type: ignore[arg-type]


def register(
    nominal: MeshWorkpiece,
    points_mm: np.ndarray,
    *,
    region: np.ndarray | None = None,
    noise_mm: float = 0.02,
    max_std_mm: float = 0.05,
    iterations: int = 100,
    reject_mm: float = 10.0,
) -> Registration:
    """Fit the pose of the real part to ``points_mm`` (see the module docstring).

    ``region``: the faces the points were measured on (a mask; default all), so that a
    point is never matched to a face the probe did not see. Points farther than
    ``reject_mm`` from the model region (at the current estimate), or beyond five robust
    standard deviations once the fit has settled, are left out (a point measured beyond
    the region's edge then drops out instead of pulling the fit)."""
    points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    if len(points) < 6 or not np.all(np.isfinite(points)):
        raise RegistrationError(f"registration needs at least 6 finite points, got {len(points)}")
    mesh = (
        nominal.mesh
        if region is None
        else nominal.mesh.submesh([np.flatnonzero(region)], append=True)
    )
    pivot = points.mean(axis=0)
    scale = float(np.sqrt(((points - pivot) ** 2).sum(axis=1).mean()))
    rotation, translation = np.eye(3), np.zeros(3)  # nominal -> real
    limit = reject_mm
    for iteration in range(1, iterations + 1):
        used_limit = limit  # the rejection this iteration's points were kept by
        back = (points - translation) @ rotation  # measured points in the nominal frame
        closest, distance, faces = trimesh.proximity.closest_point(mesh, back)
        normals = mesh.face_normals[faces]
        residual = np.einsum("ij,ij->i", back - closest, normals)
        # the full distance, not the plane's: a point beyond the region's edge (over the
        # hole) lies close to the edge's plane but far from the edge
        keep = distance <= limit
        if keep.sum() < 6:
            raise RegistrationError(
                f"only {int(keep.sum())} points lie within {limit:g} mm of the model"
            )
        arm = back[keep] - pivot
        jac = np.hstack([np.cross(arm, normals[keep]) / scale, normals[keep]])
        info = jac.T @ jac
        values, vectors = np.linalg.eigh(info)
        std = noise_mm / np.sqrt(np.maximum(values, 1e-300))
        good = std <= max_std_mm
        gradient = vectors.T @ (jac.T @ residual[keep])
        # Gauss-Newton in the observable directions, damped in the others: they still
        # move where the data pull them (a near-symmetry), a symmetry (no pull) does not
        step = vectors @ (gradient / (values + np.where(good, 0.0, DAMPING * values[-1])))
        # D: b -> delta_r b + delta_t moves the back-projected points onto the model, so
        # the new estimate is E o D^-1 with E(p) = R p + t
        w, tau = -step[:3] / scale, -step[3:]
        delta_r = rotation_from_vector(w)
        delta_t = pivot + tau - delta_r @ pivot
        inv_r = delta_r.T
        rotation, translation = rotation @ inv_r, translation - rotation @ inv_r @ delta_t
        if iteration > 3:
            spread = 1.4826 * float(np.median(np.abs(residual[keep]))) + 1e-6
            limit = min(limit, max(5.0 * spread, 3.0 * noise_mm))
        # converged: the step in the observable directions is under 1 % of the probe's
        # noise (on a faceted model the closest faces change from step to step, so the step
        # never falls much below ~1e-4 mm) with the rejection settled (within 1 %)
        settled = iteration > 3 and limit >= 0.99 * used_limit
        if settled and np.linalg.norm(gradient[good] / values[good]) < 0.01 * noise_mm:
            break
    rms = float(np.sqrt(np.mean(residual[keep] ** 2)))
    # a posteriori: points noisier than the probe's noise (the pose they were taken at is
    # uncertain too) determine every direction less well than the probe alone would
    std = max(noise_mm, rms) / np.sqrt(np.maximum(values, 1e-300))
    good = std <= max_std_mm
    directions = [_direction(vectors[:, k], float(std[k])) for k in range(6)]
    return Registration(
        rotation, translation, pivot, scale, rms, int(keep.sum()), iteration,
        [d for d, g in zip(directions, good, strict=True) if g],
        [d for d, g in zip(directions, good, strict=True) if not g],
    )  # fmt: skip


def move_path(path: ScanPath, fit: Registration) -> ScanPath:
    """The path moved with the part: every via-point mapped by ``p -> R p + t`` (WORLD),
    its orientation turned by ``R``; O, A, T kept continuous with the planned ones. The
    work piece's description gains ``"registration": {"rotation", "translation_mm"}``, so
    `valter plan check` places the part where it was found."""
    import dataclasses

    moved = []
    for loc in path.points:
        matrix = loc.to_matrix()
        matrix[:3, :3] = fit.rotation @ matrix[:3, :3]
        matrix[:3, 3] = fit.rotation @ matrix[:3, 3] + fit.translation_mm * 1e-3
        moved.append(Location.from_matrix(matrix))
    locations = unwrap_angles([path.points[0], *moved])[1:]
    registered = {"rotation": fit.rotation.tolist(), "translation_mm": fit.translation_mm.tolist()}
    workpiece = dict(path.workpiece, registration=registered)
    return dataclasses.replace(path, points=tuple(locations), workpiece=workpiece)

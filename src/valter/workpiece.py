"""Workpiece geometry in WORLD, lengths in mm: the nominal model the scan is planned on
and the true part the simulated sensor sees (the nominal one displaced and tilted).

Two shapes, as in the seed's experiment: an upright :class:`Cylinder` (a solid rod with
flat end caps) and an infinite :class:`Plane`. Both answer a ray query
(:meth:`intersect`, used for the ultrasound beam) and give the outward unit normal at
a surface point (:meth:`normal_at`). :meth:`displaced` makes the true part from the
nominal one. ``to_dict``/:func:`workpiece_from_dict` give the JSON form used in configs::

    {"type": "cylinder", "base_mm": [x, y, z], "axis": [0, 0, 1],
     "radius_mm": 40, "height_mm": 300,
     "sound_speed_m_s": 5920,
     "flaws": [
       {"type": "flat_bottom_hole", "height_mm": 60, "angle_deg": 180,
        "diameter_mm": 4, "depth_mm": 12},
       {"type": "delamination", "height_mm": [100, 120], "angle_deg": [150, 200],
        "depth_mm": 6}]}
    {"type": "plane", "point_mm": [x, y, z], "normal": [0, 0, 1]}

A cylinder's optional ``bumps`` (:mod:`valter.workpiece_bumps`, e.g. ``"bumps": [{"height_mm":
125, "angle_deg": 30, "peak_mm": 0.5, "width_mm": 40}]``) raise its side locally; its
optional ``flaws`` (:mod:`valter.flaws`) and the sound speed of its material
(``sound_speed_m_s``, default 5920 m/s, steel) are what the simulated A-scan sees below
the surface. Positions on the side are :meth:`Cylinder.surface_coords`: the height along
the axis from the base (mm) and the angle about the axis (degrees in [-180, 180], 0 at
WORLD +X made perpendicular to the axis, or WORLD +Y for an axis along X, counter-clockwise
seen from the top); they move with the part.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from valter.flaws import Flaw, flaw_from_dict
from valter.workpiece_bumps import Bump, bump_from_dict, side_offset

_EPS_MM = 1e-9


def _vec3(name: str, value: Sequence[float] | np.ndarray) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):  # an object, a string: not numbers
        v = np.full(0, math.nan)
    # math.isfinite over the three floats: np.all(np.isfinite(v)) costs 9 us, and the
    # surface estimate intersects rays several times a cycle
    if v.shape != (3,) or not all(map(math.isfinite, v.tolist())):
        raise ValueError(f"{name} is {value!r}; allowed: three finite numbers")
    return v


def _real(value: Any) -> bool:
    """Whether ``value`` is a real number (a JSON string, list or null is not)."""
    return isinstance(value, numbers.Real)


def _unit(name: str, value: Sequence[float] | np.ndarray) -> np.ndarray:
    v = _vec3(name, value)
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ValueError(f"{name} is {value!r}; allowed: a non-zero vector")
    return v / n


def tilt_rotation(tilt_deg: Sequence[float]) -> np.ndarray:
    """Rotation matrix of a tilt: ``tilt_deg[0]`` about WORLD X, then ``tilt_deg[1]``
    about WORLD Y (degrees), i.e. ``Ry(b) @ Rx(a)``."""
    if len(tilt_deg) != 2 or not all(math.isfinite(t) for t in tilt_deg):
        raise ValueError(f"tilt_deg is {tilt_deg!r}; allowed: two finite angles in degrees")
    a, b = (math.radians(t) for t in tilt_deg)
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    return ry @ rx


@dataclass(frozen=True)
class Hit:
    """A ray's first intersection: distance along the (unit) ray in mm, the point in
    WORLD mm, the outward unit normal there and which face was hit."""

    distance_mm: float
    point_mm: np.ndarray
    normal: np.ndarray
    face: str


class Cylinder:
    """A solid circular cylinder: base centre (WORLD, mm), unit axis from the base to the
    top, radius and height (mm). The faces are ``side``, ``top`` and ``bottom``."""

    def __init__(
        self,
        base_mm: Sequence[float],
        axis: Sequence[float] = (0.0, 0.0, 1.0),
        radius_mm: float = 40.0,
        height_mm: float = 300.0,
        flaws: Sequence[Flaw] = (),
        sound_speed_m_s: float = 5920.0,
        bumps: Sequence[Bump] = (),
    ) -> None:
        self.base_mm = _vec3("base_mm", base_mm)
        self.axis = _unit("axis", axis)
        for name, value in (("radius_mm", radius_mm), ("height_mm", height_mm)):
            if not (_real(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} is {value!r}; allowed: a positive length in mm")
        self.radius_mm, self.height_mm = float(radius_mm), float(height_mm)
        speed = sound_speed_m_s
        if not (_real(speed) and math.isfinite(speed) and 100.0 <= speed <= 20_000.0):
            raise ValueError(f"sound_speed_m_s is {sound_speed_m_s!r}; allowed: 100..20000")
        self.sound_speed_m_s = float(sound_speed_m_s)
        self.flaws = tuple(flaws)
        self.bumps = tuple(bumps)
        for flaw in self.flaws:
            flaw.check_inside(self.radius_mm, self.height_mm)
        ref = np.array([1.0, 0.0, 0.0]) if abs(self.axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        ref = ref - (ref @ self.axis) * self.axis
        self._ref = ref / np.linalg.norm(ref)
        self._side = np.cross(self.axis, self._ref)

    def __repr__(self) -> str:
        return (
            f"Cylinder(base_mm={self.base_mm.tolist()}, axis={self.axis.tolist()}, "
            f"radius_mm={self.radius_mm}, height_mm={self.height_mm})"
        )

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "type": "cylinder",
            "base_mm": self.base_mm.tolist(),
            "axis": self.axis.tolist(),
            "radius_mm": self.radius_mm,
            "height_mm": self.height_mm,
        }
        if self.flaws or self.sound_speed_m_s != 5920.0:
            out["sound_speed_m_s"] = self.sound_speed_m_s
            out["flaws"] = [f.to_dict() for f in self.flaws]
        if self.bumps:
            out["bumps"] = [b.to_dict() for b in self.bumps]
        return out

    def transformed(self, rotation: np.ndarray, translation_mm: Sequence[float]) -> Cylinder:
        """The cylinder moved by ``p -> rotation @ p + translation_mm`` (WORLD, mm); its
        flaws move with it."""
        t = _vec3("translation_mm", translation_mm)
        return Cylinder(
            rotation @ self.base_mm + t,
            rotation @ self.axis,
            self.radius_mm,
            self.height_mm,
            self.flaws,
            self.sound_speed_m_s,
            self.bumps,
        )

    def surface_coords(self, points_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height along the axis from the base (mm) and angle about it (deg, see the module
        docstring) of ``points_mm`` (N x 3 or 3, WORLD mm)."""
        w = np.asarray(points_mm, dtype=float) - self.base_mm
        height = w @ self.axis
        angle = np.degrees(np.arctan2(w @ self._side, w @ self._ref))
        return height, angle

    def flaw_cover(
        self, points_mm: np.ndarray, hit_mm: np.ndarray, beam: np.ndarray
    ) -> list[tuple[np.ndarray, float]]:
        """Per planted flaw: which of ``points_mm`` (N x 3 across the beam's spot on the
        surface, WORLD mm) lie over it, and its depth (mm; refraction is not modelled)."""
        height, angle = self.surface_coords(points_mm)
        return [(f.covers(height, angle, self.radius_mm), f.depth_mm) for f in self.flaws]

    def exit_distance(self, point_mm: np.ndarray, direction: np.ndarray) -> float:
        """Path length (mm) from ``point_mm`` (on or inside the cylinder) along the unit
        ``direction`` to where the ray leaves it: the far wall the A-scan's back echo
        comes from."""
        a, r = self.axis, self.radius_mm
        w = np.asarray(point_mm, dtype=float) - self.base_mm
        d = np.asarray(direction, dtype=float)
        wa, da = float(w @ a), float(d @ a)
        w_p, d_p = w - wa * a, d - da * a
        best = math.inf
        qa = float(d_p @ d_p)
        if qa > 1e-15:
            qb, qc = 2.0 * float(w_p @ d_p), float(w_p @ w_p) - r * r
            best = (-qb + math.sqrt(max(0.0, qb * qb - 4 * qa * qc))) / (2 * qa)
        if abs(da) > 1e-15:
            for level in (0.0, self.height_mm):
                s = (level - wa) / da
                if s > _EPS_MM:
                    best = min(best, s)
        return max(0.0, best)

    def displaced(
        self,
        offset_mm: Sequence[float] = (0.0, 0.0, 0.0),
        tilt_deg: Sequence[float] = (0.0, 0.0),
        pivot_mm: Sequence[float] | None = None,
    ) -> Cylinder:
        """The cylinder tilted by ``tilt_deg`` (see :func:`tilt_rotation`) about
        ``pivot_mm`` (default: the base centre), then shifted by ``offset_mm``."""
        return _displace(self, offset_mm, tilt_deg, self.base_mm if pivot_mm is None else pivot_mm)

    def intersect(self, origin_mm: Sequence[float], direction: Sequence[float]) -> Hit | None:
        """First intersection of the ray ``origin_mm + s * direction`` (s > 0, mm; the
        direction is normalised) with the cylinder's surface, or None."""
        o, d = _vec3("origin_mm", origin_mm), _unit("direction", direction)
        a, r, height = self.axis, self.radius_mm, self.height_mm
        w = o - self.base_mm
        wa, da = float(w @ a), float(d @ a)
        w_p, d_p = w - wa * a, d - da * a
        best: tuple[float, str] | None = None

        qa = float(d_p @ d_p)
        if qa > 1e-15:
            qb = 2.0 * float(w_p @ d_p)
            qc = float(w_p @ w_p) - r * r
            disc = qb * qb - 4 * qa * qc
            if disc >= 0:
                root = math.sqrt(disc)
                for s in sorted(((-qb - root) / (2 * qa), (-qb + root) / (2 * qa))):
                    if s > _EPS_MM and 0.0 <= wa + s * da <= height:
                        best = (s, "side")
                        break
        if abs(da) > 1e-15:
            for level, face in ((0.0, "bottom"), (height, "top")):
                s = (level - wa) / da
                if s > _EPS_MM and (best is None or s < best[0]):
                    radial = w_p + s * d_p
                    if float(radial @ radial) <= r * r:
                        best = (s, face)
        if best is None:
            return None
        s, face = best
        if face == "side" and self.bumps:
            s = self._on_bumps(o, d, s)
        point = o + s * d
        return Hit(s, point, self._face_normal(point, face), face)

    def _side_error(self, point: np.ndarray) -> float:
        """Distance of ``point`` from the axis minus the side's radius there (bumps, B1)."""
        w = point - self.base_mm
        h = float(w @ self.axis)
        rho = float(np.linalg.norm(w - h * self.axis))
        angle = math.degrees(math.atan2(float(w @ self._side), float(w @ self._ref)))
        return rho - self.radius_mm - side_offset(self.bumps, h, angle, self.radius_mm)[0]

    def _on_bumps(self, o: np.ndarray, d: np.ndarray, s: float) -> float:
        """The ray's distance to the bumped side, by Newton's method from ``s``, its
        distance to the ideal side (the bumps are smooth and small against the radius)."""
        for _ in range(8):
            f = self._side_error(o + s * d)
            slope = self._side_error(o + (s + 1e-3) * d) - self._side_error(o + (s - 1e-3) * d)
            if abs(slope) < 1e-9:
                break
            step = f / (slope / 2e-3)
            s -= step
            if abs(step) < 1e-9:
                break
        return s

    def _face_normal(self, point: np.ndarray, face: str) -> np.ndarray:
        if face == "top":
            return self.axis.copy()
        if face == "bottom":
            return -self.axis
        w = point - self.base_mm
        h = float(w @ self.axis)
        radial = w - h * self.axis
        rho = float(np.linalg.norm(radial))
        e_rho = radial / rho
        if not self.bumps:
            return e_rho
        angle = math.degrees(math.atan2(float(w @ self._side), float(w @ self._ref)))
        _, slope_h, slope_s = side_offset(self.bumps, h, angle, self.radius_mm)
        n = (
            e_rho
            - slope_h * self.axis
            - slope_s * (self.radius_mm / rho) * np.cross(self.axis, e_rho)
        )
        return n / np.linalg.norm(n)

    def normal_at(self, point_mm: Sequence[float]) -> np.ndarray:
        """Outward unit normal of the face nearest to ``point_mm`` (WORLD)."""
        p = _vec3("point_mm", point_mm)
        w = p - self.base_mm
        h = float(w @ self.axis)
        rho = float(np.linalg.norm(w - h * self.axis))
        gaps = {"side": abs(rho - self.radius_mm), "bottom": abs(h), "top": abs(h - self.height_mm)}
        face = min(gaps, key=gaps.__getitem__)
        if face == "side" and rho < 1e-12:
            raise ValueError(f"point_mm {p.tolist()} is on the axis; the side normal is undefined")
        return self._face_normal(p, face)


class Plane:
    """An infinite plane through ``point_mm`` (WORLD, mm) with outward unit ``normal``."""

    def __init__(
        self, point_mm: Sequence[float], normal: Sequence[float] = (0.0, 0.0, 1.0)
    ) -> None:
        self.point_mm = _vec3("point_mm", point_mm)
        self.normal = _unit("normal", normal)

    def __repr__(self) -> str:
        return f"Plane(point_mm={self.point_mm.tolist()}, normal={self.normal.tolist()})"

    def to_dict(self) -> dict[str, Any]:
        return {"type": "plane", "point_mm": self.point_mm.tolist(), "normal": self.normal.tolist()}

    def transformed(self, rotation: np.ndarray, translation_mm: Sequence[float]) -> Plane:
        """The plane moved by ``p -> rotation @ p + translation_mm`` (WORLD, mm)."""
        t = _vec3("translation_mm", translation_mm)
        return Plane(rotation @ self.point_mm + t, rotation @ self.normal)

    def displaced(
        self,
        offset_mm: Sequence[float] = (0.0, 0.0, 0.0),
        tilt_deg: Sequence[float] = (0.0, 0.0),
        pivot_mm: Sequence[float] | None = None,
    ) -> Plane:
        """The plane tilted by ``tilt_deg`` (see :func:`tilt_rotation`) about ``pivot_mm``
        (default: its reference point), then shifted by ``offset_mm``."""
        return _displace(self, offset_mm, tilt_deg, self.point_mm if pivot_mm is None else pivot_mm)

    def intersect(self, origin_mm: Sequence[float], direction: Sequence[float]) -> Hit | None:
        """Intersection of the ray ``origin_mm + s * direction`` (s > 0) with the plane, or
        None when the ray is parallel to it or points away. Either side can be hit; the
        normal returned is always the plane's outward one."""
        o, d = _vec3("origin_mm", origin_mm), _unit("direction", direction)
        dn = float(d @ self.normal)
        if abs(dn) < 1e-15:
            return None
        s = float((self.point_mm - o) @ self.normal) / dn
        if s <= _EPS_MM:
            return None
        return Hit(s, o + s * d, self.normal.copy(), "plane")

    def normal_at(self, point_mm: Sequence[float]) -> np.ndarray:
        """The plane's outward unit normal (the same everywhere)."""
        _vec3("point_mm", point_mm)
        return self.normal.copy()


Workpiece = Cylinder | Plane


def _displace(
    shape: Workpiece,
    offset_mm: Sequence[float],
    tilt_deg: Sequence[float],
    pivot_mm: Sequence[float] | np.ndarray,
) -> Any:
    rotation = tilt_rotation(tilt_deg)
    pivot = _vec3("pivot_mm", pivot_mm)
    return shape.transformed(rotation, pivot - rotation @ pivot + _vec3("offset_mm", offset_mm))


def workpiece_from_dict(data: Mapping[str, Any]) -> Workpiece:
    """Build a workpiece from its JSON form (see the module docstring)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"workpiece is {data!r}; allowed: a JSON object")
    kind = data.get("type")
    fields = {
        "cylinder": {
            "base_mm",
            "axis",
            "radius_mm",
            "height_mm",
            "flaws",
            "sound_speed_m_s",
            "bumps",
        },
        "plane": {"point_mm", "normal"},
    }
    if not isinstance(kind, str) or kind not in fields:
        raise ValueError(f"workpiece type {kind!r}; allowed: 'cylinder', 'plane'")
    extra = set(data) - fields[kind] - {"type"}
    if extra:
        raise ValueError(
            f"workpiece {kind}: unknown key {sorted(extra)[0]!r}; allowed: {sorted(fields[kind])}"
        )
    required = "base_mm" if kind == "cylinder" else "point_mm"
    if required not in data:
        raise ValueError(f"workpiece {kind}: key {required!r} is missing")
    kwargs = {k: data[k] for k in fields[kind] if k in data}
    if "flaws" in kwargs:
        if not isinstance(kwargs["flaws"], list):
            raise ValueError(f"workpiece flaws is {kwargs['flaws']!r}; allowed: a JSON list")
        kwargs["flaws"] = [flaw_from_dict(f) for f in kwargs["flaws"]]
    if "bumps" in kwargs:
        if not isinstance(kwargs["bumps"], list):
            raise ValueError(f"workpiece bumps is {kwargs['bumps']!r}; allowed: a JSON list")
        kwargs["bumps"] = [bump_from_dict(b) for b in kwargs["bumps"]]
    return Cylinder(**kwargs) if kind == "cylinder" else Plane(**kwargs)

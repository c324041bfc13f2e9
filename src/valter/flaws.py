"""Planted flaws of a simulated cylindrical work piece, in the part's own surface
coordinates (:meth:`valter.workpiece.Cylinder.surface_coords`: height along the axis from
the base in mm, angle about the axis in degrees), so they move with the part.

A flaw is a reflector parallel to the scanned surface at ``depth_mm`` below it (measured
along the inward normal): its echo arrives ``2 depth / c`` after the front-surface echo
(c the material's sound speed) and shadows the back wall where it covers the beam.

- :class:`FlatBottomHole`: the flat end of a hole drilled from the far side, a disc of
  ``diameter_mm`` centred at (``height_mm``, ``angle_deg``);
- :class:`Delamination`: a layer separation over the patch ``height_mm`` = [lo, hi] x
  ``angle_deg`` = [lo, hi].

JSON forms (the workpiece file's ``flaws`` list)::

    {"type": "flat_bottom_hole", "height_mm": 60, "angle_deg": 180,
     "diameter_mm": 4, "depth_mm": 12}
    {"type": "delamination", "height_mm": [100, 120], "angle_deg": [150, 200], "depth_mm": 6}

A mesh part's flaw (:class:`MeshFlatBottomHole`, the ``flaws`` of a ``{"type": "mesh"}``
workpiece, :class:`valter.planning.mesh_workpiece.MeshWorkpiece`) is given in the model
file's own frame (mm): ``point_mm``, a point of the scanned surface (within
:data:`ON_SURFACE_MM` of it; it is moved onto the nearest surface point), the disc's
``diameter_mm`` and its ``depth_mm`` below that point along the surface's inward normal;
the disc lies parallel to the surface there::

    {"type": "flat_bottom_hole", "point_mm": [-33, -40, 4], "diameter_mm": 10,
     "depth_mm": 2}
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"flaw {name} is {value!r}; allowed: a finite number")
    return float(value)


def _interval(name: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ValueError(f"flaw {name} is {value!r}; allowed: [low, high]")
    lo, hi = (_finite(name, v) for v in value)
    if not lo < hi:
        raise ValueError(f"flaw {name} is {value!r}; allowed: low < high")
    return lo, hi


@dataclass(frozen=True)
class FlatBottomHole:
    """The disc end of a flat-bottom hole: centre (mm along the axis, deg about it),
    diameter and depth below the surface (mm)."""

    height_mm: float
    angle_deg: float
    diameter_mm: float
    depth_mm: float

    def covers(self, height_mm: np.ndarray, angle_deg: np.ndarray, radius_mm: float) -> np.ndarray:
        """Which surface points (arrays of height mm, angle deg) lie over the disc, with
        the arc measured at the reflector's radius ``radius_mm - depth_mm``."""
        arc = np.radians(_wrap_deg(angle_deg - self.angle_deg)) * (radius_mm - self.depth_mm)
        return (height_mm - self.height_mm) ** 2 + arc**2 <= (0.5 * self.diameter_mm) ** 2

    def check_inside(self, radius_mm: float, height_mm: float) -> None:
        if not (self.diameter_mm > 0 and 0 < self.depth_mm < 2 * radius_mm):
            raise ValueError(
                f"flat-bottom hole {self}: allowed diameter > 0 and 0 < depth < {2 * radius_mm}"
            )
        if not 0 <= self.height_mm <= height_mm:
            raise ValueError(f"flat-bottom hole {self}: height outside [0, {height_mm}] mm")

    def to_dict(self) -> dict[str, Any]:
        return {"type": "flat_bottom_hole", **self.__dict__}


@dataclass(frozen=True)
class Delamination:
    """A reflecting patch [height lo, hi] (mm) x [angle lo, hi] (deg) at ``depth_mm``."""

    height_mm: tuple[float, float]
    angle_deg: tuple[float, float]
    depth_mm: float

    def covers(self, height_mm: np.ndarray, angle_deg: np.ndarray, radius_mm: float) -> np.ndarray:
        """Which surface points (arrays of height mm, angle deg) lie over the patch."""
        lo, hi = self.angle_deg
        centre = 0.5 * (lo + hi)
        off = np.abs(_wrap_deg(angle_deg - centre))
        return (
            (self.height_mm[0] <= height_mm)
            & (height_mm <= self.height_mm[1])
            & (off <= 0.5 * (hi - lo))
        )

    def check_inside(self, radius_mm: float, height_mm: float) -> None:
        if not 0 < self.depth_mm < 2 * radius_mm:
            raise ValueError(f"delamination {self}: allowed 0 < depth < {2 * radius_mm}")
        if self.angle_deg[1] - self.angle_deg[0] > 360:
            raise ValueError(f"delamination {self}: an angle span of at most 360 deg")

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "delamination",
            "height_mm": list(self.height_mm),
            "angle_deg": list(self.angle_deg),
            "depth_mm": self.depth_mm,
        }


Flaw = FlatBottomHole | Delamination

ON_SURFACE_MM = 1.0
"""How far a mesh flaw's ``point_mm`` may lie from the part's surface (mm)."""


@dataclass(frozen=True)
class MeshFlatBottomHole:
    """A flat-bottom hole's disc under a mesh part's surface: ``point_mm`` (the model's
    frame, mm) on the surface above its centre, ``diameter_mm``, ``depth_mm`` below the
    surface along the inward normal there."""

    point_mm: tuple[float, float, float]
    diameter_mm: float
    depth_mm: float

    def __post_init__(self) -> None:
        if not self.diameter_mm > 0:
            raise ValueError(f"flaw diameter_mm is {self.diameter_mm!r}; allowed: > 0 mm")
        if not self.depth_mm > 0:
            raise ValueError(
                f"flaw depth_mm is {self.depth_mm!r} at point_mm {list(self.point_mm)}; "
                "allowed: > 0 mm below the surface"
            )

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "flat_bottom_hole",
            "point_mm": list(self.point_mm),
            "diameter_mm": self.diameter_mm,
            "depth_mm": self.depth_mm,
        }


def mesh_flaw_from_dict(data: Mapping[str, Any]) -> MeshFlatBottomHole:
    """A mesh part's flaw from its JSON form (see the module docstring); ValueError names
    what is wrong."""
    names = ("point_mm", "diameter_mm", "depth_mm")
    if not isinstance(data, Mapping) or data.get("type") != "flat_bottom_hole":
        raise ValueError(f"mesh flaw {data!r}; allowed: an object with type flat_bottom_hole")
    extra, missing = set(data) - set(names) - {"type"}, set(names) - set(data)
    if extra or missing:
        raise ValueError(
            f"mesh flaw flat_bottom_hole: unknown {sorted(extra)} / missing {sorted(missing)}; "
            f"allowed keys: {list(names)}"
        )
    point = data["point_mm"]
    if not isinstance(point, list | tuple) or len(point) != 3:
        raise ValueError(f"flaw point_mm is {point!r}; allowed: [x, y, z] in mm")
    xyz = tuple(_finite("point_mm", v) for v in point)
    return MeshFlatBottomHole(
        xyz, _finite("diameter_mm", data["diameter_mm"]), _finite("depth_mm", data["depth_mm"])
    )  # type: ignore[arg-type]


_FIELDS = {
    "flat_bottom_hole": ("height_mm", "angle_deg", "diameter_mm", "depth_mm"),
    "delamination": ("height_mm", "angle_deg", "depth_mm"),
}


def flaw_from_dict(data: Mapping[str, Any]) -> Flaw:
    """A flaw from its JSON form (see the module docstring); ValueError names what is wrong."""
    if (
        not isinstance(data, Mapping)
        or not isinstance(data.get("type"), str)
        or data["type"] not in _FIELDS
    ):
        raise ValueError(f"flaw {data!r}; allowed: an object with type {' or '.join(_FIELDS)}")
    kind = data["type"]
    names = _FIELDS[kind]
    extra = set(data) - set(names) - {"type"}
    missing = set(names) - set(data)
    if extra or missing:
        raise ValueError(
            f"flaw {kind}: unknown {sorted(extra)} / missing {sorted(missing)}; "
            f"allowed keys: {list(names)}"
        )
    if kind == "flat_bottom_hole":
        return FlatBottomHole(*(_finite(n, data[n]) for n in names))
    return Delamination(
        _interval("height_mm", data["height_mm"]),
        _interval("angle_deg", data["angle_deg"]),
        _finite("depth_mm", data["depth_mm"]),
    )


def load_flaws_file(file: Path) -> list[MeshFlatBottomHole]:
    """The flaws of a ``<part>.flaws.json`` (``{"flaws": [...]}``, as ``valter plan parts``
    writes them), each checked by :func:`mesh_flaw_from_dict`; read bounded
    (:func:`valter.argv.read_text_file`). ValueError names the file and the flaw's index."""
    import json

    from valter.argv import read_text_file

    try:
        data = json.loads(read_text_file(file))
    except (ValueError, RecursionError) as exc:  # json nests by recursion
        raise ValueError(f"{file}: cannot read its JSON ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("flaws"), list):
        raise ValueError(f'{file}: not a flaws file; allowed: {{"flaws": [...]}}')
    flaws = []
    for i, f in enumerate(data["flaws"]):
        try:
            flaws.append(mesh_flaw_from_dict(f))
        except ValueError as exc:
            raise ValueError(f"{file}: flaw {i}: {exc}") from None
    return flaws

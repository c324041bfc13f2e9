"""The shipped test parts, made here: a curved panel with a hole, a pipe elbow and a
twisted blade (``valter plan parts --out DIR``).

Each part is a closed, consistently oriented triangle mesh in its own frame, in mm: the
origin on the table plane (z = 0) under the part, +z up. Every part is a structured grid
of an upper surface and a lower one joined along their boundaries
(:func:`grid_solid`), so the meshes are watertight and the same on every run.

- ``panel``: 240 x 160 mm, 4 mm thick, bent to a 300 mm radius about an axis along Y
  (convex up, 26 mm high at the crown), with a 20 mm radius through hole centred at
  x = 40, y = 10 mm; fine enough (about 37 000 triangles) that its facets stay within
  0.01 mm of the bend, below the probe noise registration works with.
- ``elbow``: a 90-degree pipe elbow lying on the table, bend radius 160 mm, outer radius
  40 mm, wall 6 mm, the bend centred on the origin in the XY plane.
- ``blade``: an 80 mm chord, 200 mm span cambered plate (6 mm camber, 1-6 mm thick)
  twisted by 40 degrees along its span (Y), 40 mm above the table.

Every part has planted flaws (:data:`FLAWS`, :class:`valter.flaws.
MeshFlatBottomHole` in their own frame), written beside them as ``<name>.flaws.json``
(``{"flaws": [...]}``); the panel's (:data:`PANEL_FLAWS`):
10 mm flat-bottom holes 1.5-2.5 mm deep, clear of the hole and the edges, each under a
pass of the 60 mm raster of the panel placed as in docs/planning.md (the end-to-end
test's).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

PANEL_HOLE_CENTRE_MM = (40.0, 10.0)
PANEL_HOLE_RADIUS_MM = 20.0
PANEL_SIZE_MM = (240.0, 160.0)
PANEL_BEND_RADIUS_MM = 300.0
PANEL_THICKNESS_MM = 4.0


def _panel_top_z(x: float) -> float:
    """Height (mm) of the panel's upper surface at ``x`` (its frame)."""
    r, half = PANEL_BEND_RADIUS_MM, PANEL_SIZE_MM[0] / 2
    return math.sqrt(r**2 - x**2) - r + PANEL_THICKNESS_MM + r - math.sqrt(r**2 - half**2)


#: The panel's planted flaws (its frame, mm): the JSON form of valter.flaws.
PANEL_FLAWS: list[dict] = [
    {"type": "flat_bottom_hole", "point_mm": [x, y, round(_panel_top_z(x), 4)],
     "diameter_mm": 10.0, "depth_mm": depth}
    for x, y, depth in ((-33.0, -40.0, 2.0), (33.0, -50.0, 1.5), (87.0, 30.0, 2.5))
]  # fmt: skip

#: The elbow's (its frame, mm): 8 mm holes 3 mm into its 6 mm wall on the crown, under a
#: pass of the 24 mm raster of docs/planning.md's placement.
ELBOW_FLAWS: list[dict] = [
    {"type": "flat_bottom_hole", "point_mm": point, "diameter_mm": 8.0, "depth_mm": 3.0}
    for point in ([150.9, 37.5, 79.7], [95.1, 131.6, 79.9])
]

#: The blade's (its frame, mm): 6 mm holes 2 mm deep on its upper face, under a pass of
#: the 24 mm raster of docs/planning.md's placement.
BLADE_FLAWS: list[dict] = [
    {"type": "flat_bottom_hole", "point_mm": point, "diameter_mm": 6.0, "depth_mm": 2.0}
    for point in ([-18.3, 105.7, 41.0], [11.5, 149.33, 55.11])
]

FLAWS: dict[str, list[dict]] = {"panel": PANEL_FLAWS, "elbow": ELBOW_FLAWS, "blade": BLADE_FLAWS}
"""Each part's planted flaws, written as ``<name>.flaws.json``."""


def grid_solid(top: np.ndarray, bottom: np.ndarray, periodic_i: bool) -> trimesh.Trimesh:
    """A closed mesh from two (ni, nj, 3) grids of the same topology, joined at the grid's
    boundary (j = 0 and j = nj - 1; with ``periodic_i`` False also i = 0 and i = ni - 1).
    Faces are wound consistently, outward."""
    ni, nj, _ = top.shape
    index = np.arange(ni * nj).reshape(ni, nj)
    rows = range(ni if periodic_i else ni - 1)
    quads = [(index[i, j], index[(i + 1) % ni, j], index[(i + 1) % ni, j + 1], index[i, j + 1])
             for i in rows for j in range(nj - 1)]  # fmt: skip
    offset = ni * nj
    faces = []
    for a, b, c, d in quads:
        faces += [(a, b, c), (a, c, d), (a + offset, c + offset, b + offset),
                  (a + offset, d + offset, c + offset)]  # fmt: skip
    # walls: each boundary edge is traversed against its upper face's direction
    walls = [(index[(i + 1) % ni, 0], index[i, 0]) for i in rows]
    walls += [(index[i, nj - 1], index[(i + 1) % ni, nj - 1]) for i in rows]
    if not periodic_i:
        walls += [(index[0, j], index[0, j + 1]) for j in range(nj - 1)]
        walls += [(index[ni - 1, j + 1], index[ni - 1, j]) for j in range(nj - 1)]
    for a, b in walls:
        faces += [(a, b, b + offset), (a, b + offset, a + offset)]
    vertices = np.concatenate([top.reshape(-1, 3), bottom.reshape(-1, 3)])
    mesh = trimesh.Trimesh(vertices, np.array(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _rectangle_exit(centre: np.ndarray, angle: float, half: tuple[float, float]) -> np.ndarray:
    """Where the ray from ``centre`` at ``angle`` (radians) leaves the rectangle +-half."""
    direction = np.array((math.cos(angle), math.sin(angle)))
    steps = []
    for axis in (0, 1):
        if abs(direction[axis]) > 1e-12:
            bound = half[axis] if direction[axis] > 0 else -half[axis]
            steps.append((bound - centre[axis]) / direction[axis])
    return centre + min(steps) * direction


def panel(angles: int = 192, rings: int = 48) -> trimesh.Trimesh:
    """The curved panel with a hole (see the module docstring)."""
    half = (PANEL_SIZE_MM[0] / 2, PANEL_SIZE_MM[1] / 2)
    centre = np.array(PANEL_HOLE_CENTRE_MM)
    corners = [math.atan2(sy * half[1] - centre[1], sx * half[0] - centre[0])
               for sx in (-1, 1) for sy in (-1, 1)]  # fmt: skip
    uniform = np.linspace(-math.pi, math.pi, angles, endpoint=False)
    thetas = np.sort(np.concatenate([uniform, np.array(corners)]))
    flat = np.empty((len(thetas), rings, 2))
    for i, theta in enumerate(thetas):
        inner = centre + PANEL_HOLE_RADIUS_MM * np.array((math.cos(theta), math.sin(theta)))
        outer = _rectangle_exit(centre, theta, half)
        for j, s in enumerate(np.linspace(0.0, 1.0, rings)):
            flat[i, j] = inner + s * (outer - inner)
    radius = PANEL_BEND_RADIUS_MM
    x, y = flat[..., 0], flat[..., 1]
    height = np.sqrt(radius**2 - x**2)
    normal = np.stack([x / radius, np.zeros_like(x), height / radius], axis=-1)
    lift = PANEL_THICKNESS_MM + radius - math.sqrt(radius**2 - half[0] ** 2)
    top = np.stack([x, y, height - radius + lift], axis=-1)
    return grid_solid(top, top - PANEL_THICKNESS_MM * normal, periodic_i=True)


def elbow(around: int = 128, along: int = 64) -> trimesh.Trimesh:
    """The pipe elbow (see the module docstring)."""
    bend, outer, inner = 160.0, 40.0, 34.0
    theta = np.linspace(0.0, 2 * math.pi, around, endpoint=False)[:, None]
    phi = np.linspace(0.0, math.pi / 2, along)[None, :]
    radial = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
    centre = bend * radial + np.array((0.0, 0.0, outer))
    up = np.array((0.0, 0.0, 1.0))

    def ring(r: float) -> np.ndarray:
        return centre + r * (np.cos(theta)[..., None] * radial + np.sin(theta)[..., None] * up)

    return grid_solid(ring(outer), ring(inner), periodic_i=True)


def blade(chord_n: int = 33, span_n: int = 81) -> trimesh.Trimesh:
    """The twisted blade (see the module docstring)."""
    chord, span, camber, twist_deg, height = 80.0, 200.0, 6.0, 40.0, 40.0
    u = np.linspace(-1.0, 1.0, chord_n)[:, None]
    v = np.linspace(0.0, 1.0, span_n)[None, :]
    x = 0.5 * chord * u + 0.0 * v
    mid = camber * (1.0 - u**2) + 0.0 * v
    half = 0.5 * (1.0 + 5.0 * (1.0 - u**2)) + 0.0 * v
    twist = np.radians(twist_deg) * v + 0.0 * u

    def surface(offset: np.ndarray) -> np.ndarray:
        z = mid + offset
        c, s = np.cos(twist), np.sin(twist)
        return np.stack([c * x - s * z, span * v + 0.0 * u, s * x + c * z + height], axis=-1)

    return grid_solid(surface(half), surface(-half), periodic_i=False)


PARTS: dict[str, Callable[[], trimesh.Trimesh]] = {"panel": panel, "elbow": elbow, "blade": blade}


def flaws_file(model: Path) -> Path:
    """The planted flaws' file of a model: ``<stem>.flaws.json`` beside it."""
    return model.with_name(f"{model.stem}.flaws.json")


def write_parts(directory: Path, suffix: str = "stl") -> list[Path]:
    """Write every part as ``<name>.<suffix>`` (stl, obj or ply) into ``directory``, and
    its planted flaws (:data:`FLAWS`) as ``<name>.flaws.json``."""
    if suffix not in ("stl", "obj", "ply"):
        raise ValueError(f"format {suffix!r}; allowed: stl, obj, ply")
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, make in PARTS.items():
        target = directory / f"{name}.{suffix}"
        make().export(target)
        written.append(target)
        if name in FLAWS:
            flaws = flaws_file(target)
            flaws.write_text(json.dumps({"flaws": FLAWS[name]}, indent=1) + "\n")
            written.append(flaws)
    return written

"""Raster (boustrophedon) scans over a selected region of a mesh work piece.

The region is the set of faces whose outward normal lies within a cone (``cone_deg``
about ``cone_axis``), optionally whose centroid lies in a WORLD box (mm), and that no
other part of the mesh hides along their normal. The scan
looks along ``-v``, the region's area-weighted mean normal: pass lines ``index_mm`` apart
run along the heading ``u`` (the horizontal direction from the robot's base to the
region, or ``heading``) projected normal to ``v``, in alternating directions, sampled
every ``step_mm``. Each sample is a ray cast along ``-v``; where it hits a selected face
the probe is put ``standoff_mm`` from the hit along the surface normal averaged (by
area) over the faces within ``footprint_mm`` of it on the same side; where it misses
(a hole, an edge) or hits an unselected face the pass is cut. Each run of a pass gets a
lead-in and a lead-out ``lead_mm`` long along its tangent, a lift of ``lift_mm`` along the
normal at both ends, and the travel between runs goes up to a safe level above the whole
region unless the straight move stays ``lift_mm / 2`` clear of the surface.

The probe TOOL (:func:`probe_tool`): a straight holder ``probe_mm`` along the flange's
approach with the beam leaning ``tilt_deg`` from it. In the TOOL frame the beam is
:data:`MESH_BEAM_TOOL` = +x and the tool's approach axis (z) is the heading ``u`` turned
normal to the beam, so with the beam down the location has A and T near 0: far from
VAL's O/T degeneracy at A = +-90.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from valter.kinematics import Location
from valter.paths.scan import ScanPath, speed_for_surface, unwrap_angles
from valter.planning.errors import EmptySelectionError
from valter.planning.mesh_workpiece import MeshWorkpiece
from valter.planning.reach import choose_config

MESH_BEAM_TOOL = (1.0, 0.0, 0.0)
"""The beam's unit direction in the mesh probe's TOOL frame before its labelling turn
(:func:`best_labelling`); the path's ``beam_tool`` is the turned one."""


def probe_tool(
    probe_mm: float, tilt_deg: float = 30.0, labelling: np.ndarray | None = None
) -> Location:
    """TOOL of the straight holder: the tool point ``probe_mm`` along the flange approach;
    the beam (tool +x) leans ``tilt_deg`` from the flange approach about the tool y axis,
    towards the heading (tool +z), so the wrist rides behind the probe and away from its
    singularity. In the tool frame the flange approach is ``(cos a, 0, -sin a)``;
    ``labelling`` (see :func:`best_labelling`) turns the tool frame, beam and all."""
    if not (math.isfinite(probe_mm) and probe_mm > 0):
        raise ValueError(f"probe_mm = {probe_mm!r}; it must be > 0 mm")
    if not (math.isfinite(tilt_deg) and 0.0 <= tilt_deg < 90.0):
        raise ValueError(f"tilt_deg = {tilt_deg!r}; allowed [0, 90) degrees")
    a = math.radians(tilt_deg)
    flange_in_tool = np.array(
        [[-math.sin(a), 0.0, math.cos(a)], [0.0, 1.0, 0.0], [-math.cos(a), 0.0, -math.sin(a)]]
    )
    matrix = np.eye(4)
    matrix[:3, :3] = flange_in_tool.T @ (np.eye(3) if labelling is None else labelling)
    matrix[2, 3] = probe_mm * 1e-3
    return Location.from_matrix(matrix)


@dataclass(frozen=True)
class Selection:
    """Faces with normal within ``cone_deg`` of ``cone_axis`` and centroid in the box
    ``box_min_mm``..``box_max_mm`` (WORLD, either None: unbounded)."""

    cone_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    cone_deg: float = 45.0
    box_min_mm: tuple[float, float, float] | None = None
    box_max_mm: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        axis = np.asarray(self.cone_axis, dtype=float)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
            raise ValueError(f"cone axis {self.cone_axis!r}; allowed: a non-zero 3-vector")
        if not 0.0 < self.cone_deg <= 180.0:
            raise ValueError(f"cone_deg = {self.cone_deg!r}; allowed (0, 180] degrees")

    def faces(self, part: MeshWorkpiece) -> np.ndarray:
        """Boolean mask over the part's faces."""
        axis = np.asarray(self.cone_axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        mask = part.mesh.face_normals @ axis >= math.cos(math.radians(self.cone_deg)) - 1e-12
        centroids = part.mesh.triangles_center
        if self.box_min_mm is not None:
            mask &= np.all(centroids >= np.asarray(self.box_min_mm), axis=1)
        if self.box_max_mm is not None:
            mask &= np.all(centroids <= np.asarray(self.box_max_mm), axis=1)
        return mask

    def describe(self) -> str:
        box = ""
        if self.box_min_mm is not None or self.box_max_mm is not None:
            box = f", centroid in the box {self.box_min_mm} .. {self.box_max_mm} mm"
        return f"normal within {self.cone_deg:g} deg of {tuple(self.cone_axis)}{box}"


@dataclass(frozen=True)
class RasterSettings:
    """Scan parameters, mm and mm/s (see the module docstring)."""

    standoff_mm: float = 20.0
    index_mm: float = 8.0
    step_mm: float = 5.0
    surface_speed_mm_s: float = 20.0
    footprint_mm: float = 5.0
    lead_mm: float = 10.0
    lift_mm: float = 30.0
    probe_mm: float = 150.0
    tilt_deg: float = 30.0
    heading: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("index_mm", "step_mm", "footprint_mm", "probe_mm", "surface_speed_mm_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} = {value!r}; it must be > 0")
        for name in ("standoff_mm", "lead_mm", "lift_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} = {value!r}; it must be >= 0")


@dataclass(frozen=True)
class RasterPlan:
    """The path, the selected faces, and counts: ``runs`` scanned, ``lifts`` between them."""

    path: ScanPath
    selected: np.ndarray
    runs: int
    lifts: int
    info: dict[str, Any] = field(default_factory=dict)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _frame(part: MeshWorkpiece, mask: np.ndarray, heading: tuple | None):
    """(v, u, w): view normal, pass direction, index direction (unit, WORLD)."""
    areas = part.mesh.area_faces[mask]
    mean = (part.mesh.face_normals[mask] * areas[:, None]).sum(axis=0)
    v = _unit(mean) if np.linalg.norm(mean) > 1e-6 * areas.sum() else np.array((0.0, 0, 1))
    if heading is None:
        centre = part.mesh.triangles_center[mask].mean(axis=0)
        h = np.array((centre[0], centre[1], 0.0))
        if np.linalg.norm(h) < 1e-6:
            h = np.array((1.0, 0.0, 0.0))
    else:
        h = np.asarray(heading, dtype=float)
    u = h - (h @ v) * v
    if np.linalg.norm(u) < 1e-6:
        raise ValueError(f"heading {tuple(h)} is parallel to the scan's view direction {v}")
    u = _unit(u)
    return v, u, np.cross(v, u)


def _smoothed_normals(
    part: MeshWorkpiece, tree: cKDTree, points: np.ndarray, faces: np.ndarray, radius: float
) -> np.ndarray:
    """Area-weighted normals of the faces (centroids in ``tree``) within ``radius`` of each
    point, on its side of the part."""
    mesh = part.mesh
    normals = np.empty((len(points), 3))
    for k, (point, face) in enumerate(zip(points, faces, strict=True)):
        own = mesh.face_normals[face]
        near = np.array([*tree.query_ball_point(point, radius), face])
        keep = near[mesh.face_normals[near] @ own > 0.5]
        normals[k] = _unit((mesh.face_normals[keep] * mesh.area_faces[keep, None]).sum(axis=0))
    return normals


def _rotation(normal: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Tool frame: x along the beam (-normal), z the heading normal to it."""
    x = -normal
    z = heading - (heading @ x) * x
    if np.linalg.norm(z) < 1e-6:
        raise ValueError("the surface normal is parallel to the heading; choose --heading")
    z = _unit(z)
    return np.column_stack([x, np.cross(z, x), z])


def _location(position: np.ndarray, rotation: np.ndarray) -> Location:
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = rotation, position * 1e-3
    return Location.from_matrix(matrix)


def unoccluded(part: MeshWorkpiece, mask: np.ndarray) -> np.ndarray:
    """``mask`` without the faces that another part of the mesh hides along their own
    normal (the probe and its holder come from outside: not the inside of a pipe, nor a
    floor under an overhang)."""
    faces = np.flatnonzero(mask)
    normals = part.mesh.face_normals[faces]
    origins = part.mesh.triangles_center[faces] + 1e-3 * normals
    distance, _, _ = part.intersect_many(origins, normals)
    out = mask.copy()
    out[faces] = np.isnan(distance)
    return out


def _turns() -> list[np.ndarray]:
    """The 24 rotations that map the coordinate axes onto themselves."""
    out = []
    for perm in ((0, 1, 2), (1, 2, 0), (2, 0, 1), (0, 2, 1), (2, 1, 0), (1, 0, 2)):
        for signs in np.ndindex(2, 2, 2):
            q = np.zeros((3, 3))
            for row, (col, sign) in enumerate(zip(perm, signs, strict=True)):
                q[row, col] = -1.0 if sign else 1.0
            if np.linalg.det(q) > 0:
                out.append(q)
    return out


def oat_margin(locations: list[Location]) -> float:
    """Degrees from the nearest trouble: O or T at +-180, A at +-90 (VAL's degeneracy)."""
    return min(min(180.0 - abs(p.o), 180.0 - abs(p.t), 90.0 - abs(p.a)) for p in locations)


def best_labelling(positions: np.ndarray, rotations: list[np.ndarray]) -> np.ndarray:
    """The axis-aligned turn ``Q`` of the TOOL frame (locations ``R @ Q``) that keeps the
    path's O, A and T farthest from +-180 and A from +-90 (:func:`oat_margin`). The
    holder is unchanged: only the frame the controller's O, A, T describe turns."""
    sample = np.linspace(0, len(rotations) - 1, min(len(rotations), 200)).astype(int)
    best = (-math.inf, np.eye(3))
    for q in _turns():
        margin = oat_margin([_location(positions[i], rotations[i] @ q) for i in sample])
        if margin > best[0] + 1e-9:
            best = (margin, q)
    return best[1]


def raster_path(
    part: MeshWorkpiece,
    selection: Selection = Selection(),
    settings: RasterSettings = RasterSettings(),
    *,
    name: str = "RASTER",
    config: str = "",
) -> RasterPlan:
    """Plan the raster (see the module docstring). The path's configuration is
    ``config`` (keywords) or, empty, the best of the 8 (:func:`choose_config`). Raises
    :class:`EmptySelectionError`, or :class:`~valter.planning.reach.PathError` when the
    path is unreachable."""
    mask = unoccluded(part, selection.faces(part))
    if not mask.any():
        low, high = part.mesh.bounds
        raise EmptySelectionError(
            f"no face of the model has its {selection.describe()}; the model spans "
            f"{np.round(low, 1).tolist()} .. {np.round(high, 1).tolist()} mm"
        )
    v, u, w = _frame(part, mask, settings.heading)
    vertices = part.mesh.vertices[np.unique(part.mesh.faces[mask])]
    us, ws, hs = vertices @ u, vertices @ w, part.mesh.vertices @ v
    along = np.linspace(us.min(), us.max(), max(2, math.ceil(np.ptp(us) / settings.step_mm) + 1))
    lines = np.arange(ws.min() + settings.index_mm / 2, ws.max(), settings.index_mm)
    if len(lines) == 0:
        lines = np.array([0.5 * (ws.min() + ws.max())])
    top = float(hs.max()) + 10.0
    grid_u, grid_w = np.meshgrid(along, lines)
    origins = grid_u.reshape(-1, 1) * u + grid_w.reshape(-1, 1) * w + top * v
    _, hits, faces = part.intersect_many(origins, np.tile(-v, (len(origins), 1)))
    valid = (faces >= 0) & mask[np.maximum(faces, 0)]
    hits, faces, valid = (
        a.reshape(len(lines), len(along), *a.shape[1:]) for a in (hits, faces, valid)
    )
    runs: list[tuple[np.ndarray, np.ndarray]] = []
    for k in range(len(lines)):
        idx = np.flatnonzero(valid[k])
        pieces = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if len(idx) else []
        pieces = [p for p in pieces if len(p) >= 2]
        if k % 2:
            pieces = [p[::-1] for p in reversed(pieces)]
        runs += [(hits[k, p], faces[k, p]) for p in pieces]
    if not runs:
        raise EmptySelectionError(
            f"the selection ({selection.describe()}) has {int(mask.sum())} faces but no pass "
            f"of {settings.index_mm:g} mm index and {settings.step_mm:g} mm step lands on it"
        )
    safe_level = float(hs.max()) + settings.standoff_mm + settings.lift_mm
    points: list[tuple[np.ndarray, np.ndarray, bool]] = []
    lifts = 0
    tree = cKDTree(part.mesh.triangles_center)
    for number, (surface, run_faces) in enumerate(runs):
        normals = _smoothed_normals(part, tree, surface, run_faces, settings.footprint_mm)
        probe = surface + settings.standoff_mm * normals
        rotations = [_rotation(n, u) for n in normals]
        t_in, t_out = _unit(probe[1] - probe[0]), _unit(probe[-1] - probe[-2])
        lead_in = probe[0] - settings.lead_mm * t_in
        lead_out = probe[-1] + settings.lead_mm * t_out
        lift_in = lead_in + settings.lift_mm * normals[0]
        if number:
            previous = points[-1][0]
            if not _clear(part, previous, lift_in, v, settings):
                points.append((previous + (safe_level - previous @ v) * v, points[-1][1], False))
                points.append((lift_in + (safe_level - lift_in @ v) * v, rotations[0], False))
            lifts += 1
        points.append((lift_in, rotations[0], False))
        points.append((lead_in, rotations[0], False))
        points += [(p, r, i > 0) for i, (p, r) in enumerate(zip(probe, rotations, strict=True))]
        points.append((lead_out, rotations[-1], False))
        points.append((lead_out + settings.lift_mm * normals[-1], rotations[-1], False))
    positions = np.array([p for p, _, _ in points])
    q = best_labelling(positions, [r for _, r, _ in points])
    locations = unwrap_angles([_location(p, r @ q) for p, r, _ in points])
    scanning = [s for _, _, s in points]
    surface_track = (
        np.array([p for p, _, _ in points])
        - settings.standoff_mm * np.array([r[:, 0] * -1.0 for _, r, _ in points]) * -1.0
    )
    speed = speed_for_surface(locations, scanning, surface_track, settings.surface_speed_mm_s)
    params = {k: getattr(settings, k) for k in settings.__dataclass_fields__}
    params.update(selection=selection.describe(), heading=np.round(u, 6).tolist())
    tool = probe_tool(settings.probe_mm, settings.tilt_deg, q)
    beam_tool = tuple(float(v) for v in np.round(q.T @ MESH_BEAM_TOOL, 12))
    path = ScanPath(
        name, tool, beam_tool, tuple(locations), tuple(scanning),  # type: ignore[arg-type]
        settings.standoff_mm, speed, config=config, approach_mm=0.0, workpiece=part.to_dict(),
        params=params,
    )  # fmt: skip
    path = dataclasses.replace(path, config=str(choose_config(path, config).config))
    info = {"view": v.tolist(), "heading": u.tolist(), "lines": len(lines)}
    return RasterPlan(path, mask, len(runs), lifts, info)


def _clear(
    part: MeshWorkpiece, start: np.ndarray, end: np.ndarray, v: np.ndarray, s: RasterSettings
) -> bool:
    """Whether the straight move start -> end stays ``lift_mm / 2`` above the surface."""
    count = max(2, math.ceil(np.linalg.norm(end - start) / s.step_mm) + 1)
    samples = start + np.linspace(0.0, 1.0, count)[:, None] * (end - start)
    distance, _, _ = part.intersect_many(samples, np.tile(-v, (count, 1)))
    below = distance[np.isfinite(distance)]
    above, _, _ = part.intersect_many(samples, np.tile(v, (count, 1)))
    return bool(np.all(below >= s.lift_mm / 2) and not np.any(np.isfinite(above)))

"""A triangulated work piece (STL, OBJ, PLY through trimesh) with the ray-hit interface of
:mod:`valter.workpiece`: :meth:`MeshWorkpiece.intersect` (the ultrasound beam) and
:meth:`MeshWorkpiece.normal_at`, in WORLD mm.

A model file is in the part's own frame (mm); :meth:`MeshWorkpiece.load` places it in
WORLD by ``at_mm`` (where the part's origin goes) and ``yaw_deg`` (a turn about WORLD +Z,
applied first). Ray casting uses trimesh's Embree intersector (embreex): Embree finds the
face in float32, trimesh puts the hit on that face's plane in float64 (on the shipped panel
the same faces and distances within 1e-13 mm as trimesh's own float64 intersector, about
five times faster a ray).

Planted flaws (:class:`valter.flaws.MeshFlatBottomHole`, the JSON's ``flaws``, in the model
file's frame) become discs in WORLD (:class:`PlacedDisc`) that move with the part; the
simulated A-scan (:mod:`valter.sensors.ascan`) sees them through :meth:`MeshWorkpiece.
flaw_cover`, the back wall through :meth:`MeshWorkpiece.exit_distance`. The material's
``sound_speed_m_s`` (default 5920 m/s, steel) sets the echoes' delays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from trimesh.ray import ray_pyembree

from valter.flaws import MeshFlatBottomHole, mesh_flaw_from_dict
from valter.planning.errors import ModelError
from valter.planning.flaw_placement import PlacedDisc, place_disc
from valter.workpiece import Hit, tilt_rotation

MODEL_SUFFIXES = (".stl", ".obj", ".ply")


def yaw_rotation(yaw_deg: float) -> np.ndarray:
    """3x3 rotation about WORLD +Z by ``yaw_deg`` degrees."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def read_mesh(path: str | Path) -> trimesh.Trimesh:
    """Load ``path`` as one triangle mesh (mm); :class:`ModelError` says what is wrong."""
    path = Path(path)
    if path.suffix.lower() not in MODEL_SUFFIXES:
        raise ModelError(f"{path}: unsupported model format {path.suffix!r}; allowed: "
                         f"{', '.join(MODEL_SUFFIXES)}")  # fmt: skip
    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except ImportError:  # trimesh fell back to a decoder it does not have: not this format
        raise ModelError(f"{path}: not a valid {path.suffix.lower()} file") from None
    except Exception as exc:  # trimesh raises many kinds for a corrupt file
        raise ModelError(f"{path}: cannot read the model: {exc}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ModelError(f"{path}: the model holds no triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ModelError(f"{path}: the model has non-finite vertex coordinates")
    mesh.update_faces(mesh.nondegenerate_faces())
    if len(mesh.faces) == 0:
        raise ModelError(f"{path}: every triangle of the model is degenerate")
    return mesh


class MeshWorkpiece:
    """A mesh in WORLD (mm). ``file``/``sha256``/``pose`` only describe where it came from
    (for :meth:`to_dict`); ``flaws`` (the model's frame) and ``discs`` (the same in WORLD)
    are its planted flaws, ``sound_speed_m_s`` its material's."""

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        *,
        file: str | None = None,
        sha256: str | None = None,
        pose: dict[str, Any] | None = None,
        flaws: Sequence[MeshFlatBottomHole] = (),
        discs: Sequence[PlacedDisc] = (),
        sound_speed_m_s: float = 5920.0,
    ) -> None:
        self.mesh = mesh
        self.file, self.sha256 = file, sha256
        self.pose = pose or {"at_mm": [0.0, 0.0, 0.0], "yaw_deg": 0.0}
        if len(flaws) != len(discs):
            raise ValueError("a mesh part needs one placed disc per flaw (use with_flaws)")
        self.flaws, self.discs = tuple(flaws), tuple(discs)
        if not (math.isfinite(sound_speed_m_s) and 100.0 <= sound_speed_m_s <= 20_000.0):
            raise ValueError(f"sound_speed_m_s is {sound_speed_m_s!r}; allowed: 100..20000")
        self.sound_speed_m_s = float(sound_speed_m_s)
        self._rays = ray_pyembree.RayMeshIntersector(mesh)

    @classmethod
    def load(
        cls, path: str | Path, at_mm: Sequence[float] = (0.0, 0.0, 0.0), yaw_deg: float = 0.0
    ) -> MeshWorkpiece:
        """Read a model file and place it in WORLD (see the module docstring)."""
        from valter.planning.export import file_sha256

        at = np.asarray(at_mm, dtype=float)
        if at.shape != (3,) or not np.all(np.isfinite(at)) or not math.isfinite(yaw_deg):
            raise ValueError(f"part placement at {at_mm!r}, yaw {yaw_deg!r}: need finite numbers")
        mesh = read_mesh(path)
        mesh.apply_transform(_homogeneous(yaw_rotation(yaw_deg), at))
        pose = {"at_mm": at.tolist(), "yaw_deg": float(yaw_deg)}
        return cls(mesh, file=str(path), sha256=file_sha256(path), pose=pose)

    def __repr__(self) -> str:
        return f"MeshWorkpiece(file={self.file!r}, faces={len(self.mesh.faces)}, pose={self.pose})"

    def to_dict(self) -> dict[str, Any]:
        """``{"type": "mesh", "file", "sha256", "pose"}``: ``pose`` holds ``at_mm`` and
        ``yaw_deg`` and, for a part moved since (:meth:`transformed`), ``moved``: the
        ``rotation`` (3x3) and ``translation_mm`` applied after them (WORLD)."""
        out: dict[str, Any] = {
            "type": "mesh", "file": self.file, "sha256": self.sha256, "pose": self.pose
        }  # fmt: skip
        if self.flaws:
            out["flaws"] = [f.to_dict() for f in self.flaws]
        if self.sound_speed_m_s != 5920.0:
            out["sound_speed_m_s"] = self.sound_speed_m_s
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MeshWorkpiece:
        """The part of :meth:`to_dict`: the file read again and placed, its SHA-256 checked
        (:class:`ModelError` when it changed), moved as recorded. ValueError names a bad
        key."""
        extra = set(data) - {"type", "file", "sha256", "pose", "flaws", "sound_speed_m_s"}
        if data.get("type") != "mesh" or extra or not isinstance(data.get("file"), str):
            raise ValueError(
                f"mesh workpiece {sorted(data)}: allowed keys type='mesh', file (a path), "
                "sha256, pose {at_mm, yaw_deg, moved {rotation, translation_mm}}, flaws, "
                "sound_speed_m_s"
            )
        pose = data.get("pose") or {}
        part = cls.load(data["file"], pose.get("at_mm", (0.0, 0.0, 0.0)), pose.get("yaw_deg", 0.0))
        if data.get("sha256") not in (None, part.sha256):
            raise ModelError(f"{data['file']}: the model changed (SHA-256 {part.sha256}, "
                             f"recorded {data['sha256']})")  # fmt: skip
        flaws = data.get("flaws", [])
        if not isinstance(flaws, list):
            raise ValueError(f"mesh workpiece flaws is {flaws!r}; allowed: a JSON list")
        speed = data.get("sound_speed_m_s", 5920.0)
        if isinstance(speed, bool) or not isinstance(speed, int | float):
            raise ValueError(f"sound_speed_m_s is {speed!r}; allowed: 100..20000")
        part = part.with_flaws([mesh_flaw_from_dict(f) for f in flaws], float(speed))
        moved = pose.get("moved")
        if moved is None:
            return part
        rotation = np.asarray(moved["rotation"], dtype=float)
        translation = np.asarray(moved["translation_mm"], dtype=float)
        if rotation.shape != (3, 3) or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6):
            raise ValueError(f"mesh workpiece pose.moved.rotation {moved['rotation']!r}: "
                             "need a 3x3 rotation matrix")  # fmt: skip
        return part.transformed(rotation, translation)

    def build_ray_index(self) -> None:
        """Build the index the ray casts search (Embree's scene) now: trimesh builds it at
        the first cast, which for the probe would be its first sample, and a lockstep
        request waits for that sample."""
        self.intersect_many(self.mesh.centroid[None], np.array([[0.0, 0.0, 1.0]]))

    def intersect_many(
        self, origins_mm: np.ndarray, directions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First hits of many rays: ``(distance (n,), point (n, 3), face (n,))`` with NaN
        distance and face -1 where a ray misses. Directions are normalised here."""
        origins = np.asarray(origins_mm, dtype=float).reshape(-1, 3)
        dirs = np.asarray(directions, dtype=float).reshape(-1, 3)
        dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        distance = np.full(len(origins), np.nan)
        point = np.full((len(origins), 3), np.nan)
        face = np.full(len(origins), -1)
        if len(origins) == 0:
            return distance, point, face
        faces, rays, locations = self._rays.intersects_id(
            origins, dirs, multiple_hits=False, return_locations=True
        )
        for f, r, p in zip(faces, rays, locations, strict=True):
            s = float((p - origins[r]) @ dirs[r])
            if s > 1e-9 and (np.isnan(distance[r]) or s < distance[r]):
                distance[r], point[r], face[r] = s, p, f
        return distance, point, face

    def intersect(self, origin_mm: Sequence[float], direction: Sequence[float]) -> Hit | None:
        """First intersection of the ray ``origin_mm + s * direction`` (s > 0, mm) with the
        mesh, or None; ``face`` is ``"face <index>"``, the normal the face's outward one."""
        distance, point, face = self.intersect_many(
            np.asarray(origin_mm, dtype=float)[None], np.asarray(direction, dtype=float)[None]
        )
        if face[0] < 0:
            return None
        normal = np.array(self.mesh.face_normals[face[0]], dtype=float)
        return Hit(float(distance[0]), point[0], normal, f"face {int(face[0])}")

    def normal_at(self, point_mm: Sequence[float]) -> np.ndarray:
        """Outward unit normal of the face nearest to ``point_mm`` (WORLD)."""
        p = np.asarray(point_mm, dtype=float).reshape(1, 3)
        _, _, triangle = trimesh.proximity.closest_point(self.mesh, p)
        return np.array(self.mesh.face_normals[int(triangle[0])], dtype=float)

    def transformed(self, rotation: np.ndarray, translation_mm: Sequence[float]) -> MeshWorkpiece:
        """The part moved by ``p -> rotation @ p + translation_mm`` (WORLD, mm)."""
        r, t = np.asarray(rotation, dtype=float), np.asarray(translation_mm, dtype=float)
        mesh = self.mesh.copy()
        mesh.apply_transform(_homogeneous(r, t))
        before = self.pose.get("moved", {"rotation": np.eye(3), "translation_mm": np.zeros(3)})
        r0, t0 = np.asarray(before["rotation"]), np.asarray(before["translation_mm"])
        moved = {"rotation": (r @ r0).tolist(), "translation_mm": (r @ t0 + t).tolist()}
        pose = {**self.pose, "moved": moved}
        return MeshWorkpiece(
            mesh, file=self.file, sha256=self.sha256, pose=pose, flaws=self.flaws,
            discs=[d.moved(r, t) for d in self.discs], sound_speed_m_s=self.sound_speed_m_s,
        )  # fmt: skip

    def world_from_model(self) -> np.ndarray:
        """4x4 (mm): the model file's frame to WORLD, ``pose``'s placement then ``moved``."""
        placed = _homogeneous(yaw_rotation(self.pose["yaw_deg"]), self.pose["at_mm"])
        moved = self.pose.get("moved")
        if moved is None:
            return placed
        return _homogeneous(np.asarray(moved["rotation"]), moved["translation_mm"]) @ placed

    def with_flaws(
        self,
        flaws: Sequence[MeshFlatBottomHole],
        sound_speed_m_s: float | None = None,
        scanned: Sequence[int] | None = None,
    ) -> MeshWorkpiece:
        """This part with ``flaws`` (the model's frame) planted, each checked: its point
        within :data:`~valter.flaws.ON_SURFACE_MM` of the surface (not in a hole, not
        outside the part) and, given the ``scanned`` faces (a raster's selection: a mask
        over the faces or their indices), on one
        of them (not on the far side, a bore or a side wall, where no beam of the scan
        meets its disc), its depth less than the part's thickness there, its disc wholly
        under the surface (not over a hole or an edge). ValueError names the flaw."""
        speed = self.sound_speed_m_s if sound_speed_m_s is None else sound_speed_m_s
        to_world = self.world_from_model()
        faces = None
        if scanned is not None:  # a raster's selection: a mask over the faces, or indices
            chosen = np.asarray(scanned)
            faces = set((np.flatnonzero(chosen) if chosen.dtype == bool else chosen).tolist())
        discs = [place_disc(self, f, to_world, faces) for f in flaws]
        return MeshWorkpiece(
            self.mesh, file=self.file, sha256=self.sha256, pose=self.pose, flaws=flaws,
            discs=discs, sound_speed_m_s=speed,
        )  # fmt: skip

    def exit_distance(self, point_mm: np.ndarray, direction: np.ndarray) -> float:
        """Path length (mm) from ``point_mm`` (on the surface, or inside) along the unit
        ``direction`` to where the ray next leaves the solid: the back wall; 0 when it
        meets no other face."""
        start = np.asarray(point_mm, dtype=float) + 1e-3 * np.asarray(direction, dtype=float)
        distance, _, _ = self.intersect_many(start[None], np.asarray(direction)[None])
        return 0.0 if np.isnan(distance[0]) else float(distance[0]) + 1e-3

    def flaw_cover(
        self, points_mm: np.ndarray, hit_mm: np.ndarray, beam: np.ndarray
    ) -> list[tuple[np.ndarray, float]]:
        """Per planted flaw: which rays ``points_mm + s * beam`` (N x 3 points across the
        beam's spot, WORLD unit ``beam``) meet its disc, and the path (mm) along the beam
        from the beam's entry ``hit_mm`` to the disc's plane (its echo's delay after the
        front echo is twice that over the sound speed)."""
        out = []
        for disc in self.discs:
            facing = -float(beam @ disc.normal)
            if facing < 1e-6:
                out.append((np.zeros(len(points_mm), dtype=bool), 0.0))
                continue
            s = ((points_mm - disc.centre_mm) @ disc.normal) / facing
            meet = points_mm + s[:, None] * beam
            inside = np.linalg.norm(meet - disc.centre_mm, axis=1) <= disc.radius_mm
            path = float((hit_mm - disc.centre_mm) @ disc.normal) / facing
            out.append((inside & (s > 0), path))
        return out

    def displaced(
        self,
        offset_mm: Sequence[float] = (0.0, 0.0, 0.0),
        tilt_deg: Sequence[float] = (0.0, 0.0),
        pivot_mm: Sequence[float] | None = None,
    ) -> MeshWorkpiece:
        """Tilted by ``tilt_deg`` (:func:`valter.workpiece.tilt_rotation`) about ``pivot_mm``
        (default: the mesh's centroid), then shifted by ``offset_mm``, like the analytic
        shapes' ``displaced``."""
        rotation = tilt_rotation(tilt_deg)
        pivot = self.mesh.centroid if pivot_mm is None else np.asarray(pivot_mm, dtype=float)
        return self.transformed(rotation, pivot - rotation @ pivot + np.asarray(offset_mm))


def _homogeneous(rotation: np.ndarray, translation: Sequence[float] | np.ndarray) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = np.asarray(translation, dtype=float)
    return matrix

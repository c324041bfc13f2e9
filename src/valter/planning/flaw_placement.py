"""Where a planted flaw of a mesh part lies: its point checked against the part's surface
(:data:`valter.flaws.ON_SURFACE_MM`), the faces a scan inspects, the part's thickness and
the surface over its whole disc, and the disc (:class:`PlacedDisc`, WORLD mm) the probe
model's beam meets (:meth:`valter.planning.mesh_workpiece.MeshWorkpiece.flaw_cover`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import trimesh

from valter.flaws import ON_SURFACE_MM, MeshFlatBottomHole


class Part(Protocol):
    """What a flaw's placement asks of its part (a :class:`MeshWorkpiece`): its mesh in
    WORLD (mm), where a ray leaves the solid and where rays first meet it."""

    mesh: trimesh.Trimesh

    def exit_distance(self, point_mm: np.ndarray, direction: np.ndarray) -> float: ...

    def intersect_many(
        self, origins_mm: np.ndarray, directions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class PlacedDisc:
    """A planted flaw's reflector in WORLD: centre (mm), the outward unit normal of the
    surface above it (the disc is normal to it), radius (mm)."""

    centre_mm: np.ndarray
    normal: np.ndarray
    radius_mm: float

    def moved(self, rotation: np.ndarray, translation_mm: np.ndarray) -> PlacedDisc:
        return PlacedDisc(rotation @ self.centre_mm + translation_mm, rotation @ self.normal,
                          self.radius_mm)  # fmt: skip


def place_disc(
    part: Part, flaw: MeshFlatBottomHole, to_world: np.ndarray, scanned: set[int] | None
) -> PlacedDisc:
    """The disc of ``flaw`` (the model's frame; ``to_world`` the part's 4x4 placement, mm)
    under ``part``'s surface, checked as :meth:`MeshWorkpiece.with_flaws` says; ValueError
    names the flaw."""
    point = to_world[:3, :3] @ np.asarray(flaw.point_mm) + to_world[:3, 3]
    nearest, gap, triangle = trimesh.proximity.closest_point(part.mesh, point[None])
    if gap[0] > ON_SURFACE_MM:
        raise ValueError(
            f"flaw point_mm {list(flaw.point_mm)} is {gap[0]:.1f} mm from the part's "
            f"surface; allowed: within {ON_SURFACE_MM:g} mm of it (not in a hole, not "
            "outside the part)"
        )
    if scanned is not None and int(triangle[0]) not in scanned:
        raise ValueError(
            f"flaw point_mm {list(flaw.point_mm)} lies on a face the scan does not "
            "inspect (the far side, a bore or a side wall: no beam meets its disc); "
            "allowed: a point of the inspected surface"
        )
    top, normal = nearest[0], np.array(part.mesh.face_normals[int(triangle[0])])
    thickness = part.exit_distance(top, -normal)
    if not flaw.depth_mm < thickness:
        raise ValueError(
            f"flaw depth_mm {flaw.depth_mm:g} at point_mm {list(flaw.point_mm)}: allowed "
            f"0 < depth < {thickness:.2f} mm, the part's thickness there"
        )
    radius = 0.5 * flaw.diameter_mm
    e1 = np.cross(normal, (1.0, 0.0, 0.0) if abs(normal[0]) < 0.9 else (0.0, 1.0, 0.0))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    angles = np.linspace(0.0, 2 * math.pi, 12, endpoint=False)
    rim = top + radius * (np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2)
    lift = 5.0
    distance, _, faces = part.intersect_many(rim + lift * normal, np.tile(-normal, (12, 1)))
    facing = part.mesh.face_normals[np.maximum(faces, 0)] @ normal
    bad = (faces < 0) | (np.abs(distance - lift) > ON_SURFACE_MM) | (facing < 0.9)
    if bad.any():
        raise ValueError(
            f"flaw at point_mm {list(flaw.point_mm)}: its {flaw.diameter_mm:g} mm disc "
            "runs off the surface (over a hole or an edge); allowed: a disc wholly under "
            "the surface"
        )
    return PlacedDisc(top - flaw.depth_mm * normal, normal, radius)

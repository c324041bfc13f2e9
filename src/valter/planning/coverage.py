"""Coverage of a raster: the fraction of the selected area within the probe footprint of
the path's scanning moves, and a PNG of the surface coloured by it.

The beam's spot (tool point + standoff along the beam, mm, WORLD) is resampled along
every scanning move at a quarter of the footprint radius; a face counts as covered when
its centroid lies within ``footprint_mm`` of a spot. Fractions are by area.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from valter.paths.scan import ScanPath
from valter.planning.mesh_workpiece import MeshWorkpiece


@dataclass(frozen=True)
class Coverage:
    """``fraction`` of the selected area covered; ``covered`` the mask over all faces."""

    fraction: float
    selected_area_mm2: float
    covered: np.ndarray


def scan_track(path: ScanPath, spacing_mm: float) -> np.ndarray:
    """(k, 3) spots along the scanning moves, at most ``spacing_mm`` apart (mm, WORLD)."""
    spots = path.surface_points()
    track = []
    for i in range(1, len(spots)):
        if path.scanning[i]:
            count = max(1, math.ceil(np.linalg.norm(spots[i] - spots[i - 1]) / spacing_mm))
            s = np.linspace(0.0, 1.0, count + 1)[:, None]
            track.append(spots[i - 1] + s * (spots[i] - spots[i - 1]))
    return np.concatenate(track) if track else np.empty((0, 3))


def coverage(
    part: MeshWorkpiece, selected: np.ndarray, path: ScanPath, footprint_mm: float
) -> Coverage:
    """The coverage of ``selected`` faces by ``path`` (see the module docstring)."""
    track = scan_track(path, footprint_mm / 4.0)
    covered = np.zeros(len(part.mesh.faces), dtype=bool)
    if len(track):
        distance, _ = cKDTree(track).query(part.mesh.triangles_center[selected], k=1)
        covered[np.flatnonzero(selected)] = distance <= footprint_mm
    area = part.mesh.area_faces
    total = float(area[selected].sum())
    return Coverage(float(area[covered].sum()) / total if total else 0.0, total, covered)


def coverage_png(
    part: MeshWorkpiece, selected: np.ndarray, result: Coverage, path: ScanPath, file: Path
) -> None:
    """Top view (along -Z) of the part: covered faces green, selected but missed red, the
    rest grey, and the scanning track; axes in mm (WORLD X, Y)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    mesh = part.mesh
    up = mesh.face_normals[:, 2] > 0.0
    order = np.argsort(mesh.triangles_center[:, 2])
    order = order[up[order]]
    colours = np.where(result.covered, "#2ca02c", np.where(selected, "#d62728", "#bbbbbb"))
    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    ax.add_collection(
        PolyCollection(mesh.triangles[order][:, :, :2], facecolors=colours[order], linewidths=0)
    )
    track = scan_track(path, 2.0)
    if len(track):
        ax.plot(track[:, 0], track[:, 1], ",", color="k", alpha=0.5)
    ax.set_xlim(mesh.bounds[0][0] - 10, mesh.bounds[1][0] + 10)
    ax.set_ylim(mesh.bounds[0][1] - 10, mesh.bounds[1][1] + 10)
    ax.set_aspect("equal")
    ax.set_xlabel("WORLD X (mm)")
    ax.set_ylabel("WORLD Y (mm)")
    ax.set_title(
        f"{path.name}: {100 * result.fraction:.1f} % of the selected area covered "
        f"(green covered, red missed, grey not selected)", fontsize=9,
    )  # fmt: skip
    fig.tight_layout()
    fig.savefig(file, format="png")  # to ``file`` as named: no ".png" appended
    plt.close(fig)

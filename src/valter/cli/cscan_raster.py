"""The C-scan of a raster over a mesh part (``valter cscan`` on a mesh part's recording).

The map is in the raster's own coordinates: rows are its pass lines (line index 0, 1, ...
in the order of their position across the passes), columns the distance along the pass
direction (mm, in :data:`ALONG_STEP_MM` bins from the first sample's). Both directions
come from the measured surface points alone, in the model file's frame (the recorded
nominal part, as registered, :meth:`MeshWorkpiece.world_from_model`): the view axis ``v``
is the mean of the beams reversed, the pass direction ``u`` the principal direction of
the steps between consecutive samples (normal to ``v``), the index direction
``w = v x u``. A line is a cluster of samples' ``w`` (over :data:`LINE_GAP_MM` apart): the
runs of one pass split by a hole stay one line.

A flaw is found as on the rod (the two grids share :func:`strongest_per_cell` and
:func:`flaw_regions`): a connected set of cells whose gated amplitude exceeds the
threshold. Its position is mapped back to the part: the amplitude-weighted mean of its
cells' surface points, in the model's frame (mm), beside its line(s) and its distance
along the line. :func:`compare` sets found flaws against planted ones (evaluation only:
nothing here reads the planted flaws or the emulator's truth to detect).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

ALONG_STEP_MM = 1.0
LINE_GAP_MM = 2.0
MATCH_MM = 3.0
"""A found flaw matches a planted one within this distance (mm), or the planted disc's
radius if larger."""


def model_frame(part, points_world: np.ndarray, beams_world: np.ndarray):
    """``points_world`` and ``beams_world`` (N x 3, WORLD) in the part's model frame."""
    to_world = part.world_from_model()
    rotation, shift = to_world[:3, :3], to_world[:3, 3]
    return (points_world - shift) @ rotation, beams_world @ rotation


def raster_axes(points: np.ndarray, beams: np.ndarray) -> tuple[np.ndarray, ...]:
    """(v, u, w): outward view axis, pass direction, index direction (unit vectors in the
    frame of ``points``, N x 3 in scan order; ``beams`` the unit beams)."""
    v = -beams.mean(axis=0)
    v /= np.linalg.norm(v)
    steps = np.diff(points, axis=0)
    steps = steps[np.linalg.norm(steps, axis=1) < 5.0]  # within a run, not between runs
    steps -= np.outer(steps @ v, v)
    if len(steps) == 0:
        raise ValueError("no two consecutive samples within 5 mm: not a raster scan")
    _, vectors = np.linalg.eigh(steps.T @ steps)
    u = vectors[:, -1] - (vectors[:, -1] @ v) * v
    u /= np.linalg.norm(u)
    return v, u, np.cross(v, u)


def lines_of(w_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's line index and each line's mean ``w`` (mm): clusters of ``w_mm``
    over :data:`LINE_GAP_MM` apart, numbered by increasing ``w``."""
    order = np.argsort(w_mm)
    breaks = np.flatnonzero(np.diff(w_mm[order]) > LINE_GAP_MM) + 1
    index = np.empty(len(w_mm), dtype=int)
    centres = []
    for k, group in enumerate(np.split(order, breaks)):
        index[group] = k
        centres.append(float(w_mm[group].mean()))
    return index, np.array(centres)


def back_wall_paths(part, points: np.ndarray, beams: np.ndarray) -> np.ndarray:
    """Path (mm) along each beam (WORLD) from the nominal part's front face near
    ``points`` to its back wall: the front face is found from 2 mm before the measured
    point, so a point a little off the model still gets its wall."""
    _, front, faces = part.intersect_many(points - 2.0 * beams, beams)
    front = np.where(faces[:, None] >= 0, front, points)
    back, _, _ = part.intersect_many(front + 1e-3 * beams, beams)
    return np.nan_to_num(back, nan=0.0) + 1e-3


def raster_map(points, beams, peak, delay, wall, c_mm_us: float) -> dict[str, Any]:
    """The C-scan grid of samples in the model frame (see the module docstring):
    ``amplitude``, ``depth_mm``, ``backwall`` (lines x along, NaN where nothing was
    measured), ``point_mm`` (lines x along x 3, each cell's surface point), the lines'
    ``line_w_mm`` and the columns' ``along_mm`` (bin starts), and the axes."""
    v, u, w = raster_axes(points, beams)
    line, centres = lines_of(points @ w)
    along = points @ u
    start = float(along.min())
    columns = start + ALONG_STEP_MM * np.arange(int((along.max() - start) // ALONG_STEP_MM) + 1)
    col = ((along - start) // ALONG_STEP_MM).astype(int)
    best = strongest_per_cell(line, col, peak, (len(centres), len(columns)))
    amp, back, where = cell_values(peak, best), cell_values(wall, best), cell_values(points, best)
    depth = cell_values(delay, best) * c_mm_us / 2.0
    return {"amplitude": amp, "depth_mm": depth, "backwall": back, "point_mm": where,
            "line_w_mm": centres, "along_mm": columns - start, "axes": (v, u, w)}  # fmt: skip


def strongest_per_cell(
    rows: np.ndarray, cols: np.ndarray, peak: np.ndarray, shape: tuple[int, int]
) -> np.ndarray:
    """Per cell of a C-scan grid of ``shape``, the index of the sample (at ``rows``,
    ``cols``) whose gated ``peak`` is the highest, the cell's first sample unless a later
    one is higher (or the first's is NaN); -1 where no sample fell."""
    best = np.full(shape, -1, dtype=int)
    for i, (r, c) in enumerate(zip(rows, cols, strict=True)):
        j = best[r, c]
        if j < 0 or math.isnan(peak[j]) or peak[i] > peak[j]:
            best[r, c] = i
    return best


def cell_values(values: np.ndarray, best: np.ndarray) -> np.ndarray:
    """``values`` (one per sample, scalars or rows) of each cell's chosen sample
    (:func:`strongest_per_cell`), NaN where the cell has none."""
    values = np.asarray(values, dtype=float)
    out = values[np.maximum(best, 0)]
    out[best < 0] = math.nan
    return out


def flaw_regions(amp: np.ndarray, threshold: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The cells (rows, columns) of each flaw: connected cells over ``threshold``, cells
    the probe skipped between two of its samples along a row (up to 4) bridged so they do
    not split a flaw; only the cells over the threshold are returned."""
    from scipy import ndimage

    found = amp > threshold  # NaN (not measured) compares False
    bridged = ndimage.binary_closing(found, structure=np.ones((1, 5))) | found
    labels, count = ndimage.label(bridged, structure=[[0, 1, 0], [1, 1, 1], [0, 1, 0]])
    return [np.nonzero((labels == k) & found) for k in range(1, count + 1)]


def find_flaws(grid: dict[str, Any], threshold: float) -> list[dict[str, Any]]:
    """Connected cells over ``threshold`` (:func:`flaw_regions`) and each flaw's figures."""
    return [_flaw(cells, grid) for cells in flaw_regions(grid["amplitude"], threshold)]


def _flaw(cells, grid: dict[str, Any]) -> dict[str, Any]:
    rr, cc = cells
    weights = grid["amplitude"][rr, cc]
    strong = weights >= 0.5 * weights.max()
    along = grid["along_mm"][cc] + 0.5 * ALONG_STEP_MM
    lines = grid["line_w_mm"][rr]
    point = np.average(grid["point_mm"][rr, cc], axis=0, weights=weights)
    return {
        "point_mm": [round(float(x), 2) for x in point],
        "lines": sorted({int(r) for r in rr}),
        "along_mm": round(float(np.average(along, weights=weights)), 2),
        "size_along_line_mm": round(float(np.ptp(along[strong])) + ALONG_STEP_MM, 2),
        "size_across_lines_mm": round(float(np.ptp(lines)), 2),
        "depth_mm": round(float(np.median(grid["depth_mm"][rr, cc])), 2),
        "peak_amplitude": round(float(weights.max()), 3),
        "cells": len(rr),
    }


def compare(planted: list[dict[str, Any]], found: list[dict[str, Any]]) -> dict[str, Any]:
    """Found flaws against planted ones (both ``point_mm`` in the model frame): each
    planted flaw is found by the nearest unmatched found one within :data:`MATCH_MM` (or
    its radius); ``found``/``missed``/``false`` counts, and per planted flaw its match's
    position and depth error (mm)."""
    free = list(range(len(found)))
    rows = []
    for flaw in planted:
        reach = max(MATCH_MM, 0.5 * flaw["diameter_mm"])
        gaps = [float(np.linalg.norm(np.subtract(found[i]["point_mm"], flaw["point_mm"])))
                for i in free]  # fmt: skip
        best = int(np.argmin(gaps)) if gaps else -1
        if best < 0 or gaps[best] > reach:
            rows.append({"planted": flaw, "found": None})
            continue
        match = found[free.pop(best)]
        rows.append({
            "planted": flaw, "found": match, "position_error_mm": round(gaps[best], 2),
            "depth_error_mm": round(match["depth_mm"] - flaw["depth_mm"], 2),
        })  # fmt: skip
    hits = sum(r["found"] is not None for r in rows)
    return {"planted": len(planted), "found": hits, "missed": len(planted) - hits,
            "false": len(free), "flaws": rows}  # fmt: skip

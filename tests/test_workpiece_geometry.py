"""Workpiece geometry: ray intersections, normals, displacement (valter.workpiece)."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from valter.workpiece import Cylinder, Plane, tilt_rotation, workpiece_from_dict


def rod() -> Cylinder:
    return Cylinder(base_mm=(500, 0, 300), axis=(0, 0, 1), radius_mm=40, height_mm=500)


def test_radial_ray_hits_the_side_at_the_expected_distance() -> None:
    hit = rod().intersect((400, 0, 500), (1, 0, 0))
    assert hit is not None and hit.face == "side"
    assert hit.distance_mm == pytest.approx(60.0)
    assert np.allclose(hit.point_mm, (460, 0, 500))
    assert np.allclose(hit.normal, (-1, 0, 0))


def test_oblique_ray_and_misses() -> None:
    # a chord 20 mm off the axis: enters at x = 500 - sqrt(40^2 - 20^2)
    hit = rod().intersect((400, 20, 500), (1, 0, 0))
    assert hit is not None
    assert hit.distance_mm == pytest.approx(100 - math.sqrt(40**2 - 20**2))
    assert np.allclose(hit.normal, (hit.point_mm - (500, 0, 500)) / 40)
    assert rod().intersect((400, 41, 500), (1, 0, 0)) is None
    assert rod().intersect((400, 0, 500), (-1, 0, 0)) is None  # pointing away
    assert rod().intersect((400, 0, 900), (1, 0, 0)) is None  # above the top


def test_caps_are_hit_from_above_and_below() -> None:
    top = rod().intersect((510, 0, 900), (0, 0, -1))
    assert top is not None and top.face == "top"
    assert top.distance_mm == pytest.approx(100)
    assert np.allclose(top.normal, (0, 0, 1))
    bottom = rod().intersect((490, 5, 100), (0, 0, 1))
    assert bottom is not None and bottom.face == "bottom"
    assert np.allclose(bottom.normal, (0, 0, -1))


def test_plane_intersection_from_either_side() -> None:
    plane = Plane((0, 0, 100), (0, 0, 1))
    hit = plane.intersect((10, 20, 150), (0, 0, -1))
    assert hit is not None and hit.distance_mm == pytest.approx(50)
    slanted = plane.intersect((0, 0, 150), (1, 0, -1))
    assert slanted is not None and slanted.distance_mm == pytest.approx(50 * math.sqrt(2))
    assert plane.intersect((0, 0, 150), (1, 0, 0)) is None
    assert plane.intersect((0, 0, 150), (0, 0, 1)) is None
    assert np.allclose(plane.normal_at((5, 5, 100)), (0, 0, 1))


def test_normal_at_picks_the_nearest_face() -> None:
    c = rod()
    assert np.allclose(c.normal_at((500, 40, 400)), (0, 1, 0))
    assert np.allclose(c.normal_at((505, 0, 800)), (0, 0, 1))
    assert np.allclose(c.normal_at((505, 0, 300.1)), (0, 0, -1))
    with pytest.raises(ValueError, match="on the axis"):
        c.normal_at((500, 0, 550))


def test_displaced_offsets_and_tilts_about_the_base() -> None:
    true = rod().displaced(offset_mm=(3, 0, 0), tilt_deg=(0, 1))
    assert np.allclose(true.base_mm, (503, 0, 300))
    assert np.allclose(true.axis, (math.sin(math.radians(1)), 0, math.cos(math.radians(1))))
    # 250 mm up the tilted rod its surface has moved a further 250 * tan(1 deg) in +x
    hit = true.intersect((400, 0, 550), (1, 0, 0))
    expected = 503 + 250 * math.tan(math.radians(1)) - 40 / math.cos(math.radians(1))
    assert hit is not None and hit.point_mm[0] == pytest.approx(expected, abs=1e-9)
    plane = Plane((0, 0, 100)).displaced((0, 0, 2), (10, 0))
    assert np.allclose(plane.point_mm, (0, 0, 102))
    assert np.allclose(plane.normal, tilt_rotation((10, 0)) @ (0, 0, 1))


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-80, 80),
    st.floats(-80, 80),
    st.floats(310, 790),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(-1, 1),
)
def test_hits_lie_on_the_surface(
    x: float, y: float, z: float, dx: float, dy: float, dz: float
) -> None:
    d = np.array([dx, dy, dz])
    if np.linalg.norm(d) < 1e-3:
        return
    c = rod()
    origin = np.array([500 + x, y, z]) - 200 * d / np.linalg.norm(d)
    hit = c.intersect(origin, d)
    if hit is None:
        return
    w = hit.point_mm - c.base_mm
    h = w @ c.axis
    rho = np.linalg.norm(w - h * c.axis)
    on_side = abs(rho - 40) < 1e-6 and -1e-6 <= h <= 500 + 1e-6
    on_cap = (abs(h) < 1e-6 or abs(h - 500) < 1e-6) and rho <= 40 + 1e-6
    assert on_side or on_cap
    assert np.allclose(origin + hit.distance_mm * d / np.linalg.norm(d), hit.point_mm)
    wo = origin - c.base_mm
    ho = wo @ c.axis
    outside = not (0 <= ho <= 500 and np.linalg.norm(wo - ho * c.axis) <= 40)
    if outside:  # the first hit of a ray from outside faces the ray
        assert float(hit.normal @ d) <= 1e-9


def test_dict_round_trip_and_errors() -> None:
    c = rod()
    assert workpiece_from_dict(c.to_dict()).to_dict() == c.to_dict()
    p = Plane((1, 2, 3), (0, 1, 0))
    assert workpiece_from_dict(p.to_dict()).to_dict() == p.to_dict()
    with pytest.raises(ValueError, match="'sphere'"):
        workpiece_from_dict({"type": "sphere"})
    with pytest.raises(ValueError, match="unknown key 'radius'"):
        workpiece_from_dict({"type": "cylinder", "base_mm": [0, 0, 0], "radius": 3})
    with pytest.raises(ValueError, match="'base_mm' is missing"):
        workpiece_from_dict({"type": "cylinder"})
    with pytest.raises(ValueError, match="radius_mm is -1"):
        Cylinder((0, 0, 0), radius_mm=-1)
    with pytest.raises(ValueError, match="non-zero"):
        Plane((0, 0, 0), (0, 0, 0))


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"type": [1]}, "workpiece type [1]"),
        ({"type": "cylinder", "base_mm": {}}, "base_mm is {}"),
        ({"type": "cylinder", "base_mm": [0, 0, 0], "axis": [1, 2, "x"]}, "axis is"),
        ({"type": "cylinder", "base_mm": [0, 0, 0], "radius_mm": "x"}, "radius_mm is 'x'"),
        ({"type": "cylinder", "base_mm": [0, 0, 0], "height_mm": None}, "height_mm is None"),
        ({"type": "cylinder", "base_mm": [0, 0, 0], "sound_speed_m_s": [1]}, "sound_speed_m_s"),
        ({"type": "plane", "point_mm": [0, 0, 0], "normal": [{}]}, "normal is"),
        ({"type": "cylinder", "base_mm": [0, 0, 0], "flaws": [{"type": {}}]}, "flaw {'type': {}}"),
    ],
)
def test_a_value_of_the_wrong_json_type_is_a_value_error_naming_it(data, needle) -> None:
    # --workpiece of the gateway and the probe: these were TypeError tracebacks
    with pytest.raises(ValueError, match=re.escape(needle)):
        workpiece_from_dict(data)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("{bad", "--workpiece: not valid JSON"),
        ('{"type": [1]}', "--workpiece: workpiece type [1]"),
        ("[" * 50_000, "--workpiece: objects or arrays nested too deeply"),  # was a traceback
    ],
)
def test_the_workpiece_flag_of_view_and_ros2_says_what_is_wrong(text, words) -> None:
    from valter.cli.workpiece_option import workpiece_dict

    with pytest.raises(ValueError, match=re.escape(words)):
        workpiece_dict(text)
    rod_text = json.dumps(rod().to_dict())
    assert workpiece_dict(rod_text) == workpiece_from_dict(json.loads(rod_text)).to_dict()

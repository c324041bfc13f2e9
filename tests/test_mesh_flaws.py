"""Planted flaws in a mesh part and the raster C-scan's grid, without any process.

The first tests are written from docs/sensing.md (1.4) and docs/planning.md alone: the
panel of ``valter plan parts`` with a flat-bottom hole given in its own frame (a point of
the surface, depth and diameter below it) echoes ``2 depth / c`` after the front surface
when the beam crosses the disc, not beside it, and its 4 mm wall echoes ``2 x 4 / c``
after it; a bad flaw is refused naming the value."""

from __future__ import annotations

import json

import numpy as np
import pytest

from valter.cli import cscan_raster as cr
from valter.cli import main
from valter.sensors.ascan import AScanModel, decode_ascan
from valter.sensors.probe_model import ProbeModel
from valter.sensors.probe_physics import UltrasoundSimulator
from valter.sensors.ultrasound import load_workpiece

STEEL_MM_US = 5.92
PANEL_TOP_AT_ORIGIN_MM = 4.0 + 300.0 - (300.0**2 - 120.0**2) ** 0.5  # docs/planning.md


def top_z(x: float) -> float:
    """The panel's upper surface at ``x`` (mm, its frame): bent to 300 mm, 240 mm wide."""
    return PANEL_TOP_AT_ORIGIN_MM - 300.0 + (300.0**2 - x**2) ** 0.5


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    out = tmp_path_factory.mktemp("parts")
    assert main(["plan", "parts", "--out", str(out)]) == 0
    return out


def panel_with(parts, *flaws: dict):
    """The panel at the origin, yaw 0, with ``flaws``, through the workpiece JSON."""
    data = {"type": "mesh", "file": str(parts / "panel.stl"), "flaws": list(flaws)}
    return load_workpiece(json.dumps(data))


def looking_down(x: float, y: float, z: float) -> np.ndarray:
    """A tool pose whose +z (the default beam) points down WORLD -z, from (x, y, z) mm."""
    tool = np.eye(4)
    tool[:3, :3] = np.diag([1.0, -1.0, -1.0])
    tool[:3, 3] = (x, y, z)
    return tool


def echo_delays(fields: dict) -> list[float]:
    """Delays (us) after the front echo of the A-scan's later echoes: the strongest
    sample of each cluster of samples with |v| > 0.05 (clusters 0.3 us apart)."""
    t, v = decode_ascan(fields["ascan"])
    env = np.abs(v)
    strong = np.flatnonzero((t > fields["tof_us"] + 0.3) & (env > 0.05))
    groups = np.split(strong, np.flatnonzero(np.diff(t[strong]) > 0.3) + 1)
    return [float(t[g[np.argmax(env[g])]] - fields["tof_us"]) for g in groups if len(g)]


def test_a_flat_bottom_hole_under_the_panel_echoes_at_its_depth(parts) -> None:
    top = PANEL_TOP_AT_ORIGIN_MM
    flaw = {"type": "flat_bottom_hole", "point_mm": [0.0, -40.0, top], "diameter_mm": 6.0,
            "depth_mm": 1.5}  # fmt: skip
    part = panel_with(parts, flaw)
    probe = ProbeModel(ascan=AScanModel(noise=0.0))
    sim = UltrasoundSimulator(part, probe, np.random.default_rng(0))
    over = sim.measure(looking_down(0.0, -40.0, top + 20.0)).fields
    assert over["standoff_mm"] == pytest.approx(20.0, abs=0.01)
    wall = 2 * 4.0 / STEEL_MM_US
    # the disc covers the whole spot: its echo, and it shadows the back wall
    assert echo_delays(over) == pytest.approx([2 * 1.5 / STEEL_MM_US], abs=0.03)
    beside = sim.measure(looking_down(0.0, -30.0, top + 20.0)).fields  # 10 mm off its centre
    assert echo_delays(beside) == pytest.approx([wall], abs=0.03)
    # the flaw moves with the part: shifted 7 mm along x, it is under the shifted point
    moved = UltrasoundSimulator(part.transformed(np.eye(3), (7.0, 0.0, 0.0)), probe,
                                np.random.default_rng(0))  # fmt: skip
    assert echo_delays(moved.measure(looking_down(7.0, -40.0, top + 20.0)).fields) == (
        pytest.approx([2 * 1.5 / STEEL_MM_US], abs=0.03)
    )
    assert part.to_dict()["flaws"] == [flaw]


def test_the_shipped_flaws_load_and_the_panels_lie_clear_of_its_hole(parts) -> None:
    planted = json.loads((parts / "panel.flaws.json").read_text())["flaws"]
    assert len(planted) >= 3
    part = panel_with(parts, *planted)
    hole = np.array((40.0, 10.0))
    for disc, flaw in zip(part.discs, planted, strict=True):
        assert np.linalg.norm(np.array(flaw["point_mm"][:2]) - hole) > 20.0 + disc.radius_mm
        assert disc.normal[2] > 0.9
    for name in ("elbow", "blade"):
        flaws = json.loads((parts / f"{name}.flaws.json").read_text())["flaws"]
        data = {"type": "mesh", "file": str(parts / f"{name}.stl"), "flaws": flaws}
        assert len(load_workpiece(json.dumps(data)).discs) == len(flaws) >= 1


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        ({"depth_mm": -1.0}, "depth_mm is -1.0"),
        ({"depth_mm": 4.5}, "depth_mm 4.5"),  # deeper than the 4 mm wall
        ({"point_mm": [40.0, 10.0, top_z(40.0)]}, "from the part's surface"),  # in the hole
        ({"point_mm": [0.0, 0.0, 60.0]}, "from the part's surface"),  # above the part
        ({"point_mm": [40.0, 32.0, top_z(40.0)]}, "runs off the surface"),  # over its rim
        ({"point_mm": [0.0, 78.0, top_z(0.0)]}, "runs off the surface"),  # over an edge
        ({"diameter_mm": 0.0}, "diameter_mm is 0.0"),
        ({"depth_mm": "2"}, "depth_mm is '2'"),
        ({"size_mm": 2.0}, "unknown ['size_mm']"),
    ],
)
def test_bad_flaws_are_refused_naming_the_value(parts, change: dict, fragment: str) -> None:
    flaw = {"type": "flat_bottom_hole", "point_mm": [0.0, -40.0, PANEL_TOP_AT_ORIGIN_MM],
            "diameter_mm": 6.0, "depth_mm": 1.5, **change}  # fmt: skip
    with pytest.raises(ValueError) as info:
        panel_with(parts, flaw)
    assert fragment in str(info.value)


def synthetic_raster(line_w=(0.0, 24.0, 48.0), length_mm=100.0, step_mm=1.1):
    """Points of a boustrophedon over the plane z = 0 (passes along x at y = line_w), the
    beams down, in scan order."""
    points = []
    for k, w in enumerate(line_w):
        xs = np.arange(0.0, length_mm, step_mm)
        points += [(x, w, 0.0) for x in (xs if k % 2 == 0 else xs[::-1])]
    points = np.array(points)
    return points, np.tile((0.0, 0.0, -1.0), (len(points), 1))


def test_the_raster_grid_is_line_index_by_distance_along_the_line() -> None:
    points, beams = synthetic_raster()
    v, u, w = cr.raster_axes(points, beams)
    np.testing.assert_allclose(v, (0, 0, 1), atol=1e-9)
    assert abs(u[0]) == pytest.approx(1.0) and abs(w[1]) == pytest.approx(1.0)
    near = np.linalg.norm(points[:, :2] - (60.0, 24.0), axis=1) < 3.0  # a 6 mm flaw
    peak = np.where(near, 0.3, 0.01)
    delay = np.full(len(points), 2 * 2.0 / STEEL_MM_US)
    grid = cr.raster_map(points, beams, peak, delay, np.zeros(len(points)), STEEL_MM_US)
    assert grid["amplitude"].shape == (3, 100)
    assert sorted(abs(grid["line_w_mm"])) == pytest.approx([0.0, 24.0, 48.0])
    found = cr.find_flaws(grid, threshold=0.08)
    assert len(found) == 1
    flaw = found[0]
    assert flaw["point_mm"] == pytest.approx([60.0, 24.0, 0.0], abs=0.6)
    assert flaw["lines"] == [1] and flaw["depth_mm"] == pytest.approx(2.0)
    assert flaw["size_along_line_mm"] == pytest.approx(6.0, abs=1.2)
    planted = [{"point_mm": [60.0, 24.0, 0.0], "diameter_mm": 6.0, "depth_mm": 2.0},
               {"point_mm": [30.0, 12.0, 0.0], "diameter_mm": 6.0, "depth_mm": 2.0}]  # fmt: skip
    result = cr.compare(planted, [*found, {**flaw, "point_mm": [90.0, 48.0, 0.0]}])
    assert (result["found"], result["missed"], result["false"]) == (1, 1, 1)
    assert result["flaws"][0]["depth_error_mm"] == pytest.approx(0.0)


def test_a_flaw_on_a_face_the_scan_does_not_inspect_is_refused(parts) -> None:
    """docs/sensing.md 1.4: ``point_mm`` is a point of the scanned surface. A flaw given on
    the panel's far side lies 1 mm from a surface, but no beam of a scan of the top face
    meets its disc: planted with the scan's faces, it is refused, named."""
    from valter.flaws import mesh_flaw_from_dict

    panel = panel_with(parts)
    top = np.flatnonzero(panel.mesh.face_normals[:, 2] > 0.5)  # the faces a raster inspects
    under = panel.mesh.triangles_center[np.flatnonzero(panel.mesh.face_normals[:, 2] < -0.5)[0]]
    flaw = mesh_flaw_from_dict({"type": "flat_bottom_hole", "point_mm": under.tolist(),
                                "diameter_mm": 2.0, "depth_mm": 1.0})  # fmt: skip
    with pytest.raises(ValueError, match="does not inspect"):
        panel.with_flaws([flaw], scanned=top)
    point = [0.0, -40.0, PANEL_TOP_AT_ORIGIN_MM]
    on_top = mesh_flaw_from_dict(
        {"type": "flat_bottom_hole", "point_mm": point, "diameter_mm": 6.0, "depth_mm": 1.5}
    )
    assert len(panel.with_flaws([on_top], scanned=top).discs) == 1


@pytest.mark.parametrize(
    ("text", "needle"), [("[" * 50_000, "cannot read its JSON"), ("[]", "not a flaws file")]
)
def test_a_bad_flaws_file_is_a_value_error_naming_it(tmp_path, text, needle) -> None:
    # 50k "[" was a RecursionError traceback of valter cscan --planted
    from valter.flaws import load_flaws_file

    file = tmp_path / "part.flaws.json"
    file.write_text(text)
    with pytest.raises(ValueError, match=needle) as info:
        load_flaws_file(file)
    assert str(file) in str(info.value)

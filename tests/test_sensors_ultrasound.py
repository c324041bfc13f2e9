"""The simulated ultrasound probe: physics at known poses, determinism, CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valter.bus import Pose, Truth
from valter.flaws import Delamination, FlatBottomHole
from valter.sensors.ascan import AScanModel, decode_ascan
from valter.sensors.ultrasound import ProbeModel, UltrasoundProbe, UltrasoundSimulator
from valter.workpiece import Cylinder, Plane


def rot_x(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def rot_y(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def rot_z(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def facing_plane(standoff_mm: float, rotation: np.ndarray | None = None) -> np.ndarray:
    """Tool pose (mm) above the plane z = 0 with its +z (the beam) pointing down."""
    t = np.eye(4)
    t[:3, :3] = rot_x(180) if rotation is None else rot_x(180) @ rotation
    t[:3, 3] = (0, 0, standoff_mm)
    return t


def sim(workpiece=None, seed: int = 1, **model) -> UltrasoundSimulator:
    return UltrasoundSimulator(
        workpiece or Plane((0, 0, 0), (0, 0, 1)), ProbeModel(**model), np.random.default_rng(seed)
    )


MEASURED = {"echo", "standoff_mm", "tof_us", "amplitude", "sound_speed_m_s", "ascan"}


def test_normal_incidence_gives_standoff_tof_and_full_amplitude() -> None:
    reading = sim().measure(facing_plane(50.0))
    f = reading.fields
    assert set(f) == MEASURED  # a single transducer: no tilt, no incidence
    assert f["echo"] is True
    assert f["standoff_mm"] == pytest.approx(50.0)
    assert f["tof_us"] == pytest.approx(2 * 0.050 / 1480 * 1e6)  # 67.57 us
    assert f["amplitude"] == pytest.approx(1.0)
    assert f["ascan"] is None
    assert reading.delay_s == 0.0
    faster = sim(sound_speed_m_s=1500.0).measure(facing_plane(50.0)).fields
    assert faster["tof_us"] == pytest.approx(2 * 0.050 / 1500 * 1e6)


@pytest.mark.parametrize(("about", "deg"), [("x", 4.0), ("x", -7.0), ("y", 5.0), ("y", -3.0)])
def test_amplitude_falls_with_incidence_as_the_beam_model_says(about: str, deg: float) -> None:
    rotation = rot_x(deg) if about == "x" else rot_y(deg)
    f = sim().measure(facing_plane(50.0, rotation)).fields
    # the beam leaves the tool point at 50 mm height, tilted by deg: path 50 / cos(deg)
    assert f["standoff_mm"] == pytest.approx(50.0 / math.cos(math.radians(deg)))
    assert f["amplitude"] == pytest.approx(math.exp(-0.5 * (deg / 6.0) ** 2))


@pytest.mark.parametrize("deg", [2.0, 5.0, 9.0])
def test_the_probe_cannot_see_which_way_the_surface_is_tilted(deg: float) -> None:
    """A work piece tilted the other way (or about the other axis) gives the same
    published fields at the same incidence: they depend on the range along the beam and
    the incidence only, never on the direction of the true normal."""
    tool = facing_plane(50.0)
    readings = []
    for normal in (
        (math.sin(math.radians(deg)), 0.0, math.cos(math.radians(deg))),
        (-math.sin(math.radians(deg)), 0.0, math.cos(math.radians(deg))),
        (0.0, math.sin(math.radians(deg)), math.cos(math.radians(deg))),
        (0.0, -math.sin(math.radians(deg)), math.cos(math.radians(deg))),
    ):
        readings.append(sim(Plane((0, 0, 0), normal), seed=3, noise_mm=0.02).measure(tool))
    assert all(r == readings[0] for r in readings[1:])
    assert readings[0].fields["amplitude"] == pytest.approx(math.exp(-0.5 * (deg / 6.0) ** 2))


def test_amplitude_below_threshold_loses_the_echo() -> None:
    f = sim().measure(facing_plane(50.0, rot_x(20.0))).fields  # exp(-0.5*(20/6)^2) = 0.004
    assert f["echo"] is False
    assert f["standoff_mm"] is None and f["tof_us"] is None and f["ascan"] is None
    assert 0 < f["amplitude"] < 0.05
    away = np.eye(4)
    away[:3, 3] = (0, 0, 50)  # beam pointing up, away from the plane
    assert sim().measure(away).fields == {**f, "amplitude": 0.0}


def beside_rod() -> np.ndarray:
    tool = np.eye(4)
    tool[:3, :3] = rot_y(90)  # tool z (the beam) along WORLD +x, toward the rod axis
    tool[:3, 3] = (400, 0, 500)
    return tool


def test_cylinder_probe_beside_the_rod_measures_the_radial_gap() -> None:
    rod = Cylinder((500, 0, 300), (0, 0, 1), 40, 500)
    true = rod.displaced(offset_mm=(3, 0, 0))
    nominal = sim(rod).measure(beside_rod()).fields
    actual = sim(true).measure(beside_rod()).fields
    assert nominal["standoff_mm"] == pytest.approx(60.0)
    assert actual["standoff_mm"] - nominal["standoff_mm"] == pytest.approx(3.0)
    leaning = sim(rod.displaced(tilt_deg=(0, 3))).measure(beside_rod()).fields
    assert leaning["amplitude"] == pytest.approx(math.exp(-0.5 * (3 / 6.0) ** 2))


def test_beam_origin_and_direction_are_in_the_tool_frame() -> None:
    model = {"beam_origin_mm": (0.0, 0.0, 10.0), "beam_direction": (0.0, 0.0, 2.0)}
    f = sim(**model).measure(facing_plane(50.0)).fields
    assert f["standoff_mm"] == pytest.approx(40.0)
    side = {"beam_origin_mm": (0.0, 0.0, 0.0), "beam_direction": (1.0, 0.0, 0.0)}
    tool = facing_plane(50.0, rot_y(-90))  # tool x now points down
    assert sim(**side).measure(tool).fields["standoff_mm"] == pytest.approx(50.0)


@pytest.mark.parametrize(("about", "deg"), [("x", 4.0), ("x", -7.0), ("y", 5.0), ("y", -3.0)])
def test_tripod_measures_the_tilt_from_its_element_ranges(about: str, deg: float) -> None:
    rotation = rot_x(deg) if about == "x" else rot_y(deg)
    f = sim(model="tripod").measure(facing_plane(50.0, rotation)).fields
    assert f["standoff_mm"] == pytest.approx(50.0 / math.cos(math.radians(deg)))
    assert f["incidence_deg"] == pytest.approx(abs(deg))
    expected = (-deg, 0.0) if about == "x" else (0.0, -deg)
    assert f["tilt_deg"] == pytest.approx(expected, abs=1e-9)


def test_tripod_tilt_noise_comes_from_the_element_ranges() -> None:
    """0.02 mm per element over a 10 mm radius: a tilt noise of about 0.1 deg, none when
    the ranges are exact (the model has no angle noise of its own)."""
    s = sim(model="tripod", noise_mm=0.02, seed=4)
    tilts = np.array([s.measure(facing_plane(50.0)).fields["tilt_deg"] for _ in range(400)])
    assert 0.05 < tilts.std() < 0.2
    # on the rod the elements see its curvature (a bias of the tripod's geometry); a lean
    # of 1 deg about WORLD y (tool v here) changes the tilt about v by 1 deg
    rod = Cylinder((500, 0, 300), (0, 0, 1), 40, 500)
    straight = sim(rod, model="tripod").measure(beside_rod()).fields["tilt_deg"]
    leaning = sim(rod.displaced(tilt_deg=(0, 1)), model="tripod").measure(beside_rod())
    change = np.subtract(leaning.fields["tilt_deg"], straight)
    assert abs(change[0]) < 0.01 and abs(change[1]) == pytest.approx(1.0, abs=0.02)


def flawed_rod() -> Cylinder:
    return Cylinder(
        (500, 0, 300),
        (0, 0, 1),
        40,
        500,
        [FlatBottomHole(200.0, 180.0, 4.0, 10.0), Delamination((240, 260), (170, 190), 6.0)],
    )


def peaks(ascan, tof_us: float, c_mm_us: float = 5.92) -> list[tuple[float, float]]:
    """(depth mm, envelope) of the echoes after the front one, crude: local maxima of |v|."""
    t, v = decode_ascan(ascan)
    env = np.abs(v)
    out = []
    for i in range(1, len(t) - 1):
        if env[i] > 0.05 and env[i] >= env[i - 1] and env[i] > env[i + 1] and t[i] > tof_us + 0.5:
            depth = (t[i] - tof_us) * c_mm_us / 2
            if not out or depth - out[-1][0] > 1.0:
                out.append((depth, env[i]))
            elif env[i] > out[-1][1]:
                out[-1] = (depth, env[i])
    return out


@pytest.mark.parametrize(("z", "depths"), [(400, [80.0]), (500, [10.0]), (550, [6.0])])
def test_ascan_shows_the_back_wall_and_the_flaws_at_their_depth(z: float, depths) -> None:
    """Beside the rod (the beam's hit at angle 180 deg): clear, over the flat-bottom hole
    (height 200 mm) and over the delamination (heights 240-260 mm, which shadows the back
    wall; the 4 mm hole covers the whole 0.5 mm spot and shadows it too)."""
    tool = beside_rod()
    tool[:3, 3] = (440, 0, z)
    f = sim(flawed_rod(), ascan=AScanModel(noise=0.0)).measure(tool).fields
    found = peaks(f["ascan"], f["tof_us"])
    assert [round(d) for d, _ in found] == pytest.approx(depths, abs=0.6)
    t, v = decode_ascan(f["ascan"])
    assert t[0] == pytest.approx(f["tof_us"] - 1.0)
    assert np.abs(v).max() == pytest.approx(1.0, abs=0.02)  # the front echo


def test_noise_latency_and_dropouts_follow_the_seed() -> None:
    noisy = {
        "noise_mm": 0.1,
        "latency_ms": 5.0,
        "latency_jitter_ms": 1.0,
        "dropout": 0.2,
    }
    poses = [facing_plane(50.0 + i * 0.5, rot_x(i % 5)) for i in range(300)]
    a = [sim(seed=42, **noisy).measure(p) for p in poses[:1]]
    run1 = [r for s in [sim(seed=42, **noisy)] for r in (s.measure(p) for p in poses)]
    run2 = [r for s in [sim(seed=42, **noisy)] for r in (s.measure(p) for p in poses)]
    other = [r for s in [sim(seed=43, **noisy)] for r in (s.measure(p) for p in poses)]
    assert run1 == run2
    assert run1[0] == a[0]
    assert run1 != other
    echoes = [r for r in run1 if r.fields["echo"]]
    assert 0.7 * 300 < len(echoes) < 0.9 * 300  # 20 % dropouts
    errors = np.array(
        [
            r.fields["standoff_mm"] - (50.0 + i * 0.5) / math.cos(math.radians(i % 5))
            for i, r in enumerate(run1)
            if r.fields["echo"]
        ]
    )
    assert 0.07 < errors.std() < 0.13
    delays = np.array([r.delay_s for r in run1])
    assert delays.mean() == pytest.approx(0.005, abs=0.0003)


def test_probe_plugin_builds_its_simulator_from_the_command_line() -> None:
    parser = UltrasoundProbe.build_parser()
    args = parser.parse_args(
        [
            "--workpiece",
            '{"type": "plane", "point_mm": [0, 0, 0], "normal": [0, 0, 1]}',
            "--offset",
            "0,0,2",
            "--seed",
            "5",
        ]
    )
    probe = UltrasoundProbe(args)
    pose = Pose.from_arrays([0, 0, 50, 0, 0, 0], _metres(facing_plane(50.0)))
    truth = Truth(
        robot="puma", cycle=1, time_s=0.028, stamp_ns=1, joints_deg=(0,) * 6, flange=pose, tool=pose
    )
    reading = probe.measure(truth)
    assert reading is not None and reading.fields["standoff_mm"] == pytest.approx(48.0)


def _metres(t_mm: np.ndarray) -> np.ndarray:
    t = t_mm.copy()
    t[:3, 3] /= 1000.0
    return t


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--offset", "1,2"], "three numbers"),
        (["--dropout", "1.5"], "dropout is 1.5"),
        (["--sound-speed", "0"], "sound_speed_m_s is 0"),
        (["--workpiece", "{bad"], "not valid JSON"),
        (["--workpiece", "[" * 50_000], "--workpiece: objects or arrays nested too deeply"),
        (["--workpiece", "@/dev/zero"], "workpiece file /dev/zero: larger than"),
        (["--rate", "0"], "--rate 0"),
        (["--id", "a/b"], "not a valid key chunk"),
    ],
)
def test_bad_options_exit_2_with_the_value(argv: list[str], needle: str, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        UltrasoundProbe.main(argv)
    assert info.value.code == 2
    assert needle in capsys.readouterr().err


def test_ascan_options_set_the_ascan_model_and_default_to_its_values():
    """``--ascan --ascan-noise A --spot MM`` (valter-sensor-ultrasound --help) give the
    probe an A-scan of that noise and spot; without --ascan there is none."""
    from valter.sensors.probe_options import probe_model_from_args

    def model(*argv: str) -> ProbeModel:
        return probe_model_from_args(UltrasoundProbe.build_parser().parse_args(argv))

    assert model("--ascan", "--ascan-noise", "0.03").ascan == AScanModel(noise=0.03)
    assert model("--ascan", "--spot", "0.7").ascan == AScanModel(spot_mm=0.7)
    assert model("--spot", "0.7").ascan is None

"""rmw_zenoh names, attachment, type hashes and the Range mapping, against the examples
and values published in rmw_zenoh's docs/design.md and by ROS 2 Jazzy."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from valter.ros2 import messages as m
from valter.ros2.attachment import Attachment
from valter.ros2.names import NODE, SUBSCRIPTION, Entity, Qos, liveliness_token, topic_key
from valter.ros2.range_sample import range_to_sample

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
# values published by ROS 2 Jazzy's rosidl (the same strings appear in rmw_zenoh users' code)
PUBLISHED = {
    "std_msgs/msg/String": STRING_HASH,
    m.JOINT_STATE: "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    m.TF_MESSAGE: "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    m.POSE_STAMPED: "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    m.RANGE: "RIHS01_b42b62562e93cbfe9d42b82fe5994dfa3d63d7d5c90a317981703f7388adff3a",
}


@pytest.mark.parametrize("ros_type", PUBLISHED)
def test_type_hashes_computed_from_the_definitions_are_the_published_ones(ros_type):
    assert m.type_hash(ros_type) == PUBLISHED[ros_type]


def test_alter_cycle_hash_is_stable_and_well_formed():
    h = m.type_hash(m.ALTER_CYCLE)
    assert h.startswith("RIHS01_") and len(h) == 7 + 64
    assert h == "RIHS01_6b79029257f32183bc08d1bcc81c0cd538584021b937ece6b1b580dc16809087"


def test_topic_keys_of_the_design_document_examples():
    assert topic_key(0, "/chatter", "std_msgs/msg/String", STRING_HASH) == (
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert topic_key(0, "/robot1/chatter", "std_msgs/msg/String", STRING_HASH) == (
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )


def test_liveliness_tokens_of_the_design_document_examples():
    zid = "aac3178e146ba6f1fc6e6a4085e77f21"
    node = Entity(2, zid, 0, 0, NODE, "", "listener")
    assert liveliness_token(node) == f"@ros2_lv/2/{zid}/0/0/NN/%/%/listener"
    sub = Entity(2, zid, 0, 10, SUBSCRIPTION, "", "listener", "/chatter",
                 "std_msgs/msg/String", STRING_HASH)  # fmt: skip
    assert liveliness_token(sub) == (
        f"@ros2_lv/2/{zid}/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,10:,:,:,,"
    )
    assert Qos(depth=7).encode() == "::,7:,:,:,,"  # the talker's example
    assert Qos(keep_all=True).encode() == "::2,10:,:,:,,"


def test_attachment_layout_and_refusals():
    att = Attachment(5, 1_700_000_000_000_000_001, bytes(range(16)))
    data = att.encode()
    assert len(data) == 33
    assert data[:8] == (5).to_bytes(8, "little") and data[16] == 16
    assert Attachment.decode(data) == att
    with pytest.raises(ValueError, match="33"):
        Attachment.decode(data[:-1])
    with pytest.raises(ValueError, match="GID length"):
        Attachment.decode(data[:16] + b"\x0f" + data[17:])


def test_bad_names_are_refused_with_what_is_allowed():
    with pytest.raises(ValueError, match=r"allowed: 0\.\.232"):
        topic_key(300, "/a", "std_msgs/msg/String", STRING_HASH)
    with pytest.raises(ValueError, match="PACKAGE/msg/Name"):
        topic_key(0, "/a", "String", STRING_HASH)


def test_quaternion_of_rotations():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.linalg.det(q))
        x, y, z, w = m.quaternion(q)
        assert w >= 0 and math.isclose(x * x + y * y + z * z + w * w, 1.0)
        rot = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])  # fmt: skip
        assert np.allclose(rot, q, atol=1e-12)


def _range(r: float, sec: int = 100, lo: float = 0.002, hi: float = 0.1):
    stamp = SimpleNamespace(sec=sec, nanosec=0)
    return SimpleNamespace(header=SimpleNamespace(stamp=stamp), range=r, min_range=lo, max_range=hi)


def test_range_to_sample_keeps_only_what_a_range_measures():
    kw = dict(robot="r", sensor_id="s", seq=3, received_wall_ns=101 * 10**9,
              received_mono_ns=5 * 10**9, sound_speed_m_s=1500.0)  # fmt: skip
    s = range_to_sample(_range(0.02), **kw)
    assert (
        s.echo and s.standoff_mm == pytest.approx(20.0) and s.tof_us == pytest.approx(26.6667, 1e-4)
    )
    assert s.SCHEMA == "valter.sensor.ultrasound/2" and not hasattr(s, "tilt_deg")
    assert s.cycle is None and s.seq == 3
    assert s.stamp_ns == 100 * 10**9 and s.mono_ns == 4 * 10**9  # measured 1 s before arrival
    for r in (float("inf"), float("-inf"), float("nan"), 0.001, 0.5):
        assert not range_to_sample(_range(r), **kw).echo
    future = range_to_sample(_range(0.02, sec=200), **kw)
    assert future.stamp_ns == kw["received_wall_ns"]  # a stamp ahead of arrival is not trusted


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--robot", "a b"], "robot"),
        (["--robot", "a", "--domain-id", "300"], "0..232"),
        (["--robot", "a", "--namespace", "x"], "--namespace"),
        (["--robot", "a", "--probe-mm", "1,2"], "--probe-mm"),
        (["--robot", "a", "--connect", "nonsense"], "endpoint"),
        (["--robot", "a", "--workpiece", '{"type": "cube"}'], "--workpiece"),
        (["--robot", "a", "--beam-tool", "0,0,0"], "--beam-tool"),
        (["--robot", "a", "--listen", "tcp/0.0.0.0:7447"], "--insecure"),
        (["--robot", "a", "--listen", "tcp/[::]:7447"], "--insecure"),
        (["--robot", "a", "--sample-key", "/nonexistent/sample-keys.json"], "--sample-key"),
    ],
)
def test_bad_usage_is_one_line_and_exit_2(argv, words):
    r = subprocess.run([sys.executable, "-m", "valter.cli", "ros2", *argv],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 2 and words in r.stderr


def test_a_sample_key_of_another_sensor_is_refused_naming_the_key_it_lacks(tmp_path):
    from valter.security import init_keystore

    keys = init_keystore(tmp_path / "keys", "a", ["ultrasound/probe"])
    r = subprocess.run(
        [sys.executable, "-m", "valter.cli", "ros2", "--robot", "a",
         "--sample-key", str(keys.sample_keys("sensor.ultrasound.probe"))],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert "--sample-key" in r.stderr and "valter/a/sensor/ultrasound/ros2-range" in r.stderr


def test_signed_bridge_samples_verify_with_the_gateways_keys(tmp_path):
    """In process: each republished sample carries the HMAC of the bridge's sensor key."""
    from rosbags.typesys import Stores, get_typestore

    from valter.bus import loopback_config, open_session
    from valter.ros2 import messages as m
    from valter.ros2.bridge import Bridge, BridgeConfig
    from valter.security import SampleSigner, SampleVerifier, init_keystore

    keys = init_keystore(tmp_path / "keys", "q", ["ultrasound/ros2-range"])
    key = "valter/q/sensor/ultrasound/ros2-range"
    signer = SampleSigner.from_keystore(keys.sample_keys("sensor.ultrasound.ros2-range"), key)
    verifier = SampleVerifier.from_keystore(keys.role_dir("gateway"))
    session = open_session(loopback_config())
    bridge = Bridge(session, BridgeConfig(robot="q"), signer)
    got: list[tuple[bytes, bytes | None]] = []
    sub = session.declare_subscriber(
        key,
        lambda s: got.append(
            (s.payload.to_bytes(), None if s.attachment is None else s.attachment.to_bytes())
        ),
    )
    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    range_msg = t[m.RANGE](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="p"
        ),
        radiation_type=0, field_of_view=0.1, min_range=0.002, max_range=0.1, range=0.02,
        variance=0.0,
    )  # fmt: skip
    try:
        time.sleep(0.2)
        for _ in range(3):
            session.put(bridge.range_key, bytes(store.serialize_cdr(range_msg, m.RANGE)))
        deadline = time.monotonic() + 5
        while len(got) < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        sub.undeclare()
        bridge.close()
        session.close()
    assert len(got) == 3
    verdicts = [verifier.verify(key, data, att, time.time_ns()) for data, att in got]
    assert all(v.ok for v in verdicts), verdicts
    # the same bytes again are a replay, as for the simulated probe's samples
    assert verifier.verify(key, *got[0], time.time_ns()).reason == "replayed"


@pytest.mark.parametrize("beam", [(-1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (1, 2, 3)])
def test_probe_frame_z_is_the_beam(beam):
    probe = m.probe_in_tool((1.0, 2.0, 3.0), beam)
    b = np.asarray(beam, dtype=float) / np.linalg.norm(beam)
    assert np.allclose(probe[:3, 2], b) and np.allclose(probe[:3, 3], (0.001, 0.002, 0.003))
    assert np.allclose(probe[:3, :3] @ probe[:3, :3].T, np.eye(3))
    assert np.isclose(np.linalg.det(probe[:3, :3]), 1.0)


def test_a_stuck_ros_subscriber_fills_the_bounded_queue_and_is_counted_not_waited_for():
    import threading

    from valter.bus import loopback_config, open_session
    from valter.ros2.bridge import OUTBOX, Bridge, BridgeConfig

    session = open_session(loopback_config())
    bridge = Bridge(session, BridgeConfig(robot="q"))
    release = threading.Event()
    sent: list[object] = []
    bridge.topics["tf"].put = lambda message: (release.wait(10), sent.append(message))
    try:
        start = time.monotonic()
        with bridge._lock:  # as a Zenoh callback does
            for i in range(OUTBOX + 100):
                bridge._publish("tf", i)
        assert time.monotonic() - start < 1.0  # never waited for the stuck put
        assert bridge.counters.dropped >= 99
    finally:
        release.set()
        bridge.close()
        session.close()
    summary = bridge.summary()
    assert summary["published"]["tf"] + summary["dropped"] == OUTBOX + 100
    assert sent == sorted(sent)  # in order; what was queued was sent before closing


@pytest.mark.parametrize("mode", [0, 1, 2, 3])  # AlterMode bits: CUMULATIVE 1, WORLD 2
def test_commanded_pose_undoes_the_offset_the_controller_applies(mode):
    """The bridge's commanded (nominal) pose inverts the emulator's ALTER arithmetic
    (emulator/offset.py, VAL-II's rule) for each mode, after several cycles of data."""
    from emulator.offset import AlterIncrement, AlterLimits, PathOffset
    from valter.bus import CycleState
    from valter.kinematics import Location
    from valter.kinematics.rigid import from_matrix, to_matrix
    from valter.protocol.messages import AlterMode

    nominal = Location(596.3, -150.05, 557.4, 90.0, -90.0, 30.0).to_matrix()
    nominal[:3, 3] /= 1000.0  # metres
    limits = AlterLimits(step_mm=10.0, step_deg=2.0, total_mm=100.0, total_deg=30.0)
    offset = PathOffset(
        AlterMode(mode), internal=False, limits=limits, timeout_cycles=3,
        start_rotation=from_matrix(nominal)[0],
    )  # fmt: skip
    sent = [(1.0, -2.0, 0.5, 0.4, -0.3, 1.0), (0.5, 0.5, -1.0, 0.2, 0.6, -0.8)]
    total = [0.0] * 6
    for data in sent:
        offset.take(AlterIncrement(*data))
        total = [a + b for a, b in zip(total, data, strict=True)]
    altered = to_matrix(offset.apply(from_matrix(nominal)))
    assert not np.allclose(altered, nominal, atol=1e-4)  # the offset is there
    state = CycleState(
        robot="q", cycle=2, stamp_ns=1, latency_ms=1.0, margin_ms=10.0,
        frame="WORLD" if mode & 2 else "TOOL", cumulative=bool(mode & 1), error=None,
        correction=sent[-1], total=tuple(total), sensor_seq=None, flags=(), miss=None,
    )  # fmt: skip
    assert np.allclose(m.commanded_matrix(altered, state), nominal, atol=1e-12)
    assert np.array_equal(m.commanded_matrix(altered, None), altered)

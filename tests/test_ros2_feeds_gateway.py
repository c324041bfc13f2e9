"""A ROS 2 node moves the arm: a publisher in rmw_zenoh's form (design.md "Publishers")
sends `sensor_msgs/msg/Range` 2 mm longer than the gateway's desired 20 mm standoff;
`valter ros2 --sample-key` republishes it as a signed ultrasound sample, the gateway,
started with `--keystore` (so it refuses any unsigned sample), corrects along the beam,
and the emulator's arm ends displaced from its nominal path by the gateway's total
correction. The bridge's `commanded_pose` (geometry_msgs/msg/PoseStamped), read as a ROS 2
subscriber would from the key expression of design.md, stays on the nominal path."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from tests.test_emulator_process_startup import B, Emulator, alter_program, write_program
from tests.test_ros2_outsider import RANGE, BridgeProcess
from valter.bus import Truth, free_port, loopback_config, open_session
from valter.security import REASONS, init_keystore

#: the emulator, the bridge and the gateway on the wall clock, the commanded pose read as it
#: comes: run alone (make test); under a second worker's load its last pose came late
pytestmark = pytest.mark.wallclock
STORE = get_typestore(Stores.ROS2_JAZZY)
# a longer move than the shared program's, so that many cycles carry a correction
FAR = (B[0] + 150.0, *B[1:])
PROGRAM = alter_program(3).replace(
    " ".join(f"{v:.2f}" for v in B[:3]), " ".join(f"{v:.2f}" for v in FAR[:3])
)
RANGE_M = 0.022
#: The range stays 2 mm long whatever the arm does, so the correction would grow every
#: cycle to the end, and the last cycles' increments (which the final truth and the
#: bridge's last cycle state need not share: two streams) would decide the commanded-pose
#: check (0.39 and 3.0 mm off in two runs of 2026-12-16). A total cap the correction
#: reaches within a few cycles leaves the last increments zero.
TOTAL_CAP = ("--total-cap-mm", "1.0")
# design.md "Topic and Service name mapping": <domain>/<topic>/<DDS type>/<type hash>;
# the hash is the one ROS 2 Jazzy publishes for geometry_msgs/msg/PoseStamped
COMMANDED = (
    "0/arm3/commanded_pose/geometry_msgs::msg::dds_::PoseStamped_/"
    "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
)


def range_cdr(metres: float) -> bytes:
    t = STORE.types
    now = time.time_ns()
    msg = t["sensor_msgs/msg/Range"](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=now // 10**9, nanosec=now % 10**9),
            frame_id="probe",
        ),
        radiation_type=0, field_of_view=0.1, min_range=0.002, max_range=0.1, range=metres,
        variance=0.0,
    )  # fmt: skip
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/Range"))


def test_a_signed_ros2_range_moves_the_emulated_arm_through_a_keystore_gateway(tmp_path):
    keys = init_keystore(tmp_path / "keys", "arm3", ["ultrasound/ros2-range"])
    bport, own = free_port(), free_port()
    bridge = BridgeProcess(
        "--robot", "arm3", "--domain-id", "0", "--listen", f"tcp/127.0.0.1:{bport}",
        "--sample-key", str(keys.sample_keys("sensor.ultrasound.ros2-range")),
    )  # fmt: skip
    session = open_session(loopback_config(listen_port=own, connect_ports=[bport]))
    truths: list[Truth] = []
    lock = threading.Lock()

    def on_truth(sample) -> None:
        with lock:
            truths.append(Truth.decode(sample.payload.to_bytes()))

    tsub = session.declare_subscriber("valter/arm3/sim/truth", on_truth)
    commanded: list = []

    def on_commanded(sample) -> None:
        msg = STORE.deserialize_cdr(sample.payload.to_bytes(), "geometry_msgs/msg/PoseStamped")
        with lock:
            commanded.append(msg)

    csub = session.declare_subscriber(COMMANDED, on_commanded)
    pub = session.declare_publisher(f"0/arm3/probe/range/{RANGE}")
    stop = threading.Event()

    def ros_node() -> None:  # 200 Hz, as a probe driver would publish
        seq = 0
        while not stop.is_set():
            seq += 1
            att = struct.pack("<qqB", seq, time.time_ns(), 16) + b"\x07" * 16
            pub.put(range_cdr(RANGE_M), attachment=att)
            time.sleep(0.005)

    node = threading.Thread(target=ros_node, daemon=True)
    emulator = Emulator(
        "--clock", "lockstep", "--program", str(write_program(tmp_path, text=PROGRAM)),
        "--execute", "t",
        "--exit-when-done", "--robot", "arm3",
        "--connect", f"tcp/127.0.0.1:{bport}", "--connect", f"tcp/127.0.0.1:{own}",
    )  # fmt: skip
    gateway = None
    try:
        node.start()
        time.sleep(0.5)
        gateway = subprocess.Popen(
            [sys.executable, "-m", "gateway.cli", "--port", emulator.info["serial"],
             "--clock", "wall", "--robot", "arm3", "--sources", "ultrasound/ros2-range",
             "--json-summary", "--connect", f"tcp/127.0.0.1:{bport}",
             "--keystore", str(keys.role_dir("gateway")), *TOTAL_CAP],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert emulator.wait(120) == 0
        gateway.terminate()
        out, err = gateway.communicate(timeout=30)
    finally:
        stop.set()
        node.join(5)
        emulator.stop()
        if gateway is not None and gateway.poll() is None:
            gateway.kill()
        summary = bridge.stop()
        pub.undeclare()
        tsub.undeclare()
        csub.undeclare()
        session.close()
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert lines, (gateway.returncode, out[-2000:], err[-2000:])
    gw = json.loads(lines[-1])
    assert summary["samples"] > 0 and summary["rejected"]["range"] == 0
    assert gw["samples_accepted"] > 0, gw
    # every bridged sample carried a good signature (REASONS: the verifier's refusals)
    assert not any(gw["samples_rejected"].get(r, 0) for r in REASONS), gw
    with lock:
        final_truth = max(truths, key=lambda t: t.cycle)
        final = final_truth.tool
        last_commanded = max(
            commanded, key=lambda c: c.header.stamp.sec * 10**9 + c.header.stamp.nanosec
        )
    # the nominal end is B; the arm ends beyond it along the beam (the gateway's default
    # beam, -x of TOOL, in WORLD): the standoff read 2 mm long, the tool went closer
    moved = np.asarray(final.xyzoat[:3]) - np.asarray(FAR[:3])
    beam = final.matrix_m()[:3, :3] @ np.array([-1.0, 0.0, 0.0])
    assert float(moved @ beam) > 0.5, (moved, beam)  # mm, toward the (assumed) surface
    assert np.linalg.norm(moved - (moved @ beam) * beam) < 0.5  # along the beam only
    # the commanded pose is the nominal end, without the correction (metres in ROS)
    p = last_commanded.pose.position
    assert last_commanded.header.frame_id == "arm3/base_link"
    assert np.linalg.norm(np.array([p.x, p.y, p.z]) * 1000.0 - np.asarray(FAR[:3])) < 0.2

"""The ultrasound plugin as its own process over a real Zenoh session on loopback:
ground truth published here -> plugin process -> samples and heartbeats received here."""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from tests.processes import running
from valter.bus import (
    LatestSubscriber,
    Pose,
    Truth,
    declare_stream_publisher,
    free_port,
    loopback_config,
    open_session,
    sensor_health_key,
    sensor_key,
    truth_key,
    wait_for_subscribers,
)
from valter.bus.payloads import HEADER_FIELDS, SensorHealth, UltrasoundEcho
from valter.cli import main as valter_main
from valter.sensors.ultrasound import UltrasoundProbe

ROBOT, SENSOR = "t1", "probe"
PLUGIN_ARGS = [
    "--robot",
    ROBOT,
    "--id",
    SENSOR,
    "--trigger",
    "truth",
    "--seed",
    "11",
    "--workpiece",
    '{"type": "cylinder", "base_mm": [500, 0, 300], "radius_mm": 40}',
    "--offset",
    "3,0,0",
    "--tilt",
    "0,1",
    "--noise-mm",
    "0.05",
    "--dropout",
    "0.1",
]


def truth_at(cycle: int) -> Truth:
    """Tool beside the rod, beam (tool +z) along WORLD +x at the rod, rising 1 mm a cycle."""
    t = np.eye(4)
    t[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
    t[:3, 3] = (0.400, 0.002 * math.sin(cycle / 5), 0.400 + 0.001 * cycle)
    pose = Pose.from_arrays([400, 0, 400 + cycle, 0, 90, 0], t)
    return Truth(
        robot=ROBOT,
        cycle=cycle,
        time_s=cycle * 0.028,
        stamp_ns=time.time_ns(),
        joints_deg=(0,) * 6,
        flange=pose,
        tool=pose,
    )


@pytest.fixture
def bus() -> Iterator[tuple[object, int]]:
    port = free_port()
    session = open_session(loopback_config(listen_port=port))
    yield session, port
    session.close()


@contextmanager
def plugin(port: int, *extra: str) -> Iterator[subprocess.Popen[str]]:
    """The plugin process connected to the bus on ``port``; killed on the way out if a
    check failed before :func:`stop` ended it."""
    with running(
        [
            sys.executable,
            "-m",
            "valter.sensors.ultrasound",
            *PLUGIN_ARGS,
            "--connect",
            f"tcp/127.0.0.1:{port}",
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    ) as proc:
        yield proc


def stop(proc: subprocess.Popen[str], signum: int) -> tuple[str, str]:
    """Send ``signum`` and wait for the plugin to exit: its stdout and stderr."""
    proc.send_signal(signum)
    return proc.communicate(timeout=10)


def echoes_of(session) -> tuple[list[UltrasoundEcho], object]:
    """The plugin's samples as they arrive (decoded, in order) and their subscriber."""
    received: list[UltrasoundEcho] = []
    sub = session.declare_subscriber(
        sensor_key(ROBOT, "ultrasound", SENSOR),
        lambda s: received.append(UltrasoundEcho.decode(s.payload.to_bytes())),
    )
    return received, sub


def test_truth_to_samples_round_trip_is_deterministic(bus) -> None:
    session, port = bus
    samples = LatestSubscriber(session, sensor_key(ROBOT, "ultrasound", SENSOR))
    health = LatestSubscriber(session, sensor_health_key(ROBOT, "ultrasound", SENSOR))
    received, sub = echoes_of(session)
    pub = declare_stream_publisher(session, truth_key(ROBOT))
    with plugin(port) as proc:
        assert wait_for_subscribers(pub, 20.0), "plugin never subscribed to the truth"
        assert health.store.wait(lambda d: len(d) == 1, 10.0)
        first = next(iter(health.store.snapshot().values())).payload
        assert isinstance(first, SensorHealth) and first.state == "waiting"
        n = 60
        for cycle in range(n):
            pub.put(truth_at(cycle).encode())
            if cycle == n // 2:  # processed in order, so before the last sample
                pub.put(b'{"schema": "valter.sim.truth/1", "cycle": Infinity}')
            time.sleep(0.002)
        assert samples.store.wait(lambda _d: len(received) >= n, 10.0)
        out, err = stop(proc, signal.SIGTERM)
    sub.undeclare()
    assert proc.returncode == 0, err
    assert "rejected ground truth" in err and "Infinity" not in out
    assert [s.cycle for s in received] == list(range(n))
    assert [s.seq for s in received] == list(range(n))
    assert all(s.robot == ROBOT and s.id == SENSOR for s in received)
    # the same seed and inputs in-process give identical measurements
    args = UltrasoundProbe.build_parser().parse_args(PLUGIN_ARGS)
    probe = UltrasoundProbe(args)
    for sample in received:
        expected = probe.measure(truth_at(sample.cycle)).fields
        header = {k: getattr(sample, k) for k in HEADER_FIELDS}
        assert UltrasoundEcho(**header, **expected) == sample  # bit for bit
    echoes = [s for s in received if s.echo]
    assert 0.75 * n <= len(echoes) < n
    # the true rod is 3 mm further away than the nominal 60 mm gap, plus 1 deg lean
    for s in echoes:
        height = 400 + s.cycle - 300
        assert s.standoff_mm == pytest.approx(63 + height * math.tan(math.radians(1)), abs=0.3)
    last = health.store.get(sensor_health_key(ROBOT, "ultrasound", SENSOR)).payload
    assert last.state == "stopping" and last.truths == n and last.rejected == 1
    assert last.samples == n
    samples.close()
    health.close()
    pub.undeclare()


def test_periodic_trigger_samples_at_the_rate_from_the_latest_truth(bus) -> None:
    session, port = bus
    received, sub = echoes_of(session)
    pub = declare_stream_publisher(session, truth_key(ROBOT))
    with plugin(port, "--trigger", "rate", "--rate", "200", "--latency-ms", "3") as proc:
        assert wait_for_subscribers(pub, 20.0)
        pub.put(truth_at(5).encode())
        time.sleep(1.0)
        _out, err = stop(proc, signal.SIGINT)
    sub.undeclare()
    pub.undeclare()
    assert proc.returncode == 0, err
    assert 100 <= len(received) <= 220  # 200 Hz for about a second, host stalls allowed
    assert {s.cycle for s in received} == {5}
    assert [s.seq for s in received] == list(range(len(received)))
    ages = [(b.mono_ns - a.mono_ns) / 1e6 for a, b in itertools.pairwise(received)]
    assert np.median(ages) == pytest.approx(5.0, abs=1.0)


def test_sensor_list_shows_the_ultrasound_plugin(capsys) -> None:
    assert valter_main(["sensor", "list", "--json"]) == 0
    listed = {p["name"]: p for p in json.loads(capsys.readouterr().out)}
    assert listed["ultrasound"]["target"] == "valter.sensors.ultrasound:UltrasoundProbe"
    assert listed["ultrasound"]["kind"] == "ultrasound"
    assert listed["ultrasound"]["schema"] == "valter.sensor.ultrasound/2"
    assert valter_main(["sensor", "list"]) == 0
    assert "ultrasound" in capsys.readouterr().out


def test_plugin_help_and_script_exist() -> None:
    result = subprocess.run(
        [os.path.join(os.path.dirname(sys.executable), "valter-sensor-ultrasound"), "--help"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 0
    assert "--connect" in result.stdout and "Exit codes" in result.stdout
    # docs/sensing.md 1.0: the help says which beam and part compose with a planned scan
    assert "--beam-dir -1,0,0" in " ".join(result.stdout.split())


def test_sensor_list_reports_a_plugin_that_fails_to_load(tmp_path) -> None:
    dist = tmp_path / "broken_sensor-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-sensor\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[valter.sensors]\nbroken = no_such_module_here:Sensor\n"
    )
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from valter.cli import main; sys.exit(main())",
            "sensor",
            "list",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert result.returncode == 1
    listed = {p["name"]: p for p in json.loads(result.stdout)}
    assert "ModuleNotFoundError" in listed["broken"]["error"]
    assert listed["ultrasound"]["error"] == ""

"""A demo recording opens with the shipped Foxglove layout: `valter view RUN.mcap --out`
adds the cell in Foxglove's well-known schemas, and every channel the layout file names
exists in the result. The frames are those the controller reported."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from valter.foxglove.convert import REGENERATED, tool_in_flange
from valter.foxglove.layout import LAYOUT_FILE, layout
from valter.kinematics import Location
from valter.kinematics.dh import flange_matrix
from valter.paths import Cylinder

WORKPIECE = Cylinder(base=(500.0, 150.0, 200.0), radius=40.0, height=200.0).workpiece()


def layout_topics(node) -> set[str]:
    """Topics a Foxglove layout names: 3-D panel topic keys and message paths' topics."""
    found: set[str] = set()
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "topics" and isinstance(value, dict):
                found |= set(value)
            elif key == "value" and isinstance(value, str) and value.startswith("/"):
                found.add(value.split(".", 1)[0])
            else:
                found |= layout_topics(value)
    elif isinstance(node, list):
        for item in node:
            found |= layout_topics(item)
    return found


@pytest.fixture(scope="module")
def demo_recording(demo_run) -> Path:
    """The recording of the corrected scan of ``valter demo`` (tests/conftest.py)."""
    rc = int((demo_run.parent / "demo.rc").read_text())
    assert rc == 0, (demo_run.parent / "demo.stderr").read_text()[-3000:]
    return demo_run / "with-alter.mcap"


def test_the_demos_own_recording_has_every_channel_of_the_shipped_layout(demo_recording):
    """Opened as it is, without `valter view`: the gateway writes the cell's channels."""
    with open(demo_recording, "rb") as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    stats = summary.statistics.channel_message_counts
    needed = layout_topics(json.loads(LAYOUT_FILE.read_text()))
    assert needed >= {"/scene", "/plot/standoff", "/plot/latency", "/gateway/cycle"}
    for topic in needed | {"/tf"}:
        assert topic in channels and stats[channels[topic].id] > 0, topic
    schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert schemas["/tf"].name == "foxglove.FrameTransforms"
    assert schemas["/scene"].name == "foxglove.SceneUpdate"
    assert schemas["/tf"].encoding == "protobuf" and channels["/tf"].message_encoding == "protobuf"
    cycles = stats[channels["/gateway/cycle"].id]
    for topic in ("/tf", "/scene", "/plot/standoff", "/plot/latency"):
        assert stats[channels[topic].id] == cycles, topic  # one per answered cycle
    # the messages decode with Foxglove's own schema (its FileDescriptorSet)
    from foxglove import messages as fm
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(schemas["/tf"].data)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    tf_type = message_factory.GetMessageClass(
        pool.FindMessageTypeByName("foxglove.FrameTransforms")
    )
    with open(demo_recording, "rb") as f:
        _, _, message = next(make_reader(f).iter_messages(topics=["/tf"]))
    decoded = tf_type.FromString(message.data)
    assert [(t.parent_frame_id, t.child_frame_id) for t in decoded.transforms] == [
        ("base_link", "flange"), ("flange", "tool"), ("tool", "probe"),
    ]  # fmt: skip
    assert fm.FrameTransforms.get_schema().name == "foxglove.FrameTransforms"


def test_the_shipped_layout_file_is_the_generated_one():
    assert json.loads(LAYOUT_FILE.read_text()) == json.loads(layout().to_json())


def test_every_channel_of_the_layout_is_in_the_converted_demo_recording(demo_recording, tmp_path):
    out = tmp_path / "run.foxglove.mcap"
    result = subprocess.run(
        [sys.executable, "-m", "valter.cli", "view", str(demo_recording), "--out", str(out),
         "--workpiece", json.dumps(WORKPIECE.to_dict())],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    counts = json.loads(result.stdout)["messages"]
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    stats = summary.statistics.channel_message_counts
    needed = layout_topics(json.loads(LAYOUT_FILE.read_text()))
    assert needed >= {"/scene", "/plot/standoff", "/plot/latency", "/gateway/cycle"}
    for topic in needed | {"/tf"}:
        assert topic in channels, topic
        assert stats[channels[topic].id] > 0, topic
    assert schemas["/tf"] == "foxglove.FrameTransforms"
    assert schemas["/scene"] == "foxglove.SceneUpdate"
    assert counts["/tf"] == stats[channels["/gateway/cycle"].id]  # one per cycle
    # every original channel that holds messages is still there, with all of them; the
    # gateway's own cell channels are redrawn (with the work piece), not copied twice
    with open(demo_recording, "rb") as f:
        before = make_reader(f).get_summary()
    assert sum(c.topic == "/tf" for c in summary.channels.values()) == 1
    for cid, n in before.statistics.channel_message_counts.items():
        topic = before.channels[cid].topic
        if n and topic not in REGENERATED:
            assert stats[channels[topic].id] == n, topic


def test_frames_come_from_the_reported_joints_and_tool(demo_recording):
    with open(demo_recording, "rb") as f:
        reports = [
            json.loads(m.data)
            for _, _, m in make_reader(f).iter_messages(topics=["/alter/location"])
        ]
    assert len(reports) >= 2
    tool = tool_in_flange(reports[0])
    last = reports[-1]  # a later report: its joints and the tool give its pose
    pose = flange_matrix(np.radians(last["joints"])) @ tool
    expected = Location(*(last[k] for k in "xyzoat")).to_matrix()
    assert np.allclose(pose[:3, 3], expected[:3, 3], atol=1e-4)  # 0.1 mm: report rounding
    assert np.allclose(pose[:3, :3], expected[:3, :3], atol=1e-4)


def test_bad_usage_exits_2(tmp_path):
    for argv in ([], ["x.mcap"], ["--live", "x.mcap"], ["x.mcap", "--out", str(tmp_path)],
                 ["--live", "--host", "0.0.0.0"], ["--live", "--beam-tool", "0,0"]):  # fmt: skip
        r = subprocess.run([sys.executable, "-m", "valter.cli", "view", *argv],
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert r.returncode == 2 and r.stderr.startswith("valter view:"), (argv, r.stderr)

"""MCAP recording: JSON-schema channels, read-back, and SIGKILL crash safety."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.test_bus_codec import make_sample
from valter.bus.payloads import UltrasoundSample
from valter.recording import Recorder, read_recording

WRITER = """
import sys, time
from valter.recording import Recorder
rec = Recorder(sys.argv[1])
rec.register("/tick", {"type": "object", "properties": {"i": {"type": "integer"}}})
print("ready", flush=True)
i = 0
while True:
    rec.write("/tick", {"i": i}, log_time_ns=time.time_ns())
    i += 1
    time.sleep(0.001)
"""


def test_channels_are_json_with_jsonschema_and_read_back(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sample = make_sample()
    with Recorder(path) as rec:
        rec.register("/sensor/ultrasound/probe1", UltrasoundSample)
        rec.register("/events", {"type": "object", "properties": {"what": {"type": "string"}}})
        rec.add_metadata("config", {"gateway.toml": "k = 1"})
        for i in range(10):
            rec.write("/sensor/ultrasound/probe1", sample, log_time_ns=1000 + i)
        rec.write("/events", {"what": "alter started"}, log_time_ns=2000, publish_time_ns=1999)
        assert rec.counts() == {"/sensor/ultrasound/probe1": 10, "/events": 1}
    with open(path, "rb") as f:  # the standard seeking reader, as Foxglove reads it
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        channels = {c.topic: c for c in summary.channels.values()}
        assert {c.message_encoding for c in channels.values()} == {"json"}
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        schema = summary.schemas[channels["/sensor/ultrasound/probe1"].schema_id]
        assert schema.name == UltrasoundSample.SCHEMA
        assert json.loads(schema.data) == UltrasoundSample.json_schema()
    rec_back = read_recording(path)
    assert not rec_back.truncated
    ticks = rec_back.topic("/sensor/ultrasound/probe1")
    assert [m.sequence for m in ticks] == list(range(10))
    assert [m.log_time_ns for m in ticks] == [1000 + i for i in range(10)]
    assert UltrasoundSample.decode(json.dumps(ticks[0].data)) == sample
    event = rec_back.topic("/events")[0]
    assert (event.data, event.publish_time_ns) == ({"what": "alter started"}, 1999)
    assert rec_back.schemas["/events"]["properties"]["what"] == {"type": "string"}


def test_misuse_is_refused_with_names(tmp_path: Path) -> None:
    with Recorder(tmp_path / "x.mcap") as rec:
        rec.register("/a", {"type": "object"})
        with pytest.raises(ValueError, match="'/a' is already registered"):
            rec.register("/a", {"type": "object"})
        with pytest.raises(KeyError, match="'/b' is not registered"):
            rec.write("/b", {})
        with pytest.raises(ValueError, match="Out of range float"):
            rec.write("/a", {"x": float("nan")})
    with pytest.raises(RuntimeError, match="closed"):
        rec.write("/a", {})
    with pytest.raises(ValueError, match="flush_interval_s"):
        Recorder(tmp_path / "y.mcap", flush_interval_s=2.0)
    not_mcap = tmp_path / "z.mcap"
    not_mcap.write_bytes(b"hello world, not mcap")
    with pytest.raises(ValueError, match="not an MCAP file"):
        read_recording(not_mcap)


def test_idle_recorder_flushes_its_chunk_within_a_second(tmp_path: Path) -> None:
    path = tmp_path / "idle.mcap"
    rec = Recorder(path, flush_interval_s=0.5)
    rec.register("/a", {"type": "object"})
    rec.write("/a", {"i": 1})
    time.sleep(1.0)  # no further writes: only the background flush can close the chunk
    mid = read_recording(path)
    rec.close()
    assert mid.truncated and [m.data for m in mid.messages] == [{"i": 1}]


def test_sigkill_loses_at_most_the_last_second(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    time.sleep(2.5)
    killed_at = time.time_ns()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    rec = read_recording(path)
    assert rec.truncated
    ticks = rec.topic("/tick")
    assert len(ticks) > 500
    # nothing missing before the last message read back...
    assert [m.data["i"] for m in ticks] == list(range(len(ticks)))
    # ...and that last message is less than a second older than the kill
    assert killed_at - ticks[-1].log_time_ns < 1_000_000_000
    # users' tools read it with the mcap library's plain reader (issue 11, defect 14)
    with open(path, "rb") as f:
        plain = [json.loads(m.data)["i"] for _, c, m in make_reader(f).iter_messages()]
    assert plain == [m.data["i"] for m in ticks]


def test_with_owner_closes_chunks_only_flush_if_due_closes_a_chunk(tmp_path: Path) -> None:
    """src/valter/recording/writer.py: with ``owner_closes_chunks`` no write closes a
    chunk, however large or old; :meth:`Recorder.flush_if_due` closes it when it holds
    ``chunk_size`` bytes or its oldest message is ``flush_interval_s`` old, and what it
    closed reads back with mcap's plain reader while the recorder is still open."""
    path = tmp_path / "owner.mcap"
    rec = Recorder(
        path, chunk_size=2048, flush_interval_s=0.05, background_flush=False,
        owner_closes_chunks=True,
    )  # fmt: skip
    rec.register("/a", {"type": "object"})
    start = path.stat().st_size
    for i in range(100):  # ~2.5 KB of messages each 25 bytes, past chunk_size
        rec.write("/a", {"i": i, "pad": "x" * 10})
    time.sleep(0.06)  # and older than flush_interval_s
    rec.write("/a", {"i": 100, "pad": "x" * 10})
    assert path.stat().st_size == start  # no write closed the chunk
    assert rec.flush_if_due()
    with path.open("rb") as f:
        got = [json.loads(m.data)["i"] for _, _, m in make_reader(f).iter_messages()]
    assert got == list(range(101))
    rec.write("/a", {"i": 101})
    assert not rec.flush_if_due()  # 12 bytes, not yet 0.05 s old
    time.sleep(0.06)
    assert rec.flush_if_due()
    rec.close()
    assert [m.data["i"] for m in read_recording(path).messages] == list(range(102))

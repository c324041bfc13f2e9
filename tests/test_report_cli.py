"""``valter report`` on a recording made by the real gateway process."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from tests.gateway_process_rig import Controller, Sensor
from valter.bus import free_port


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    zport = free_port()
    controller = Controller(tmp / "serial")
    record = tmp / "run.mcap"
    gateway = subprocess.Popen(
        [
            sys.executable, "-m", "gateway.cli", "--port", str(controller.link_path),
            "--listen", f"tcp/127.0.0.1:{zport}", "--record", str(record),
            "--max-age-ms", "2000",
        ],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    sensor = None
    try:
        controller.wait_up()
        sensor = Sensor(zport)
        time.sleep(0.5)
        controller.start_alter(mode=3)
        for cycle in range(60):
            sensor.sample(21.0 - min(cycle, 10) * 0.1)
            time.sleep(0.005)
            controller.request(cycle)
        gateway.send_signal(signal.SIGTERM)
        gateway.wait(timeout=20)
    finally:
        if sensor is not None:
            sensor.close()
        if gateway.poll() is None:
            gateway.kill()
            gateway.wait()
        controller.close()
    return record


def test_report_summary_and_plots(recording, tmp_path):
    out = tmp_path / "plots"
    run = subprocess.run(
        [sys.executable, "-m", "valter.cli", "report", str(recording), "--out", str(out), "--json"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    s = json.loads(run.stdout)
    assert s["cycles"] == 60
    assert set(s["misses_by_class"]) == {"gateway", "controller", "host_stall"}
    assert s["gateway_misses"] == sum(s["misses_by_class"].values())
    assert 0 < s["latency_p50_ms"] <= s["latency_p99_ms"] <= s["latency_max_ms"]
    assert 0.8 <= s["standoff_max_mm"] <= 1.0 + 1e-9  # the first samples may miss a cycle
    assert s["corrections"]["dx"]["change_max"] > 0
    for name in ("latency_histogram.png", "standoff_and_corrections.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = subprocess.run(
        [sys.executable, "-m", "valter.cli", "report", str(recording)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert text.returncode == 0 and "latency (ms)" in text.stdout and "p99.9" in text.stdout


def test_misses_are_the_controllers_count_from_the_recorded_summary(recording, tmp_path):
    """docs/gateway.md, ``valter report``: ``misses`` and ``misses_seen_by_controller`` are
    the controller's count, from the recording's ``/gateway/summary``, whatever the
    gateway's own deadline judged of the cycles (``gateway_misses``); a recording without
    its summary (as SIGKILL leaves one) has none to give: null, and the text says so."""
    told = tmp_path / "told.mcap"  # the controller counted 6, unlike the cycles' own flags
    seen = {"flagged": 4, "reply_timeout": 2, "requests_not_received": 0}
    _copy(recording, told, {"misses": 6, "misses_seen_by_controller": seen})
    s = json.loads(_report(told, "--json").stdout)
    assert s["misses"] == 6 and s["misses_seen_by_controller"] == seen
    assert s["gateway_misses"] == sum(s["misses_by_class"].values())
    assert "6 (as the controller counted them)" in _report(told).stdout
    cut = tmp_path / "cut.mcap"
    _copy(recording, cut, None)
    cut_run = _report(cut, "--json")
    assert cut_run.returncode == 0, cut_run.stderr
    assert json.loads(cut_run.stdout)["misses"] is None
    assert "not known: the recording has no summary" in _report(cut).stdout


def _copy(source, target, summary: dict | None, drop_seqs: range = range(0)) -> None:
    """``source``'s messages into a new MCAP file ``target``, its ``/gateway/summary``
    updated with ``summary`` (None: left out), without the recorded samples whose ``seq``
    is in ``drop_seqs``."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(source, "rb") as f, open(target, "wb") as out:
        writer = Writer(out)
        writer.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in make_reader(f).iter_messages():
            data = message.data
            if channel.topic == "/sensor" and json.loads(data)["payload"]["seq"] in drop_seqs:
                continue
            if channel.topic == "/gateway/summary":
                if summary is None:
                    continue
                data = json.dumps({**json.loads(data), **summary}).encode()
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding,
                    schemas.get(schema.id, 0) if schema else 0,
                )  # fmt: skip
            writer.add_message(channels[channel.id], message.log_time, data, message.publish_time)
        writer.finish()


def test_samples_missing_from_the_recording_are_counted_per_key(recording, tmp_path):
    """docs/gateway.md, ``valter report``: per sensor key, the samples recorded and the
    ``seq`` numbers missing between them (what a loop far behind lets its Zenoh queue
    overwrite, unchecked and unrecorded). The fixture's probe sent one sample a cycle;
    a copy without five of them misses five."""
    whole = json.loads(_report(recording, "--json").stdout)["samples"]
    ((key, counts),) = whole.items()
    assert key.endswith("/ultrasound0") and counts["missing"] == 0 and counts["recorded"] >= 50
    holed = tmp_path / "holed.mcap"
    _copy(recording, holed, {}, drop_seqs=range(20, 25))
    s = json.loads(_report(holed, "--json").stdout)["samples"]
    assert s == {key: {"recorded": counts["recorded"] - 5, "missing": 5}}
    assert f"{key}: {counts['recorded'] - 5} recorded, 5 missing" in _report(holed).stdout


def _report(path, *flags: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "valter.cli", "report", str(path), *flags],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def test_report_refuses_what_is_not_a_recording(tmp_path):
    bogus = tmp_path / "x.mcap"
    bogus.write_bytes(b"not an mcap file")
    run = subprocess.run(
        [sys.executable, "-m", "valter.cli", "report", str(bogus)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 2 and "not an MCAP file" in run.stderr


def test_a_refused_sample_names_no_seq_the_count_believes():
    """A refused sample (a forged one among them) may carry any ``seq``: only the accepted
    ones are counted."""
    from valter.cli.report import sample_gaps

    records = [{"key": "k", "verdict": "accepted", "payload": {"seq": n}} for n in (1, 2, 4)]
    records += [
        {"key": "k", "verdict": "bad_signature", "payload": {"seq": 10**12}},
        {"key": "k", "verdict": "malformed", "payload": "{not json"},
        {"key": "k", "verdict": "accepted", "payload": {"seq": True}},
    ]
    assert sample_gaps(records) == {"k": {"recorded": 3, "missing": 1}}

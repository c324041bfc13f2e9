"""Hostile and broken inputs against the real ``valter-gateway`` process (issue 11's
defects 2, 3, 5, 6, 7, 11 and 12), each from the docs' promises: a scripted controller on a
pty and real Zenoh sessions on loopback, as in test_gateway_daemon.py."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time

import zenoh

from tests import gateway_process_rig as gateway_rig
from valter.bus import query_json, sensor_key, status_key
from valter.protocol import AlterEnd, CycleRequest, EndReason, Error, ErrorCode, Status
from valter.recording import read_recording


def _finish(proc: subprocess.Popen) -> tuple[int, dict, str]:
    """SIGTERM, then the exit code, the --json-summary and stderr."""
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=20)
    lines = [line for line in out.splitlines() if line.startswith("{")]
    return proc.returncode, (json.loads(lines[-1]) if lines else {"stderr": err}), err


def _put(sensor: gateway_rig.Sensor, data: bytes) -> None:
    """On the gateway's accepted sensor key; Zenoh may not drop it (a large or a rapid
    put may be dropped under the default congestion control)."""
    sensor.session.put(sensor.key, data, congestion_control=zenoh.CongestionControl.BLOCK)


def _ended(controller) -> bool:
    return any(isinstance(m, AlterEnd) for m in controller.collect(0.0))


def test_a_sample_from_the_future_never_disables_the_data_age_watchdog(rig):
    controller, _start, _zport, _record = rig
    gateway, sensor = gateway_rig.gateway_and_sensor(
        rig, "--max-age-ms", "100", "--hold-limit-ms", "300"
    )
    try:
        for session in range(2):  # ... nor in a later session
            controller.start_alter(mode=1)
            for cycle in range(150):
                if cycle < 5:
                    sensor.sample(21.0)
                elif cycle == 5 and session == 0:  # an hour ahead; then the sensor dies
                    sensor.sample(21.0, mono_ns=time.monotonic_ns() + 3600 * 10**9)
                time.sleep(0.028)
                controller.request(cycle)
                if _ended(controller):
                    break
            else:
                raise AssertionError(f"session {session}: ALTER went on without sensor data")
            controller.send(AlterEnd(cycle, EndReason.HOST_REQUEST))
            controller.collect(0.3)
        code, summary = gateway_rig.stop_gateway(gateway)
    finally:
        sensor.close()
    assert code == 0 and summary["samples_rejected"]["future"] >= 1


def test_nested_and_oversized_payloads_stop_no_bookkeeping_and_replay_counts_replies(
    rig,
    tmp_path,
):
    controller, _start, _zport, record = rig
    gateway, sensor = gateway_rig.gateway_and_sensor(rig, "--max-age-ms", "2000")
    try:
        controller.start_alter(mode=3)
        for cycle in range(40):
            if cycle == 10:
                _put(sensor, b"[" * 3000)  # small, but deeper than Python's JSON recursion
                _put(sensor, b'{"a":' * 40_000 + b"1" + b"}" * 40_000)  # 240 KB, nested
            sensor.sample(21.0)
            time.sleep(0.01)
            controller.request(cycle)
        code, summary = gateway_rig.stop_gateway(gateway)
    finally:
        sensor.close()
    assert code == 0, summary
    assert summary["cycles"] == 40 and summary["replies_written"] == 40
    assert summary["samples_rejected"]["malformed"] >= 1
    assert summary["samples_rejected"]["oversized"] >= 1, summary
    assert not summary["work_errors"]

    def thin(topic: str, data: dict) -> dict | None:
        return None if topic == "/gateway/correction" and data["cycle"] >= 30 else data

    # a recording that lacks replies the gateway wrote is not "reproduced"
    run = gateway_rig.replay(
        gateway_rig.edited_copy(read_recording(record), tmp_path / "thinned.mcap", thin)
    )
    assert run.returncode == 1, run.stdout
    assert "lacks 10" in run.stdout


def test_a_flood_of_unknown_ids_and_bad_samples_is_counted_not_logged_or_recorded(
    rig,
):
    controller, _start, _zport, record = rig
    gateway, sensor = gateway_rig.gateway_and_sensor(rig, "--max-age-ms", "2000")
    stop = threading.Event()

    def flood() -> None:  # made-up ids on the gateway's robot, as fast as Python puts
        n = 0
        while not stop.is_set():
            sensor.session.put(sensor_key("puma", "ultrasound", f"imp{n % 3000}"), b"{}")
            n += 1

    thread = threading.Thread(target=flood)
    try:
        controller.start_alter(mode=3)
        began = time.monotonic()
        thread.start()
        for cycle in range(40):
            sensor.sample(21.0)
            if cycle % 4 == 0:
                for _ in range(200):
                    _put(sensor, b"not json")  # on the accepted key: rejected, 2000 in all
            time.sleep(0.02)
            controller.request(cycle)  # every reply arrives
        stop.set()
        thread.join()
        time.sleep(1.0)  # what the flood held up in Zenoh's queues arrives
        code, summary, stderr = _finish(gateway)
        seconds = time.monotonic() - began
    finally:
        stop.set()
        sensor.close()
    assert code == 0, summary
    assert summary["cycles"] == 40
    by_source = summary["samples_rejected_by_source"]
    foreign = sum(v.get("unknown_source", 0) for v in by_source.values())
    assert foreign >= 1000 and len(by_source) <= 66  # 64 sources, "other", ultrasound0
    malformed = summary["samples_rejected"]["malformed"]
    assert malformed >= 1000  # of the 2000 put (Zenoh may drop some under the flood)
    warnings = [line for line in stderr.splitlines() if "WARNING" in line]
    assert len(warnings) < 100, len(warnings)
    rec = read_recording(record)
    rejected = [m for m in rec.topic("/sensor") if m.data["verdict"] != "accepted"]
    # a bounded sample: a burst of 100, then 20 a second (gateway.intake); counts cover all
    assert len(rejected) <= 100 + 20 * seconds
    assert len(rejected) + summary["samples_rejected_unrecorded"] == malformed


def test_status_answers_its_own_key_fresh_and_refuses_floods(rig):
    controller, _start, _zport, _record = rig
    gateway, sensor = gateway_rig.gateway_and_sensor(rig)
    key = status_key("puma")
    try:
        first = query_json(sensor.session, key)
        time.sleep(1.0)
        second = query_json(sensor.session, key)
        assert first and second and second[0]["state"] == "idle"
        assert second[0]["stamp_ns"] - first[0]["stamp_ns"] > 0.8e9  # fresh while idle
        assert second[0]["uptime_s"] - first[0]["uptime_s"] > 0.8
        assert query_json(sensor.session, "**") == []  # not an answer to everything
        assert query_json(sensor.session, "valter/puma/gateway/*") == []
        errors = [r for r in sensor.session.get(f"{key}?verbose=1", timeout=2.0) if r.err]
        assert errors and b"no payload" in errors[0].err.payload.to_bytes()
        errors = [r for r in sensor.session.get(key, payload=b"x", timeout=2.0) if r.err]
        assert errors
        # a query flood during ALTER: every reply still arrives, the answers are bounded
        stop = threading.Event()

        def flood() -> None:
            while not stop.is_set():
                sensor.session.get(key, lambda _reply: None, timeout=0.5)
                time.sleep(0.0002)

        thread = threading.Thread(target=flood)
        controller.start_alter(mode=3)
        thread.start()
        for cycle in range(40):
            sensor.sample(21.0)
            time.sleep(0.02)
            controller.request(cycle)
        stop.set()
        thread.join()
        code, summary = gateway_rig.stop_gateway(gateway)
    finally:
        sensor.close()
    assert code == 0 and summary["cycles"] == 40
    queries = summary["status_queries"]
    assert queries["rate_limited"] > 0 and queries["wildcard"] >= 2 and queries["refused"] >= 2


def test_misses_are_counted_as_the_controller_counted_them(rig):
    """protocols/val2-alter.md 3.9: a host that stops answering after cycle 9 (lead 1,
    timeout 4): requests 11-14 carry REPLY_MISSED, the fifth miss stops the arm with
    ERROR REPLY_TIMEOUT arg 5; the controller counted 5 misses, and they reach the
    gateway all at once when it runs again (SIGSTOP, a VM pause)."""
    controller, _start, _zport, _record = rig
    gateway = gateway_rig.gateway_up(rig)
    controller.start_alter(mode=3)
    for cycle in range(10):
        time.sleep(0.028)
        controller.request(cycle)
    link, now = controller.link, time.monotonic()
    for cycle in range(10, 15):
        status = Status.REPLY_MISSED if cycle > 10 else Status(0)
        link.send(CycleRequest(cycle, status=status).encode(), now)
    link.send(Error(14, ErrorCode.REPLY_TIMEOUT, 5).encode(), now)
    link.send(AlterEnd(14, EndReason.ERROR).encode(), now)
    controller._write(False)
    controller.collect(0.5)
    code, summary = gateway_rig.stop_gateway(gateway)
    assert code == 0
    assert summary["misses"] == 5, summary
    assert summary["misses_seen_by_controller"] == {
        "flagged": 4,
        "reply_timeout": 1,
        "requests_not_received": 0,
    }
    assert "gateway_misses" in summary  # the gateway's own figure, a diagnostic


def test_after_sigstop_the_summary_counts_what_the_controller_counted(tmp_path):
    """The real emulator in wall clock (timeout 4 cycles) and the gateway stopped for
    200 ms mid-ALTER: the controller stops the arm (REPLY_TIMEOUT); the gateway's
    ``misses`` equals the emulator's own count, whatever else the loaded host adds."""
    import os
    import queue
    from pathlib import Path

    from valter.bus import free_port
    from valter.paths import Cylinder, circles_program

    program = circles_program(Cylinder(), rings=1, points_per_circle=24, alter_mode=3)
    program_file = tmp_path / "scan.v2"
    program_file.write_text(program.text)
    tool = ",".join(f"{v:g}" for v in program.tool.as_tuple())
    bin_dir = Path(sys.executable).parent
    emulator = subprocess.Popen(
        [
            str(bin_dir / "valter-emulator"), "--pty", "--pty-link", str(tmp_path / "arm.pty"),
            "--clock", "wall",
            "--program", str(program_file), "--execute", program.name, f"--tool={tool}",
            "--no-wrist-limits", "--robot", "puma", "--exit-when-done", "--json-events",
            "--no-truth", "--timeout-cycles", "4",
        ],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    gateway = None
    try:
        ports = json.loads(emulator.stdout.readline())
        lines: queue.Queue[str] = queue.Queue()
        reader = threading.Thread(target=lambda: [lines.put(x) for x in emulator.stdout])
        reader.daemon = True
        reader.start()
        gateway = subprocess.Popen(
            [
                sys.executable, "-m", "gateway.cli", "--port", ports["link"] or ports["serial"],
                "--hold-limit-ms", "600000", "--json-summary", "--sessions", "1",
                "--listen", f"tcp/127.0.0.1:{free_port()}",
            ],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        )  # fmt: skip
        while "alter_start" not in lines.get(timeout=60):
            pass
        time.sleep(1.0)
        os.kill(gateway.pid, signal.SIGSTOP)
        time.sleep(0.2)
        os.kill(gateway.pid, signal.SIGCONT)
        out, _ = gateway.communicate(timeout=60)
        emulator.wait(timeout=60)
        events = []
        while not lines.empty():
            events.append(json.loads(lines.get()))
    finally:
        for proc in (gateway, emulator):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    counted = events[-1]["session"]["misses"]
    assert counted >= 5  # 200 ms of 28 ms cycles, beyond the 4 tolerated
    summary = json.loads([line for line in out.splitlines() if line.startswith("{")][-1])
    assert summary["misses"] == counted, (summary["misses_seen_by_controller"], counted)


def test_a_session_that_starts_in_the_same_read_as_the_last_one_ends_is_answered(rig):
    """Back-to-back sessions (wt/conf at 4 ms): ALTER_END, ALTER_START and the
    LOCATION_REPORT of the next session in one write; the next session's requests are
    answered."""
    from tests.gateway_process_rig import REPORT
    from valter.protocol import AlterMode, AlterStart

    controller, _start, _zport, _record = rig
    gateway = gateway_rig.gateway_up(rig)
    controller.start_alter(mode=3)
    for cycle in range(5):
        controller.request(cycle)
    link, now = controller.link, time.monotonic()
    link.send(AlterEnd(4, EndReason.PROGRAM).encode(), now)
    link.send(AlterStart(AlterMode(3)).encode(), now)
    link.send(REPORT.encode(), now)
    controller._write(False)
    for cycle in range(5):
        assert controller.request(cycle).cycle == cycle
    code, summary = gateway_rig.stop_gateway(gateway)
    assert code == 0 and summary["cycles"] == 10 and summary["sessions"] >= 1

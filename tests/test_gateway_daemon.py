"""The real ``valter-gateway`` process against a scripted controller on a pty (the shared
codec's Link on the master side) and real Zenoh sessions on loopback (the rig:
tests/gateway_process_rig.py)."""

from __future__ import annotations

import dataclasses
import json
import signal
import time

import pytest

from gateway.replay import replay as gateway_replay
from gateway.timing_log import read_timing_log
from tests.gateway_process_rig import (
    Sensor,
    edited_copy,
    gateway_and_sensor,
    gateway_up,
    replay,
    stop_gateway,
)
from valter import protocol
from valter.bus import (
    CycleState,
    LatestSubscriber,
    cycle_key,
    query_json,
    status_key,
)
from valter.bus.payloads import UltrasoundSample
from valter.line import LineRefused, open_line
from valter.recording import read_recording


def test_wall_clock_session_recovery_shutdown_and_replay(rig):
    controller, _start, zport, record = rig
    timing = record.with_name("timing.jsonl")
    gateway = gateway_up(rig, "--max-age-ms", "2000", "--timing-log", str(timing))
    with pytest.raises(LineRefused, match="another process holds it"):
        open_line(str(controller.link_path))  # a second host on the gateway's port
    sensor = Sensor(zport)
    cycles = LatestSubscriber(sensor.session, cycle_key("puma"))
    time.sleep(0.5)  # the Zenoh link between the two sessions
    try:
        controller.start_alter(mode=3)
        replies = []
        for cycle in range(40):
            sensor.sample(23.0)
            time.sleep(0.005)
            # cycle 10's request is corrupted on the line: NAK, retransmission, reply
            replies.append(controller.request(cycle, corrupt=cycle == 10))
        assert [r.cycle for r in replies] == list(range(40))
        assert any(r.dx != 0.0 or r.dy != 0.0 for r in replies)  # corrections flowed
        # telemetry: the per-cycle state and the status queryable, over real Zenoh
        assert cycles.store.wait(
            lambda latest: any(m.payload.cycle == 39 for m in latest.values()), 5.0
        )
        state = cycles.store.get(cycle_key("puma")).payload
        assert isinstance(state, CycleState) and state.frame == "WORLD" and state.cumulative
        assert state.correction == replies[-1].vector and state.latency_ms > 0
        status = query_json(sensor.session, status_key("puma"))
        assert status and status[0]["state"] == "altering" and status[0]["cycles"] >= 36
        cycles.close()
        # the port goes away and comes back at the same path (a new pty)
        controller.close()
        time.sleep(0.3)
        controller.open()
        controller.wait_up()
        controller.start_alter(mode=1)
        for cycle in range(100, 110):
            sensor.sample(21.0)
            time.sleep(0.005)
            assert controller.request(cycle).cycle == cycle & 0xFF
        # SIGTERM: ALTER_END from the host, exit 0, the recording flushed
        gateway.send_signal(signal.SIGTERM)
        seen = controller.collect(0.6)
        assert any(
            isinstance(m, protocol.AlterEnd) and m.reason is protocol.EndReason.HOST_REQUEST
            for m in seen
        )
        controller.send(protocol.AlterEnd(109, protocol.EndReason.HOST_REQUEST))
        controller.pump()
        code, summary = stop_gateway(gateway, signalled=True)
    finally:
        sensor.close()
    assert code == 0, summary
    assert summary["cycles"] == 50 and summary["sessions"] >= 2
    # --timing-log: one line per reply, the loop's times on the monotonic clock in order
    times = read_timing_log(timing)
    assert [t["cycle"] for t in times] == [*range(40), *range(100, 110)]
    assert all(0 < t["idle_ns"] <= t["read_ns"] < t["written_ns"] for t in times)
    slack = summary["loop_slice_max_ms_by_work"]  # the slack items by name
    assert {t["idle_after"] for t in times} <= {"read", "link_timer", "sample_tick", *slack}
    rec = read_recording(record)
    assert not rec.truncated
    events = [m.data["kind"] for m in rec.topic("/gateway/event")]
    assert "port" in events and "link_rejected" in events
    run = replay(record, "--json-summary")
    result = json.loads(run.stdout)
    assert run.returncode == 0 and result["reproduced"] and result["replies"] == 50


def test_requests_on_the_controllers_grid_get_replies_computed_ahead_and_replay(rig):
    """docs/gateway.md, sample choice: at the cut-off before a request its reply is computed
    ahead with the sample the request will get, and sent unchanged (the summary's
    ``replies_computed_ahead``); the replies are the ones computed at the request, so the
    replay, which never computes ahead, reproduces every one."""
    controller, _start, zport, record = rig
    gateway = gateway_up(rig, "--max-age-ms", "2000")
    sensor = Sensor(zport)
    time.sleep(0.5)  # the Zenoh link between the two sessions
    try:
        controller.start_alter(mode=3)
        t0, replies = time.monotonic() + 0.1, []
        for cycle in range(40):  # on the 28 ms grid; the sample well before the cut-off
            time.sleep(max(0.0, t0 + 0.028 * cycle - 0.018 - time.monotonic()))
            sensor.sample(23.0 - 0.02 * cycle)
            time.sleep(max(0.0, t0 + 0.028 * cycle - time.monotonic()))
            replies.append(controller.request(cycle))
        assert [r.cycle for r in replies] == list(range(40))
        assert any(r.dx != 0.0 or r.dy != 0.0 for r in replies)
        code, summary = stop_gateway(gateway)
    finally:
        sensor.close()
    assert code == 0 and summary["replies_written"] == 40
    # the first is answered before the grid is known; a VM pause may cost a few more
    assert summary["replies_computed_ahead"] >= 20, summary["replies_computed_ahead"]
    run = replay(record, "--json-summary")
    result = json.loads(run.stdout)
    assert run.returncode == 0 and result["reproduced"] and result["replies"] == 40


def test_bad_sensor_data_holds_then_ends_alter(rig):
    controller, _start, _zport, record = rig
    gateway, sensor = gateway_and_sensor(rig, "--max-age-ms", "50", "--hold-limit-ms", "300")
    try:
        controller.start_alter(mode=0)
        first = None
        for cycle in range(60):
            if cycle < 5:
                sensor.sample(22.0)
            elif cycle == 5:
                sensor.sample(22.0, mono_ns=time.monotonic_ns() - 10**9)  # stale
                sensor.raw(b'{"schema":"valter.sensor.ultrasound/1","robot":"puma"}')  # malformed
                sensor.raw(b"not json at all")
                bad = json.loads(UltrasoundSample(
                    robot="puma", id="ultrasound0", seq=999, stamp_ns=1, mono_ns=1, cycle=None,
                    echo=True, standoff_mm=22.0, tof_us=1.0, amplitude=1.0, tilt_deg=(0.0, 0.0),
                    incidence_deg=0.0, sound_speed_m_s=1480.0,
                ).encode())  # fmt: skip
                bad["standoff_mm"] = float("nan")
                sensor.raw(json.dumps(bad).encode())
            time.sleep(0.028)
            reply = controller.request(cycle)
            if cycle == 4:
                first = reply.vector
            if cycle > 8 and first is not None:
                assert reply.vector == first  # non-cumulative hold: the offset is kept
            ends = [m for m in controller.collect(0.0) if isinstance(m, protocol.AlterEnd)]
            if ends:
                break
        else:
            ends = [m for m in controller.collect(0.5) if isinstance(m, protocol.AlterEnd)]
        assert ends and ends[0].reason is protocol.EndReason.HOST_REQUEST
        code, summary = stop_gateway(gateway)
    finally:
        sensor.close()
    assert code == 0
    rejected = summary["samples_rejected"]
    assert rejected["malformed"] >= 2 and rejected["nan"] >= 1 and rejected["stale"] >= 1
    rec = read_recording(record)
    assert "data_loss" in {m.data["kind"] for m in rec.topic("/gateway/event")}
    verdicts = {m.data["verdict"] for m in rec.topic("/sensor")}
    assert {"accepted", "malformed", "nan"} <= verdicts  # "stale" is decided at use time


def test_sigkill_leaves_a_readable_recording(rig):
    controller, _start, _zport, record = rig
    gateway = gateway_up(rig)
    controller.start_alter()
    for cycle in range(80):
        controller.request(cycle)
        time.sleep(0.02)
    time.sleep(1.2)  # every message is now older than the flush interval
    gateway.kill()
    gateway.wait()
    rec = read_recording(record)
    assert rec.truncated
    assert len(rec.topic("/alter/request")) == 80
    assert len(rec.topic("/gateway/cycle")) == 80
    # the mcap library's plain reader, as users' tools use it (issue 11, defect 14)
    from mcap.reader import make_reader

    with open(record, "rb") as f:
        topics = [c.topic for _, c, _ in make_reader(f).iter_messages()]
    assert topics.count("/alter/request") == 80 and topics.count("/gateway/cycle") == 80


def test_host_fault_on_data_loss(rig):
    controller, _start, _zport, _record = rig
    gateway = gateway_up(rig, "--hold-limit-ms", "100", "--on-data-loss", "host_fault")
    controller.start_alter(mode=1)
    errors = []
    for cycle in range(200):  # no sensor at all: hold, then ERROR HOST_FAULT (breaks early)
        time.sleep(0.028)
        controller.request(cycle)
        errors += [m for m in controller.collect(0.0) if isinstance(m, protocol.Error)]
        if errors:
            break
    assert errors and errors[0].code is protocol.ErrorCode.HOST_FAULT
    code, summary = stop_gateway(gateway)
    assert code == 0 and summary["cycles"] >= 4


@pytest.mark.parametrize(
    ("field", "value"),
    [("reply_hex", "11060000000000000000ff"), ("predicted_mm", 0.25)],
)
def test_replay_reports_the_first_difference(rig, tmp_path, field, value):
    """A reply's bytes, and in a version 3 recording (docs/gateway.md) the standoff
    prediction too, are compared: a changed one is named with its cycle. That includes the
    replies the loop records after the controller's ALTER_END (its records are written in
    the slack after each reply, the ALTER_END when it is read: outsider5 finding 1, the
    order here as in that report's recording), and only a replay that compared every reply
    the summary says were written says all were reproduced."""
    controller, _start, _zport, record = rig
    gateway = gateway_up(rig)
    controller.start_alter(mode=3)
    for cycle in range(10):
        controller.request(cycle)
    controller.send(protocol.AlterEnd(9, protocol.EndReason.PROGRAM))
    controller.collect(0.3)
    code, summary = stop_gateway(gateway)
    assert code == 0 and summary["replies_written"] == 10 and summary["sessions"] == 1
    source = read_recording(record)
    assert field in source.schemas["/gateway/correction"]["properties"]
    ends = [m for m in source.messages if m.topic == "/alter/end"]
    rest = [m for m in source.messages if m.topic != "/alter/end"]
    after_8 = next(
        i + 1
        for i, m in enumerate(rest)
        if m.topic == "/gateway/correction" and m.data["cycle"] == 8
    )
    late = dataclasses.replace(source, messages=rest[:after_8] + ends + rest[after_8:])
    result = gateway_replay(edited_copy(late, tmp_path / "late.mcap", lambda _t, d: d))
    assert result.ok and result.replies == result.recorded == 10

    def tamper(topic: str, data: dict) -> dict:
        if topic == "/gateway/correction" and data["cycle"] == 9:
            return {**data, field: value}
        return data

    run = replay(edited_copy(late, tmp_path / "tampered.mcap", tamper))
    assert run.returncode == 1
    assert "cycle 9" in run.stdout and str(value) in run.stdout


def test_a_version_1_controller_is_refused_and_named(rig):  # VER-3
    controller, _start, _zport, _record = rig
    gateway = gateway_up(rig)
    v1 = protocol.AlterStart(protocol.AlterMode(3), first_cycle=4).encode()[:17]
    controller.link.send(v1, time.monotonic())
    controller._write(False)  # the rig writes what its link queued
    errors = [m for m in controller.collect(1.0) if isinstance(m, protocol.Error)]
    assert errors == [protocol.Error(4, protocol.ErrorCode.VERSION, 2)]
    controller.send(protocol.CycleRequest(4))
    assert not [m for m in controller.collect(0.5) if isinstance(m, protocol.AlterData)]
    proc_code, summary = stop_gateway(gateway)
    assert proc_code == 0 and summary["sessions"] == 0 and summary["cycles"] == 0

"""External ALTER through the real process: the four modes, timeout, late and bad replies.

Lockstep clock, real ptys, the shared codec on the host side. The program moves the tool
50 mm along WORLD X (MOVES b) with ``ALTON mode`` active; the host answers every request,
and the final LOCATION_REPORT must be the nominal end location b moved by the ALTER
offset the mode implies.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.alter_locations import LOCATIONS
from tests.test_emulator_process_startup import (
    B,
    Emulator,
    Host,
    run_session,
    write_program,
)
from valter import protocol
from valter.kinematics import Location

STEP = (0.1, -0.05, 0.08)  # mm per cycle, cumulative modes
OFFSET = (1.5, -1.0, 0.8)  # mm, non-cumulative modes (reached in one step, limit 2 mm)


def lockstep(program, *extra: str) -> Emulator:
    return Emulator(
        "--no-truth", "--clock", "lockstep", "--program", str(program), "--execute", "t",
        "--exit-when-done", *extra,
    )  # fmt: skip


def final_location(host: Host) -> np.ndarray:
    report = host.of(protocol.LocationReport)[-1]
    return np.array((report.x, report.y, report.z))


@pytest.mark.parametrize(
    ("mode", "cumulative", "world"),
    [(3, True, True), (1, True, False), (2, False, True), (0, False, False)],
)
def test_each_mode_moves_the_tool_by_the_expected_offset(tmp_path, mode, cumulative, world):
    data = STEP if cumulative else OFFSET
    emulator = lockstep(write_program(tmp_path, mode))
    try:
        host = Host(
            emulator.info["serial"], reply=lambda r: protocol.AlterData(r.cycle & 0xFF, *data)
        )
        assert run_session(emulator, host) == 0
    finally:
        emulator.stop()
    start = host.of(protocol.AlterStart)[0]
    assert int(start.mode) == mode and start.reply_lead == 1
    requests = host.of(protocol.CycleRequest)
    cycles = [r.cycle for r in requests]
    assert cycles == list(range(start.first_cycle, start.first_cycle + len(cycles)))
    assert not any(r.status & protocol.Status.REPLY_MISSED for r in requests)
    end = host.of(protocol.AlterEnd)[-1]
    assert end.reason is protocol.EndReason.PROGRAM and end.cycle == cycles[-1]
    # the reply to request k is applied in cycle k + 1; the last one falls after ALTOFF
    applied = len(requests) - 1
    d = np.array(data) * (applied if cumulative else 1)
    rotation = Location(*B).rotation()
    expected = np.array(B[:3]) + (d if world else rotation @ d)
    assert np.allclose(final_location(host), expected, atol=0.02), (final_location(host), expected)
    report = host.of(protocol.LocationReport)[-1]
    assert (report.o, report.a, report.t) == pytest.approx(B[3:], abs=0.01)
    assert emulator.named("program_end")[0]["reason"] == "completed"


def test_a_silent_host_stops_the_arm_with_reply_timeout(tmp_path):
    emulator = lockstep(write_program(tmp_path, 3), "--lockstep-grace", "0.05")
    try:
        host = Host(
            emulator.info["serial"],
            reply=lambda r: (
                protocol.AlterData(r.cycle & 0xFF)
                if r.cycle < host.of(protocol.AlterStart)[0].first_cycle + 4
                else None
            ),
        )
        assert run_session(emulator, host) == 1  # program error with --exit-when-done
    finally:
        emulator.stop()
    start = host.of(protocol.AlterStart)[0]
    f, tolerated = start.first_cycle, start.timeout_cycles
    requests = host.of(protocol.CycleRequest)
    # replies to f..f+3 applied in f+1..f+4; the next `tolerated` boundaries are tolerated
    # misses (CYC-5), the one after stops: ERROR at it, ALTER_END naming the last request
    stop = f + 5 + tolerated
    assert [r.cycle for r in requests] == list(range(f, stop))
    assert [bool(r.status & protocol.Status.REPLY_MISSED) for r in requests] == [False] * 5 + [
        True
    ] * tolerated
    tail = host.messages[-3:]
    assert isinstance(tail[0], protocol.Error) and tail[0].code is protocol.ErrorCode.REPLY_TIMEOUT
    assert tail[0].arg == tolerated + 1 and tail[0].cycle == stop  # MSG-12
    assert isinstance(tail[1], protocol.AlterEnd) and tail[1].reason is protocol.EndReason.ERROR
    assert tail[1].cycle == stop - 1
    assert isinstance(tail[2], protocol.LocationReport)
    error = emulator.named("error")[0]
    assert error["name"] == "REPLY_TIMEOUT" and "communication time-out" in error["message"]
    assert emulator.named("program_end")[0]["reason"] == "error"


def test_late_reply_is_discarded_and_a_future_echo_gets_bad_cycle(tmp_path):
    import time

    def reply(request: protocol.CycleRequest) -> protocol.AlterData:
        if request.cycle == 4:
            time.sleep(0.7)  # longer than the grace: cycle 5 runs without it
        if request.cycle == 8:
            host.send(protocol.AlterData((request.cycle + 9) & 0xFF, dx=1.0))  # never requested
        return protocol.AlterData(request.cycle & 0xFF)

    emulator = lockstep(write_program(tmp_path, 3), "--lockstep-grace", "0.5")
    try:
        host = Host(emulator.info["serial"], reply=reply)
        assert run_session(emulator, host) == 0
    finally:
        emulator.stop()
    assert (
        host.of(protocol.AlterStart)[0].first_cycle == 4
        and host.of(protocol.AlterStart)[0].reply_lead == 1
    )
    requests = {r.cycle: r for r in host.of(protocol.CycleRequest)}
    missed = {c for c, r in requests.items() if r.status & protocol.Status.REPLY_MISSED}
    # 5: the reply to 4 came after the grace. 6: the stale reply to 4 took the line first,
    # so the reply to 5 arrived too late (TIM-10: received bytes are paced). 9: the
    # never-requested reply took the line in front of the reply to 8.
    assert missed == {5, 6, 9}
    late = emulator.named("late_reply")
    assert [e["request"] for e in late] == [4, 5, 8]
    bad = [m for m in host.of(protocol.Error) if m.code is protocol.ErrorCode.BAD_CYCLE]
    assert [m.arg for m in bad] == [17]
    assert emulator.named("bad_cycle")[0]["echo"] == 17
    # ALTER went on to the end of the program
    assert host.of(protocol.AlterEnd)[-1].reason is protocol.EndReason.PROGRAM
    summary = emulator.named("summary")[0]
    assert summary["session"]["late"] == 3 and summary["session"]["bad_cycle"] == 1
    assert summary["session"]["misses"] == 3


def test_a_host_that_leaves_after_alter_end_does_not_stall_the_program(tmp_path):
    import time

    program = write_program(tmp_path, text=ALTER_THEN_MOVE)
    emulator = lockstep(program, "--lockstep-grace", "0.3")
    try:
        host = Host(emulator.info["serial"])
        host.run_until(lambda: len(host.of(protocol.CycleRequest)) >= 5)
        host.send(
            protocol.AlterEnd(
                host.of(protocol.CycleRequest)[-1].cycle, protocol.EndReason.HOST_REQUEST
            )
        )
        host.close()  # gone without acknowledging the controller's ALTER_END
        start = time.monotonic()
        while not emulator.named("program_end"):
            assert time.monotonic() - start < 5, emulator.events[-3:]
            time.sleep(0.05)
        # one grace period of waiting for the acknowledgement, then the program runs on
        assert emulator.named("program_end")[0]["reason"] == "completed"
        assert emulator.named("alter_end")[0]["reason"] == "HOST_REQUEST"
        assert emulator.named("program_end")[0]["cycle"] > 20
        # nobody acknowledges the last messages: after 5 s it exits with the program's code
        assert emulator.wait(15) == 0
        assert emulator.named("summary")[0]["flushed"] is False
        assert "did not flush" in emulator.proc.stderr.read()
    finally:
        emulator.stop()


ALTER_THEN_MOVE = (
    """\
.PROGRAM t()
    ALTON 3
    MOVES b
    ALTOFF
    SPEED 20 ALWAYS
    MOVES a
.END
"""
    + LOCATIONS
)


def test_an_arm_error_under_alter_sends_error_alter_end_and_report(tmp_path):
    emulator = lockstep(
        write_program(tmp_path, speed=5), "--step-limit-mm", "8", "--total-limit-mm", "655"
    )
    try:
        # 8 mm per cycle outwards along WORLD X: the tool leaves the PUMA's reach
        host = Host(
            emulator.info["serial"], reply=lambda r: protocol.AlterData(r.cycle & 0xFF, dx=8.0)
        )
        assert run_session(emulator, host) == 1
    finally:
        emulator.stop()
    tail = host.messages[-3:]
    code = protocol.ErrorCode
    arm_errors = {code.JOINT_LIMIT, code.JOINT_SPEED, code.OUT_OF_RANGE, code.SINGULARITY}
    assert isinstance(tail[0], protocol.Error) and tail[0].code in arm_errors
    assert isinstance(tail[1], protocol.AlterEnd) and tail[1].reason is protocol.EndReason.ERROR
    assert isinstance(tail[2], protocol.LocationReport)
    event = emulator.named("error")[0]
    assert event["code"] == int(tail[0].code) and event["arg"] == tail[0].arg
    assert event["message"].startswith("*")  # VAL-II style

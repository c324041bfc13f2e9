"""Fault injection in the real process: corrupted frames, port reopen, E-stop, mute, and
the determinism of lockstep runs (same inputs, same bytes)."""

from __future__ import annotations

import os

from tests.test_emulator_process_startup import (
    Emulator,
    Host,
    run_session,
    write_program,
)
from valter import protocol

SPEED = 20  # percent: a longer ALTER than the default speed's


def lockstep(program, *extra: str) -> Emulator:
    return Emulator(
        "--no-truth", "--clock", "lockstep", "--program", str(program), "--execute", "t",
        "--exit-when-done", *extra,
    )  # fmt: skip


def session_survives(emulator: Emulator) -> tuple[dict, Host, list[int]]:
    """Run the host's session to the end of the program under the emulator's faults and
    check that it survived them: every request arrived once, in order, and ALTER ended
    with the program. The emulator's summary, the host and the request cycles."""
    try:
        host = Host(emulator.info["serial"])
        assert run_session(emulator, host) == 0
    finally:
        emulator.stop()
    cycles = [r.cycle for r in host.of(protocol.CycleRequest)]
    assert cycles == list(range(cycles[0], cycles[0] + len(cycles)))
    assert host.of(protocol.AlterEnd)[-1].reason is protocol.EndReason.PROGRAM
    return emulator.named("summary")[0], host, cycles


def test_corrupted_frames_are_naked_and_retransmitted(tmp_path):
    program = write_program(tmp_path, speed=SPEED)
    emulator = lockstep(program, "--corrupt-rate", "0.15", "--fault-seed", "7")
    summary, host, cycles = session_survives(emulator)
    assert summary["faults"]["corrupted"] >= 5
    assert summary["link"]["naks_received"] >= 1 and summary["link"]["retransmitted"] >= 1
    assert host.link.counters.naks_sent >= 1
    assert len(cycles) > 20


def test_dropped_frames_are_recovered_by_rep(tmp_path):
    program = write_program(tmp_path, speed=SPEED)
    # a lost request costs up to five cycles of misses at 19200 baud until the REP timer
    # recovers it (spec TIM-9); a second loss during recovery costs more, so the tolerance
    # is raised
    emulator = lockstep(
        program,
        "--drop-rate",
        "0.05",
        "--fault-seed",
        "11",
        "--timeout-cycles",
        "30",
        "--lockstep-grace",
        "0.3",
    )
    summary, _, _ = session_survives(emulator)
    assert summary["faults"]["dropped"] >= 1
    assert summary["link"]["reps_sent"] >= 1 and summary["link"]["retransmitted"] >= 1


def test_reopened_port_moves_the_link_and_the_link_restarts(tmp_path):
    link = tmp_path / "ttyVAL"
    program = write_program(tmp_path, speed=SPEED)
    emulator = lockstep(program, "--pty-link", str(link), "--reopen-at", "12")
    try:
        first = os.path.realpath(link)
        host = Host(str(link), auto_reopen=True)
        assert run_session(emulator, host) == 0
    finally:
        emulator.stop()
    reopened = emulator.named("port_reopened")
    assert len(reopened) == 1 and reopened[0]["serial"] != first
    assert host.hangups >= 1 and host.link_ups == 2
    assert len(emulator.named("link_up")) == 2
    # ALTER was active across the reopen: the cycles waited for the host to come back,
    # its replies returned in time, and the session went on to the end of the program
    assert len(host.of(protocol.AlterStart)) == 1
    cycles = [r.cycle for r in host.of(protocol.CycleRequest)]
    assert min(cycles) < 12 < max(cycles)
    assert 12 not in cycles  # sent while the port was closed: lost
    assert host.of(protocol.AlterEnd)[-1].reason is protocol.EndReason.PROGRAM
    assert emulator.named("program_end")[0]["reason"] == "completed"


def test_estop_stops_the_arm_with_estop_and_ends_alter_as_abort(tmp_path):
    program = write_program(tmp_path, speed=SPEED)
    emulator = lockstep(program, "--estop-at", "20")
    try:
        host = Host(emulator.info["serial"])
        assert run_session(emulator, host) == 1
    finally:
        emulator.stop()
    tail = host.messages[-3:]
    assert (
        isinstance(tail[0], protocol.Error)
        and tail[0].code is protocol.ErrorCode.ESTOP
        and tail[0].cycle == 20
    )
    assert isinstance(tail[1], protocol.AlterEnd) and tail[1].reason is protocol.EndReason.ABORT
    assert isinstance(tail[2], protocol.LocationReport)
    assert max(r.cycle for r in host.of(protocol.CycleRequest)) == 19
    assert emulator.named("estop") and emulator.named("error")[0]["name"] == "ESTOP"
    assert emulator.named("program_end")[0]["reason"] == "error"


def test_mute_longer_than_the_timeout_stops_alter(tmp_path):
    program = write_program(tmp_path, speed=SPEED)
    emulator = lockstep(
        program, "--mute-at", "20", "--mute-cycles", "6", "--lockstep-grace", "0.2",
        "--timeout-cycles", "3",
    )  # fmt: skip
    try:
        host = Host(emulator.info["serial"])
        assert run_session(emulator, host) == 1
    finally:
        emulator.stop()
    # from cycle 20 nothing reached the line and no reply was heard: the fourth miss
    # stopped the arm at cycle 24; the link then recovered what the mute had swallowed
    error = emulator.named("error")[0]
    assert error["name"] == "REPLY_TIMEOUT" and error["cycle"] == 24
    assert [e["cycle"] for e in emulator.named("mute_start")] == [19]
    # the program stopped inside the mute; the mute ends with it and the link flushes
    assert [e["cycle"] for e in emulator.named("mute_end")] == [24]
    summary = emulator.named("summary")[0]
    assert summary["muted_bytes_discarded"] > 0 and summary["link"]["retransmitted"] >= 1
    assert [r.cycle for r in host.of(protocol.CycleRequest)][-1] == 23
    assert host.of(protocol.AlterEnd)[-1].reason is protocol.EndReason.ERROR


def run_recorded(tmp_path) -> bytes:
    program = write_program(tmp_path, speed=SPEED)
    emulator = lockstep(
        program, "--corrupt-rate", "0.05", "--duplicate-rate", "0.05", "--fault-seed", "3",
        "--lockstep-grace", "0.2", "--timeout-cycles", "30",
    )  # fmt: skip
    try:
        host = Host(emulator.info["serial"])
        # the host's REP timer runs on the wall clock: while the emulator waits out a grace
        # period, how many REPs (each answered by an ACK) it sends depends on the machine's
        # load, not on the inputs; the emulator's own REP (virtual time) recovers the losses
        host.link.rep_timeout = 60.0
        assert run_session(emulator, host) == 0
    finally:
        emulator.stop()
    assert host.of(protocol.CycleRequest)
    return bytes(host.received)


def _messages_in_order(stream: bytes) -> list[bytes]:
    """The application messages of ``stream``, each data message once: what the controller
    said, without the link's retransmissions (a NUM seen among the last 16, the window)."""
    from collections import deque

    from valter.protocol.ddcmp import DataFrame, Framer

    recent: deque[int] = deque(maxlen=16)
    out: list[bytes] = []
    for item in Framer().feed(stream):
        if isinstance(item, DataFrame) and item.num not in recent:
            recent.append(item.num)
            out.append(bytes(item.data))
    return out


def test_two_lockstep_runs_say_the_same(tmp_path):
    # the same messages in the same order; how often the link retransmits one may differ,
    # since a lockstep emulator idle past its grace moves its virtual time on (wall clock)
    first = run_recorded(tmp_path)
    second = run_recorded(tmp_path)
    assert len(first) > 700
    assert _messages_in_order(first) == _messages_in_order(second)


def test_delayed_frames_make_late_replies_and_the_session_survives(tmp_path):
    program = write_program(tmp_path, speed=SPEED)
    emulator = lockstep(
        program, "--delay-rate", "0.1", "--delay-ms", "40", "--fault-seed", "2",
        "--timeout-cycles", "8", "--lockstep-grace", "0.2",
    )  # fmt: skip
    summary, _, _ = session_survives(emulator)
    assert summary["faults"]["delayed"] >= 1
    # a held request is answered after its cycle: a miss and a late reply each time
    assert summary["session"]["misses"] >= 1 and summary["session"]["late"] >= 1

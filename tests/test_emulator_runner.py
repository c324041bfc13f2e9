"""The emulator runtime without its command line: built from EmulatorOptions, run in
this process; and the serial side's mute and fault accounting (docs/emulator.md)."""

from __future__ import annotations

import json
import os
import subprocess

import pytest

from emulator.faults import FaultSchedule, LineFaultRates, LineFaults
from emulator.options import EmulatorOptions
from emulator.ports import OutputLine
from emulator.serial_side import SerialSide
from emulator.setup import SetupError, build

PROGRAM = """\
.PROGRAM t()
    MOVE b
    TYPE "done"
.END
.LOCATIONS
b 616.30 -150.05 657.45 90 0 0
.END
"""


def test_options_built_directly_run_a_program_to_its_end_in_lockstep(tmp_path, capsys):
    """No host ever connects; EXECUTE is typed on the terminal. In lockstep the program
    then runs at once, and with exit_when_done the runner returns 0 once it has completed
    (docs/emulator.md)."""
    program = tmp_path / "t.v2"
    program.write_text(PROGRAM)
    options = EmulatorOptions(
        clock="lockstep",
        no_truth=True,
        program=str(program),
        exit_when_done=True,
        json_events=True,
        lockstep_grace=0.05,
    )
    emulator = build(options)
    terminal = os.open(emulator.terminal.port.path, os.O_RDWR | os.O_NOCTTY)
    try:
        os.write(terminal, b"EXECUTE t\r")
        assert emulator.run() == 0
    finally:
        os.close(terminal)
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert lines[0]["clock"] == "lockstep" and lines[0]["serial"].startswith("/dev/pts/")
    names = [e.get("event") for e in lines[1:]]
    assert "program_start" in names and names[-1] == "summary"
    end = next(e for e in lines if e.get("event") == "program_end")
    assert end["reason"] == "completed"
    assert lines[-1]["cycle"] >= end["cycle"] > 0


def test_bad_options_are_a_setup_error_with_exit_code_2(tmp_path):
    with pytest.raises(SetupError) as bad:
        build(EmulatorOptions(no_truth=True, drop_rate=float("nan")))
    assert bad.value.exit_code == 2 and "'drop' is nan" in str(bad.value)
    with pytest.raises(SetupError) as missing:
        build(EmulatorOptions(no_truth=True, program=str(tmp_path / "none.v2")))
    assert missing.value.exit_code == 2 and "none.v2" in str(missing.value)


class FakePort:
    """A port that records what it is given and returns queued input."""

    path = "fake"

    def __init__(self) -> None:
        self.written = bytearray()
        self.incoming: list[bytes] = []

    def fileno(self) -> None:
        return None

    def read(self) -> bytes:
        return self.incoming.pop(0) if self.incoming else b""

    def write(self, data: bytes) -> int:
        self.written += data
        return len(data)


def test_a_mute_sends_nothing_takes_nothing_and_counts_both():
    port, events = FakePort(), []
    side = SerialSide(
        port,  # type: ignore[arg-type]
        OutputLine(19200, paced=False),
        LineFaults(LineFaultRates(), seed=0),
        FaultSchedule(mute_at=5, mute_cycles=2),
        events.append,
    )
    side.update_mute(4, standing_still=False)
    side.send(b"abc", 0.0)
    assert bytes(port.written) == b"abc" and not side.muted
    side.update_mute(5, standing_still=False)
    port.incoming.append(b"xy")
    assert side.read() == b""
    side.send(b"def", 0.1)
    assert bytes(port.written) == b"abc" and side.discarded == 5
    side.update_mute(7, standing_still=False)
    assert events == ["mute_start", "mute_end"]
    assert side.summary()["muted_bytes_discarded"] == 5
    assert side.summary()["line"]["written"] == 3


def test_stdout_lost_mid_run_stops_the_arm_as_a_signal_would(tmp_path):
    """The reader of --json-events goes away during ALTER; the next event cannot be
    written: the emulator ends ALTER with ABORT on the wire, says why and exits 1."""
    from tests.test_emulator_process_startup import EMULATOR, Host, write_program
    from valter.protocol import AlterData, AlterEnd, AlterStart, CycleRequest, EndReason

    read_end, write_end = os.pipe()
    proc = subprocess.Popen(
        [
            *EMULATOR,
            "--pty",
            "--no-truth",
            "--clock",
            "lockstep",
            "--json-events",
            "--program",
            str(write_program(tmp_path, 3)),
            "--execute",
            "t",
        ],
        stdout=write_end,
        stderr=subprocess.PIPE,
        text=True,
    )
    os.close(write_end)
    try:
        with os.fdopen(read_end) as events:
            serial = json.loads(events.readline())["serial"]

            def reply(request: CycleRequest) -> AlterData:
                if request.cycle == 8:  # a reply never asked for: a bad_cycle event
                    host.send(AlterData((request.cycle + 9) & 0xFF))
                return AlterData(request.cycle & 0xFF)

            host = Host(serial, reply=reply)
            host.run_until(lambda: host.of(AlterStart))
        # the reader has gone: the bad_cycle event at request 8 cannot be written
        host.run_until(lambda: host.of(AlterEnd) or proc.poll() is not None)
        host.run_until(lambda: proc.poll() is not None)
        host.close()
        assert proc.wait(10) == 1
        assert host.of(AlterEnd)[0].reason is EndReason.ABORT
        stderr = proc.stderr.read()
        assert "cannot write to stdout" in stderr and "Traceback" not in stderr
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()

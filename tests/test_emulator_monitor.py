"""The VAL-II terminal monitor: LOAD, EXECUTE, ABORT, WHERE, STATUS, SPEED and bad commands."""

from __future__ import annotations

import pytest

from emulator.controller import AlterEnded, Controller, ControllerError, ProgramEnded, Typed
from emulator.monitor import Monitor, format_event
from valter.kinematics import Puma560
from valter.protocol.messages import EndReason, ErrorCode

PROGRAM = """
.PROGRAM go()
    SPEED 50 ALWAYS
    MOVE a
    ALTON INTERNAL 3
    DELAY 5
.END
.LOCATIONS
a 550 -150 500 90 0 0
.END
"""


@pytest.fixture
def monitor(tmp_path):
    (tmp_path / "go.v2").write_text(PROGRAM)
    (tmp_path / "bad.v2").write_text(".PROGRAM bad()\n  MOVEZ a\n.END\n")
    controller = Controller(Puma560())
    return Monitor(controller, read_file=lambda name: (tmp_path / name).read_text())


def test_load_execute_status_abort(monitor):
    assert monitor.handle("LOAD go.v2") == ".PROGRAM GO()\n.LOCATIONS (1)"
    assert monitor.handle("ex go") == ""
    monitor.controller.step()
    assert monitor.handle("STATUS").startswith("Program: GO, line 4   State: running")
    for _ in range(10):
        monitor.controller.step()
    status = monitor.handle("STATUS").splitlines()
    assert status[0] == "Program: GO, line 6   State: running"  # waiting in DELAY
    assert status[1] == "Monitor speed: 100   Program speed: 50"
    assert status[2] == "ALTER: internal, mode 3 (cumulative, WORLD)"
    assert status[3] == "Cycle: 11   Time: 0.308 s"
    assert status[4] == "Programs loaded: GO"
    assert monitor.handle("EXECUTE go") == "*Program already running*: GO"
    assert monitor.handle("abort") == "Program GO aborted"
    assert monitor.handle("ABORT") == "*No program running*"
    assert "State: idle" in monitor.handle("status")


def test_where_prints_location_and_joints_in_columns(monitor):
    lines = monitor.handle("WHERE").splitlines()
    assert lines[0].split() == ["X", "Y", "Z", "O", "A", "T"]
    assert lines[1].split() == ["596.30", "-150.05", "657.45", "90.00", "0.00", "0.00"]
    assert lines[2].split() == ["J1", "J2", "J3", "J4", "J5", "J6"]
    assert lines[3].split() == ["0.00", "45.00", "-180.00", "0.00", "45.00", "0.00"]
    assert lines[4].strip() == "RIGHTY ABOVE NOFLIP"
    assert all(len(line) == 60 for line in lines[:4])  # six 10-character columns


def test_speed_command(monitor):
    assert monitor.handle("SPEED") == "Monitor speed: 100"
    assert monitor.handle("SPEED 25") == ""
    assert monitor.controller.monitor_speed == 25.0
    assert (
        monitor.handle("sp 0")
        == "*Invalid argument* monitor speed 0.0 out of range (0, 100] percent"
    )
    assert (
        monitor.handle("SPEED fast") == "*Invalid argument* fast: SPEED needs a number in (0, 100]"
    )


@pytest.mark.parametrize(
    ("line", "output"),
    [
        ("", ""),
        ("HELLO", "*Unknown command* HELLO (commands: LOAD, EXECUTE, ABORT, WHERE, STATUS, SPEED)"),
        ("LOAD", "*Missing argument*: LOAD needs a file name"),
        ("EXECUTE", "*Missing argument*: EXECUTE needs one program name"),
        ("EXECUTE a b", "*Missing argument*: EXECUTE needs one program name"),
        ("EXECUTE nope", "*Undefined program* nope (programs: none loaded)"),
        ("WHERE now", "*Invalid argument*: WHERE takes no arguments"),
        ("STATUS x", "*Invalid argument*: STATUS takes no arguments"),
        ("ABORT x", "*Invalid argument*: ABORT takes no arguments"),
    ],
)
def test_bad_commands(monitor, line, output):
    assert monitor.handle(line) == output


def test_load_errors(monitor):
    assert monitor.handle("LOAD missing.v2").startswith("*File not found* missing.v2: ")
    assert monitor.handle("LOAD bad.v2") == (
        "*Invalid program* bad.v2, line 2: unknown statement MOVEZ (supported: MOVE, MOVES, "
        "APPRO, APPROS, DEPART, DEPARTS, SPEED, BREAK, DELAY, TOOL, TYPE, FOR, END, ALTON, "
        "ALTOUT, ALTOFF, RIGHTY, LEFTY, ABOVE, BELOW, FLIP, NOFLIP, name = expression): "
        "'MOVEZ a'"
    )


def test_event_lines():
    assert format_event(Typed("hello")) == "hello"
    assert format_event(ProgramEnded("GO", "completed")) == "Program GO completed"
    error = ControllerError(ErrorCode.JOINT_LIMIT, "*Joint 5 at limit*: ...", 5)
    assert format_event(error) == "*Joint 5 at limit*: ..."
    assert format_event(AlterEnded(EndReason.HOST_REQUEST, 3)) == "ALTER off: host request"


def test_load_of_an_endless_device_is_refused_after_a_bounded_read():
    """LOAD /dev/zero from the terminal (default file reader) is one VAL-II style error
    naming the limit, not a read that stalls the controller until memory runs out."""
    monitor = Monitor(Controller(Puma560()))
    assert monitor.handle("LOAD /dev/zero") == (
        "*File not found* /dev/zero: larger than 4194304 bytes"
    )

"""valter.argv in every process's CLI: vectors with a negative first component as option
values; a bad value refused in one line (OneLineParser)."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from valter.argv import join_negative_vectors


def test_only_comma_vectors_after_options_are_joined() -> None:
    argv = ["--tool", "-10,0,120,0,-90,0", "--speed", "-5", "-v", "-1,2", "--x=-1,2"]
    assert join_negative_vectors(argv) == [
        "--tool=-10,0,120,0,-90,0", "--speed", "-5", "-v", "-1,2", "--x=-1,2",
    ]  # fmt: skip


def test_kin_takes_a_tool_with_a_negative_first_component() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "valter.cli", "kin", "fk", "0", "45", "-180", "0", "45", "0",
         "--tool", "-10,0,100,0,0,0", "--json"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr


def test_shared_flags_have_one_spelling_in_every_process() -> None:
    # issue 10: the emulator spelled them --zenoh-listen/--zenoh-connect
    from emulator.cli import build_parser as emulator_parser
    from gateway.cli import build_parser as gateway_parser
    from valter.sensors.ultrasound import UltrasoundProbe

    parsers = [
        (["--pty"], emulator_parser()),
        (["--port", "p"], gateway_parser()),
        ([], UltrasoundProbe.build_parser()),
    ]
    for first, parser in parsers:
        flags = {f for action in parser._actions for f in action.option_strings}
        assert {"--connect", "--listen", "--zenoh-config", "--robot"} <= flags, parser.prog
        assert not {"--zenoh-listen", "--zenoh-connect"} & flags, parser.prog
        argv = [*first, "--listen", "tcp/127.0.0.1:1", "--connect", "tcp/127.0.0.1:2"]
        args = parser.parse_args(argv)
        assert list(args.listen) == ["tcp/127.0.0.1:1"] and list(args.connect) == [
            "tcp/127.0.0.1:2"
        ]


@pytest.mark.parametrize(
    ("module", "argv", "line"),
    [
        ("valter.cli", ["bogus"], "valter: error: argument COMMAND: invalid choice: 'bogus' ("),
        ("valter.cli", ["keys", "init"], "valter keys init: error: the following arguments"),
        (
            "valter.cli",
            ["plan", "cylinder", "--radius", "x"],
            "valter plan cylinder: error: argument --radius: invalid float value: 'x'; "
            "allowed: a number",
        ),
        (
            "emulator.cli",
            ["--pty", "--timeout-cycles", "three"],
            "valter-emulator: error: argument --timeout-cycles: ",
        ),
        (
            "valter.sensors.ultrasound",
            ["--rate", "nan"],
            "valter-sensor-ultrasound: error: --rate nan; allowed: ",
        ),
        (
            "gateway.cli",
            ["--baud", "7"],
            "valter-gateway: error: argument --baud: '7'; allowed: integer in [1200, 4000000]",
        ),
    ],
)
def test_a_bad_value_is_one_line_without_the_usage_block(module, argv, line, capsys):
    """Every process and ``valter`` sub-command refuses a bad value with the one line
    naming it and what is allowed, exit 2: not argparse's usage block (every option of
    the command) before it, in which the line got lost."""
    with pytest.raises(SystemExit) as stop:
        importlib.import_module(module).main(argv)
    out, err = capsys.readouterr()
    assert stop.value.code == 2
    assert out == "" and err.count("\n") == 1 and err.startswith(line), err

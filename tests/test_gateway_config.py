"""Gateway configuration: TOML and flags, strict validation, exit code 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gateway.cli import build_parser
from gateway.config import (
    ConfigError,
    build_config,
    config_from_args,
    option_names,
)
from valter.argv import join_negative_vectors


def _cli(*argv: str) -> subprocess.CompletedProcess:
    """``valter-gateway ARGV`` to its end (the bad-input cases exit at once)."""
    return subprocess.run(
        [sys.executable, "-m", "gateway.cli", *argv], capture_output=True, text=True, timeout=60
    )


def test_defaults_are_valid_and_complete():
    cfg = build_config({})
    assert set(cfg.to_dict()) == set(option_names())
    assert cfg.gain * 0.028 / (1 + cfg.gain * 0.014) < 0.5  # K' T: stable with a cycle of delay


@pytest.mark.parametrize(
    ("values", "words"),
    [
        ({"gian": 3.0}, ["unknown key 'gian'", "allowed keys"]),
        ({"gain": 99}, ["gain = 99", "[0.01, 30]"]),
        ({"clock": "fast"}, ["clock = 'fast'", "one of 'wall', 'lockstep'"]),
        ({"beam_tool": [1, 1, 0]}, ["beam_tool", "one +-1 and two 0"]),
        ({"sources": ["bad key!"]}, ["sources", "KIND/ID"]),
        ({"standoff_mm": 500}, ["standoff_mm = 500", "within"]),
        ({"baud": True}, ["baud = True"]),
        ({"realtime_priority": 99}, ["realtime_priority = 99", "[0, 98]"]),
        ({"cpus": [0, -1]}, ["cpus = [0, -1]", "CPU numbers, each integer in [0, 4095]"]),
        ({"stall_threshold_ms": 1.0}, ["stall_threshold_ms = 1.0", "[1.5, 1000]"]),
        ({"workpiece": "[" * 50_000}, ["workpiece = '[[", "nested too deeply"]),  # was a traceback
    ],
)
def test_bad_values_name_key_value_and_allowed(values, words):
    with pytest.raises(ConfigError) as err:
        build_config(values, "test.toml")
    for w in words:
        assert w in str(err.value)


def test_cpus_from_a_list_or_the_command_line():
    assert build_config({"cpus": [3, 1, 1]}).cpus == (1, 3)
    assert build_config({"cpus": "2,0"}).cpus == (0, 2)
    assert build_config({}).cpus == ()


def test_negative_beam_axis_as_a_separate_argument():
    argv = join_negative_vectors(["--port", "p", "--beam-tool", "-1,0,0", "--gain", "4"])
    cfg = config_from_args(build_parser().parse_args(argv))
    assert cfg.beam_tool == (-1.0, 0.0, 0.0) and cfg.gain == 4.0


def test_toml_file_and_flags_override(tmp_path):
    path = tmp_path / "gateway.toml"
    path.write_text('port = "/dev/ttyUSB0"\ngain = 5.0\nclock = "lockstep"\nsources = ["a/b"]\n')
    args = build_parser().parse_args(["--config", str(path), "--gain", "4"])
    cfg = config_from_args(args)
    assert (cfg.port, cfg.gain, cfg.clock, cfg.sources) == (
        "/dev/ttyUSB0",
        4.0,
        "lockstep",
        ("a/b",),
    )


def test_cli_refuses_bad_config_with_exit_2(tmp_path):
    path = tmp_path / "gateway.toml"
    path.write_text("max_age_ms = -1\n")
    run = _cli("--config", str(path), "--port", "/dev/null")
    assert run.returncode == 2
    assert "max_age_ms = -1" in run.stderr and "allowed" in run.stderr
    missing = _cli()
    assert missing.returncode == 2 and "no port" in missing.stderr
    # docs/gateway.md's table: `port` is required, empty (not given) is refused at start
    # (outsider5 finding 10: it said "or empty for none"); the way without a controller
    empty = _cli("--port", "")
    assert empty.returncode == 2 and "no port" in empty.stderr and "pty://LINK" in empty.stderr
    row = next(ln for ln in DOC.read_text().splitlines() if ln.startswith("| `port` `--port`"))
    assert "required" in row and "empty for none" not in row


def test_unwritable_recording_is_a_runtime_failure_exit_1(tmp_path):
    """A recording that fails when written (a full disk) is a runtime failure, one line;
    one whose folder does not exist is a bad path, refused at start like a missing
    --config (tests/test_cli_bad_input.py)."""
    from valter.bus import free_port

    run = subprocess.run(
        [
            sys.executable, "-m", "gateway.cli", "--port", "/dev/null",
            "--record", "/dev/full", "--listen", f"tcp/127.0.0.1:{free_port()}",
        ],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 1 and "--record /dev/full: No space left on device" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr


def test_refused_scheduling_is_a_runtime_failure_exit_1():
    from valter.bus import free_port

    run = subprocess.run(
        [
            sys.executable, "-m", "gateway.cli", "--port", "/dev/null", "--cpus", "4095",
            "--listen", f"tcp/127.0.0.1:{free_port()}",
        ],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 1 and "CPU 4095 is not available" in run.stderr


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"gain = 5.0\nrobot = '\xff\xfe'\n", "not UTF-8"),
        (b"a = " + b"[" * 50_000 + b"]" * 50_000 + b"\n", "nested too deeply"),
        (b"b = " + b"{c = " * 50_000 + b"1" + b"}" * 50_000 + b"\n", "nested too deeply"),
        (b"gain = \n", "not valid TOML"),
    ],
)
def test_unreadable_toml_is_one_line_and_exit_2(tmp_path, content, words):
    # issue 11 defect 9: a non-UTF-8 or 50k-deep TOML gave a traceback and exit 1
    path = tmp_path / "gateway.toml"
    path.write_bytes(content)
    run = _cli("--config", str(path), "--port", "/dev/null")
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    assert str(path) in run.stderr and words in run.stderr


def test_flags_are_checked_by_the_option_kinds_with_exit_2():
    for bad in (["--gain", "nan"], ["--max-age-ms", "inf"], ["--baud", "1e308"]):
        run = _cli("--port", "/dev/null", *bad)
        assert run.returncode == 2, bad
        assert "Traceback" not in run.stderr and bad[0] in run.stderr and "allowed" in run.stderr


DOC = Path(__file__).resolve().parent.parent / "docs" / "gateway.md"


def test_docs_list_every_option_as_declared():
    from gateway.config import options_markdown

    text = DOC.read_text()
    table = text.split("<!-- options: begin -->\n", 1)[1].split("<!-- options: end -->", 1)[0]
    assert table == options_markdown(), "regenerate with gateway.config.options_markdown()"


def test_the_docs_example_file_is_a_valid_config():
    import tomllib

    example = DOC.read_text().split("## Configuration", 1)[1].split("```toml\n", 1)[1]
    cfg = build_config(tomllib.loads(example.split("```", 1)[0]), "docs/gateway.md")
    assert (cfg.port, cfg.realtime_priority, cfg.cpus) == ("/dev/ttyUSB0", 50, (1,))


@pytest.mark.parametrize(("path", "words"), [("/dev/zero", "larger than"), (".", "cannot read")])
def test_endless_or_directory_config_is_one_line_and_exit_2(path, words):
    run = _cli("--config", path, "--port", "/dev/null")
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and words in run.stderr

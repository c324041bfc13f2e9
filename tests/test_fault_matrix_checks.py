"""The fault matrix's recording check (bench/fault_checks.py), on recordings written by
valter's own Recorder and left as a SIGKILL leaves them (flushed, never closed): a killed
gateway's recording may lose its last second (docs/reliability.md, issue 14), so it must
hold the cycles answered before that, and an empty one is complete only if the kill came
within its first second. A restarted gateway must also bring the controller's link up
again."""

from __future__ import annotations

from pathlib import Path

from bench.fault_checks import gateway_relinked, recording_problem
from bench.loop_run import LoopRun
from valter.recording import Recorder

CYCLE_SCHEMA = {"type": "object", "properties": {"cycle": {"type": "integer"}}}


def recorder(path: Path, cycles: int) -> Recorder:
    """An open Recorder of ``cycles`` /gateway/cycle messages, flushed: the file as a
    gateway SIGKILLed now leaves it. The caller closes it."""
    rec = Recorder(path, background_flush=False)
    rec.register("/gateway/cycle", CYCLE_SCHEMA)
    for cycle in range(cycles):
        rec.write("/gateway/cycle", {"cycle": cycle})
    rec.flush()
    return rec


def test_a_killed_gateways_recording_must_hold_all_but_its_last_second(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    rec = recorder(path, 40)
    try:
        assert recording_problem(path, must_hold=40) is None
        problem = recording_problem(path, must_hold=41)
        assert problem is not None and "40 cycles of the 41" in problem
    finally:
        rec.close()


def test_an_empty_recording_is_complete_only_for_a_kill_in_its_first_second(
    tmp_path: Path,
) -> None:
    path = tmp_path / "early.mcap"
    rec = recorder(path, 0)
    try:
        # killed before its first chunk was due: nothing answered a second before the kill
        assert recording_problem(path, must_hold=0) is None
        # a gateway that was not killed has no excuse for an empty recording
        problem = recording_problem(path, must_hold=None)
        assert problem is not None and "no message" in problem
    finally:
        rec.close()


def test_a_missing_or_unreadable_recording_is_named(tmp_path: Path) -> None:
    missing = recording_problem(tmp_path / "absent.mcap", must_hold=0)
    assert missing is not None and "absent.mcap missing" in missing
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + b"\xff" * 64)
    problem = recording_problem(garbage, must_hold=0)
    assert problem is not None and "not readable by the plain mcap reader" in problem


def _run(*events: str) -> LoopRun:
    return LoopRun(None, [{"event": e} for e in events], None, Path("r.mcap"), [], {}, {}, {})


def test_a_restarted_gateway_counts_only_once_the_controller_saw_it_start_the_link() -> None:
    # the first gateway's link, its SIGKILL, the controller's time-out: no new link
    assert gateway_relinked(_run("link_up", "alter_start", "error")) != []
    assert gateway_relinked(_run("link_up", "error", "link_restarted")) == []
    assert gateway_relinked(_run("link_up", "error", "link_up")) == []

"""End to end with the real processes: ``valter-emulator`` on a pty in lockstep, the
``valter-sensor-ultrasound`` plugin and ``valter-gateway``, over loopback Zenoh.

The true cylinder is 3 mm off its model along WORLD X and tilted 1 degree about WORLD Y;
the scan is one ring of the seed's alternating circles with external ALTER.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.gateway_process_rig import replay
from valter.bus import free_port
from valter.paths import Cylinder, circles_program
from valter.recording import read_recording

BIN = Path(sys.executable).parent
CYLINDER = Cylinder()
WORKPIECE = json.dumps(
    {
        "type": "cylinder",
        "base_mm": list(CYLINDER.base),
        "axis": [0.0, 0.0, 1.0],
        "radius_mm": CYLINDER.radius,
        "height_mm": CYLINDER.height,
    }
)


@dataclass
class Run:
    summary: dict
    recording: Path
    emulator_events: list[dict]


def _endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def scan(
    tmp: Path,
    mode: int,
    *gateway_args: str,
    emulator_args: tuple[str, ...] = (),
    points: int = 24,
    speed: float = 20.0,
    name: str = "run",
    sessions: int = 1,
) -> Run:
    """One lockstep scan with ALTER ``mode``; every process is stopped at the end."""
    program = circles_program(CYLINDER, rings=1, points_per_circle=points, alter_mode=mode,
                              speed=speed)  # fmt: skip
    program_file = tmp / f"{name}.v2"
    program_file.write_text(program.text)
    record = tmp / f"{name}.mcap"
    p_emu, p_probe = free_port(), free_port()
    tool = ",".join(f"{v:g}" for v in program.tool.as_tuple())
    procs: list[subprocess.Popen] = []
    try:
        emulator = subprocess.Popen(
            [
                str(BIN / "valter-emulator"), "--pty", "--pty-link", str(tmp / f"{name}.pty"),
                "--clock", "lockstep",
                "--program", str(program_file), "--execute", program.name, f"--tool={tool}",
                "--no-wrist-limits", "--robot", "puma", "--exit-when-done", "--json-events",
                "--listen", _endpoint(p_emu), *emulator_args,
            ],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        procs.append(emulator)
        ports = json.loads(emulator.stdout.readline())
        port = ports["link"] or ports["serial"]
        probe = subprocess.Popen(
            [
                str(BIN / "valter-sensor-ultrasound"), "--robot", "puma",
                "--connect", _endpoint(p_emu), "--listen", _endpoint(p_probe),
                "--workpiece", WORKPIECE, "--offset", "3,0,0", "--tilt", "0,1",
                "--beam-dir=-1,0,0",
            ],
            stdout=subprocess.DEVNULL,
        )  # fmt: skip
        procs.append(probe)
        gateway = subprocess.Popen(
            [
                sys.executable, "-m", "gateway.cli", "--port", port,
                "--clock", "lockstep", "--connect", _endpoint(p_emu),
                "--connect", _endpoint(p_probe), "--record", str(record), "--json-summary",
                "--sessions", str(sessions), *gateway_args,
            ],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        procs.append(gateway)
        out, _ = gateway.communicate(timeout=150)
        assert gateway.returncode == 0, out
        events = [json.loads(line) for line in emulator.stdout.read().splitlines() if line]
        emulator.wait(timeout=30)
        lines = [line for line in out.splitlines() if line.startswith("{")]
        return Run(json.loads(lines[-1]), record, events)
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The scan in the four ALTER modes and once without corrections (about 3 s each)."""
    tmp = tmp_path_factory.mktemp("scans")
    out = {mode: scan(tmp, mode, points=36, name=f"mode{mode}") for mode in (0, 1, 2, 3)}
    out["uncorrected"] = scan(tmp, 3, "--no-correct", points=36, name="uncorrected")
    return out


def _errors(run: Run) -> dict[int, float]:
    rec = read_recording(run.recording, topics=["/gateway/correction"])
    return {
        m.data["cycle"]: m.data["standoff_error_mm"]
        for m in rec.messages
        if m.data["standoff_error_mm"] is not None
    }


def test_corrections_hold_the_standoff_the_uncorrected_scan_follows_the_misplacement(runs):
    with_alter, without = runs[3].summary, runs["uncorrected"].summary
    print(
        f"\nstandoff error after the first second: with ALTER RMS "
        f"{with_alter['standoff_rms_mm_settled']} mm (max {with_alter['standoff_max_mm_settled']}),"
        f" without RMS {without['standoff_rms_mm_settled']} mm "
        f"(max {without['standoff_max_mm_settled']})"
    )
    assert with_alter["cycles"] > 300 and with_alter["misses"] == 0
    assert with_alter["standoff_rms_mm_settled"] < 0.2
    # without corrections the error is the 3 mm misplacement seen around the ring
    assert without["standoff_rms_mm_settled"] > 2.0 and without["standoff_max_mm_settled"] > 2.8


def test_the_four_alter_modes_give_the_same_motion(runs):
    reference = _errors(runs[3])
    for mode in (0, 1, 2):
        errors = _errors(runs[mode])
        common = sorted(set(errors) & set(reference))
        assert len(common) > 300
        # after the first second: the transients differ where per-axis step caps bind in
        # different frames (WORLD or TOOL axes)
        settled = [c for c in common if c - common[0] > 36]
        worst = max(abs(errors[c] - reference[c]) for c in settled)
        print(f"\nmode {mode}: largest standoff difference from mode 3: {worst:.3f} mm")
        assert worst < 0.1, (mode, worst)
        assert runs[mode].summary["standoff_rms_mm_settled"] < 0.2


def test_replay_reproduces_the_emulator_run(runs):
    result = replay(runs[0].recording, "--json-summary")
    data = json.loads(result.stdout)
    assert result.returncode == 0 and data["reproduced"] and data["replies"] > 300


def test_link_recovers_from_corruption_and_a_port_reopen(tmp_path):
    link = tmp_path / "serial-link"
    run = scan(
        tmp_path, 3, sessions=1,
        emulator_args=("--fault-seed", "3", "--corrupt-rate", "0.01", "--reopen-at", "150",
                       "--pty-link", str(link)),
        points=36, name="faults",
    )  # fmt: skip
    rec = read_recording(run.recording, topics=["/gateway/event"])
    kinds = [m.data["kind"] for m in rec.messages]
    assert "link_rejected" in kinds  # corrupted frames NAKed and recovered
    assert kinds.count("port") >= 2  # lost and reopened
    assert run.summary["cycles"] > 100

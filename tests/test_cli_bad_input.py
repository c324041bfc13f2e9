"""Every command, fed bad input as a careless or hostile user would: one line, the
documented exit code, never a traceback (issue 11, "bad input everywhere").

Written from the commands' documented exit codes (``--help`` epilogs, docs/): 0 ok,
1 a runtime problem (including output that cannot be written), 2 bad usage. Each row is
one command line with what its stdout is connected to: a pipe, /dev/null, /dev/full, a
pipe whose reader has gone, or no descriptor at all.
"""

from __future__ import annotations

import importlib
import json
import os
import random
import resource
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

PY = sys.executable
EMULATOR = [PY, "-m", "emulator.cli"]
VALTER = [PY, "-m", "valter.cli"]
GATEWAY = [PY, "-m", "gateway.cli"]
ULTRASOUND = [PY, "-m", "valter.sensors.ultrasound"]
EMU = [*EMULATOR, "--pty", "--no-truth"]
REPO = Path(__file__).resolve().parent.parent
#: the modules whose ``main(argv)`` a row may call in this process (the gateway's sets
#: up logging and the allocator, so it runs as a child)
IN_PROCESS = ("valter.cli", "emulator.cli", "valter.sensors.ultrasound")


@dataclass(frozen=True)
class Row:
    """``argv`` ({tmp} is the test's scratch folder) must exit ``code``; ``stdout``:
    pipe, null, full (/dev/full), gone (a pipe with no reader) or closed (no fd 1)."""

    argv: tuple[str, ...]
    code: int
    stdout: str = "pipe"

    @property
    def in_process(self) -> bool:
        """Run by calling the command's ``main`` here (cheap: no interpreter start-up):
        a row whose stdout is a pipe, of a command that is refused before it starts any
        work, and that reads no endless device (a regression would then hang the test
        run instead of timing out one child)."""
        return (
            self.stdout == "pipe"
            and self.argv[2] in IN_PROCESS
            and not any(a.startswith("/dev/") for a in self.argv)
        )

    @property
    def id(self) -> str:
        words = [Path(a).name if a.startswith("{tmp}") else a for a in self.argv[2:]]
        return f"{' '.join(words)} >{self.stdout}"[:90]


def rows() -> list[Row]:
    t = "{tmp}"
    conf = (*VALTER, "conformance", "--role", "host")
    table = [
        # valter-emulator (issue 11 items 4 and 9)
        Row((*EMU, "--drop-rate", "nan"), 2),
        Row((*EMU, "--delay-ms", "nan"), 2),
        Row((*EMU, "--lockstep-grace", "1e308"), 2),
        Row((*EMU, "--lockstep-grace", "nan"), 2),
        Row((*EMU, "--speed", "inf"), 2),
        Row((*EMU, "--timeout-cycles", "-1"), 2),
        Row((*EMU, "--timeout-cycles", "three"), 2),
        Row((*EMU, "--mute-at", "1" + "0" * 30), 2),
        Row((*EMU, "--tool", "1,2,nan,0,0,0"), 2),
        Row((*EMU, "--cpus", "-1"), 2),
        Row((*EMU, "--program", f"{t}/missing.v2"), 2),
        Row((*EMU, "--program", t), 2),
        Row((*EMU, "--program", f"{t}/garbage.bin"), 2),
        Row((*EMU, "--pty-link", f"{t}/precious.txt"), 2),
        Row((*EMU, "--pty-link", f"{t}/to-passwd"), 2),
        Row((*EMU, "--pty-link", f"{t}/nodir/ttyVAL"), 2),  # not "[Errno 2] ... .tmp"
        Row((*EMU, "--program", "/dev/zero"), 2),  # bounded, not read until MemoryError
        Row((*EMU, "--program", "/dev/urandom"), 2),
        Row((*EMU, "--clock", "lockstep"), 1, "closed"),
        Row((*EMU, "--clock", "lockstep", "--json-events"), 1, "full"),
        Row((*EMU, "--clock", "lockstep", "--json-events"), 1, "gone"),
        # valter decode
        Row((*VALTER, "decode", "--max-data", "nan", f"{t}/garbage.bin"), 2),
        Row((*VALTER, "decode", "--max-bytes", "-5", f"{t}/garbage.bin"), 2),
        Row((*VALTER, "decode", f"{t}/missing.bin"), 2),
        Row((*VALTER, "decode", t), 2),
        Row((*VALTER, "decode", f"{t}/garbage.bin"), 1),  # invalid frames, as JSON on stdout
        Row((*VALTER, "decode", "--hex", "zz"), 2),
        Row((*VALTER, "decode", "/dev/zero", "--max-bytes", "200000"), 1, "null"),
        Row((*VALTER, "decode", f"{t}/garbage.bin"), 1, "closed"),
        Row((*VALTER, "decode", f"{t}/garbage.bin"), 1, "full"),
        Row((*VALTER, "decode", f"{t}/garbage.bin"), 1, "gone"),
        # valter report
        Row((*VALTER, "report", f"{t}/missing.mcap"), 2),
        Row((*VALTER, "report", t), 2),
        Row((*VALTER, "report", f"{t}/garbage.bin"), 2),
        Row((*VALTER, "report", f"{t}/flipped.mcap"), 1),
        Row((*VALTER, "report", f"{t}/run.mcap"), 1, "closed"),
        Row((*VALTER, "report", f"{t}/run.mcap", "--json"), 1, "full"),
        # valter kin: a number that is not a finite number is bad usage; 1e308 is a
        # number, beyond the joint limits (a runtime problem)
        Row((*VALTER, "kin", "fk", "nan", "0", "0", "0", "0", "0"), 2),
        Row((*VALTER, "kin", "fk", "inf", "0", "0", "0", "0", "0"), 2),
        Row((*VALTER, "kin", "fk", "1e308", "0", "0", "0", "0", "0"), 1),
        Row((*VALTER, "kin", "fk", "x", "0", "0", "0", "0", "0"), 2),
        Row((*VALTER, "kin", "fk", "0", "0", "0"), 2),
        Row(
            (*VALTER, "kin", "ik", "--tool", "nan,0,0,0,0,0", "600", "0", "600", "0", "90", "0"), 2
        ),
        Row((*VALTER, "kin", "fk", "0", "45", "-180", "0", "45", "0"), 1, "closed"),
        Row((*VALTER, "kin", "fk", "0", "45", "-180", "0", "45", "0"), 1, "full"),
        # valter view: an output in no folder; a recording whose cycles lack a field
        Row((*VALTER, "view", f"{t}/run.mcap", "--out", f"{t}/nodir/view.mcap"), 2),
        Row((*VALTER, "view", f"{t}/run.mcap", "--out", f"{t}/view.mcap"), 1),
        # valter paths
        Row((*VALTER, "paths", "circles", "--radius", "nan"), 2),
        Row((*VALTER, "paths", "circles", "--radius", "-1"), 2),
        Row((*VALTER, "paths", "circles", "--count", "1000000000"), 2),
        Row((*VALTER, "paths", "circles", "--points", "x"), 2),
        Row((*VALTER, "paths", "circles", "--output", t), 1),
        Row((*VALTER, "paths", "circles"), 1, "closed"),
        Row((*VALTER, "paths", "circles"), 1, "gone"),
        # valter-sensor-ultrasound
        Row((*ULTRASOUND, "--rate", "nan"), 2),
        Row((*ULTRASOUND, "--rate", "-1"), 2),
        Row((*ULTRASOUND, "--dropout", "2"), 2),
        Row((*ULTRASOUND, "--offset", "nan,0,0"), 2),
        Row((*ULTRASOUND, "--workpiece", f"@{t}/missing.json"), 2),
        Row((*ULTRASOUND, "--workpiece", f"@{t}"), 2),
        Row((*ULTRASOUND, "--workpiece", f"@{t}/garbage.bin"), 2),
        Row((*ULTRASOUND, "--sample-key", "/dev/zero"), 2),
        Row((*ULTRASOUND, "--sample-key", f"{t}/garbage.bin"), 2),
        Row((*ULTRASOUND, "--noise-mm", "1e308"), 2),  # was inf - inf = nan while sampling
        # valter-gateway: config (wt/lib), --replay (wt/gw), ports (wt/lib), summary
        Row((*GATEWAY, "--config", f"{t}/missing.toml"), 2),
        Row((*GATEWAY, "--config", t), 2),
        Row((*GATEWAY, "--config", f"{t}/garbage.bin"), 2),
        Row((*GATEWAY, "--config", f"{t}/deep.toml"), 2),
        Row((*GATEWAY, "--max-age-ms", "nan", "--port", "/dev/null"), 2),
        Row((*GATEWAY, "--replay", f"{t}/missing.mcap"), 2),
        Row((*GATEWAY, "--replay", t), 2),
        Row((*GATEWAY, "--replay", f"{t}/garbage.bin"), 2),
        Row((*GATEWAY, "--replay", f"{t}/flipped.mcap"), 1),
        Row((*GATEWAY, "--port", "bogus://x", "--duration-s", "1"), 2),
        Row((*GATEWAY, "--port", "/dev/null", "--record", t), 2),
        Row((*GATEWAY, "--port", "/dev/null", "--record", f"{t}/nodir/run.mcap"), 2),
        Row((*GATEWAY, "--port", "/dev/null", "--timing-log", t), 2),
        Row((*GATEWAY, "--port", "/dev/null", "--keystore", "/dev/zero"), 2),
        Row((*GATEWAY, "--port", "/dev/null", "--keystore", f"{t}/garbage.bin"), 2),
        Row((*GATEWAY, "--port", "socket://localhost:notaport", "--duration-s", "1"), 2),
        Row(
            (*GATEWAY, "--port", f"{t}/missing-tty", "--duration-s", "0.3", "--json-summary"),
            1,
            "closed",
        ),
        # valter demo (wt/sec): refused before any child starts
        Row((*VALTER, "demo", "--out", f"{t}/precious.txt"), 2),
        Row((*VALTER, "demo", "--offset-mm", "nan"), 2),
        Row((*VALTER, "demo", "--tilt-deg", "inf"), 2),
        Row((*VALTER, "demo", "--seed", "-1"), 2),
        Row((*VALTER, "demo", "--rings", "x"), 2),
        Row((*VALTER, "demo", "--dropout", "nan"), 2),
        Row((*VALTER, "demo", "--dropout", "2"), 2),
        Row((*VALTER, "demo", "--noise-mm", "-1"), 2),
        Row((*VALTER, "demo", "--noise-mm", "1e308"), 2),
        Row((*VALTER, "demo", "--feedback-joints", "7"), 2),
        Row((*VALTER, "demo", "--feedback-joints", "6", "--baud", "9600"), 2),
        Row((*VALTER, "demo", "--reply-lead", "9"), 2),
        # valter keys init --host: a DNS name (RFC 1123) or an IP address
        Row((*VALTER, "keys", "init", f"{t}/keys", "--host", ""), 2),
        Row((*VALTER, "keys", "init", f"{t}/keys", "--host", "bad host name!"), 2),
        Row((*VALTER, "keys", "init", f"{t}/keys", "--host", "*"), 2),
        Row((*VALTER, "keys", "init", f"{t}/keys", "--host", "h" * 5000), 2),
        Row((*VALTER, "keys", "init", f"{t}/keys", "--arm", "a1", "--router", "tls/a b:7447"), 2),
        Row((*VALTER, "keys", "init", f"{t}/keys", "--arm", "a1", "--router", "tls/h:port"), 2),
        Row((*VALTER, "keys", "init", f"{t}/keys", "--arm", "a1", "--router", "tls/h:99999"), 2),
        # valter router: a device as --credentials, a folder or a full disk as --write-acl
        Row((*VALTER, "router", "--arm", "a1", "--credentials", "/dev/zero"), 2),
        Row((*VALTER, "router", "--arm", "a1", "--write-acl", t), 2),
        Row((*VALTER, "router", "--arm", "a1", "--write-acl", "/dev/full"), 1),
        # valter plan: a planned path file is read bounded (a bad file is exit 1 there)
        Row((*VALTER, "plan", "check", "/dev/zero"), 1),
        Row((*VALTER, "plan", "mesh", f"{t}/part.stl", "--coverage-png", t), 2),  # before work
        # valter conformance --junit: checked before the run (a full disk: test below)
        Row((*conf, "--pty-link", f"{t}/l", "--junit", t), 2),
        Row((*conf, "--pty-link", f"{t}/l", "--junit", f"{t}/nodir/junit.xml"), 2),
        Row((*conf, "--pty-link", f"{t}/nodir/l"), 2),
        # valter cscan: a threshold or gate that would give a clean "no flaws", an
        # unbounded --planted file; refused before the recording is read
        Row((*VALTER, "cscan", f"{t}/x.mcap", "--threshold", "nan"), 2),
        Row((*VALTER, "cscan", f"{t}/x.mcap", "--threshold", "-1"), 2),
        Row((*VALTER, "cscan", f"{t}/x.mcap", "--threshold", "5"), 2),
        Row((*VALTER, "cscan", f"{t}/x.mcap", "--gate-front", "-1"), 2),
        Row((*VALTER, "cscan", f"{t}/x.mcap", "--gate-back", "inf"), 2),
        Row((*VALTER, "cscan", f"{t}/garbage.bin", "--planted", "/dev/zero"), 2),
        Row((*VALTER, "cscan", f"{t}/garbage.bin", "--planted", f"{t}/garbage.bin"), 2),
    ]
    return table


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    """The files the rows name: garbage, a precious file, a deep TOML, recordings."""
    tmp = tmp_path_factory.mktemp("bad_input")
    rng = random.Random(11)
    (tmp / "garbage.bin").write_bytes(bytes(rng.randrange(256) for _ in range(4096)))
    (tmp / "precious.txt").write_text("not the emulator's\n")
    (tmp / "to-passwd").symlink_to("/etc/passwd")
    (tmp / "deep.toml").write_text("a = " + "[" * 50_000 + "]" * 50_000 + "\n")
    write_recording(tmp / "run.mcap")
    (tmp / "flipped.mcap").write_bytes(flip_a_chunk(tmp / "run.mcap"))
    return tmp


def write_recording(path: Path) -> None:
    """A small valid recording with the topics ``valter report`` reads."""
    from valter.recording import Recorder

    with Recorder(path, background_flush=False, chunk_size=2048) as rec:
        rec.register("/gateway/cycle", {"type": "object"})
        rec.register("/gateway/correction", {"type": "object"})
        for cycle in range(200):
            total = [0.01 * cycle, 0.0, 0.0, 0.0, 0.0, 0.0]
            rec.write(
                "/gateway/cycle",
                {"cycle": cycle, "latency_ms": 1.0, "miss": None, "flags": [], "total": total},
            )
            rec.write(
                "/gateway/correction",
                {"cycle": cycle, "standoff_error_mm": 0.1, "change": [0.01, 0, 0, 0, 0, 0]},
            )


def flip_a_chunk(path: Path) -> bytes:
    """The file with one bit flipped inside the compressed data of its first chunk."""
    data = bytearray(path.read_bytes())
    at = 8  # after the magic: records of opcode (1 byte), length (8 bytes LE), body
    while data[at] != 0x06:  # the chunk opcode
        at += 9 + int.from_bytes(data[at + 1 : at + 9], "little")
    length = int.from_bytes(data[at + 1 : at + 9], "little")
    data[at + 9 + length // 2] ^= 0x10  # the middle of the chunk: its compressed records
    return bytes(data)


def run_in_process(row: Row, tmp: Path, capsys, monkeypatch) -> subprocess.CompletedProcess[str]:
    """The row run by its module's ``main`` in this process, in ``tmp``; SystemExit (an
    argparse usage error) is its exit code. An exception escapes and fails the test."""
    argv = [a.replace("{tmp}", str(tmp)) for a in row.argv]
    monkeypatch.chdir(tmp)
    main = importlib.import_module(argv[2]).main
    try:
        code = main(argv[3:])
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else 2
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(argv, code, out, err)


def run_row(row: Row, tmp: Path) -> subprocess.CompletedProcess[str]:
    argv = [a.replace("{tmp}", str(tmp)) for a in row.argv]
    kwargs: dict = {}
    reader = None
    if row.stdout == "pipe":
        stdout = subprocess.PIPE
    elif row.stdout == "null":
        stdout = subprocess.DEVNULL
    elif row.stdout == "full":
        stdout = open("/dev/full", "w")  # noqa: SIM115 (closed below)
    elif row.stdout == "gone":
        reader, stdout = os.pipe()
        os.close(reader)  # nobody will ever read: the first write gets EPIPE
    else:
        stdout = None
        kwargs["preexec_fn"] = lambda: os.close(1)
    try:
        return subprocess.run(
            argv,
            stdout=stdout,
            stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            text=True,
            timeout=120,
            cwd=tmp,
            env={**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{REPO / 'src'}"},
            **kwargs,
        )
    finally:
        if row.stdout == "full":
            stdout.close()
        elif row.stdout == "gone":
            os.close(stdout)


def _param(row: Row):
    return pytest.param(row, id=row.id)


@pytest.mark.parametrize("row", [_param(r) for r in rows()])
def test_bad_input_gives_one_line_and_the_documented_exit_code(
    row: Row, scratch: Path, capsys, monkeypatch
):
    before = set(scratch.iterdir())
    if row.in_process:
        done = run_in_process(row, scratch, capsys, monkeypatch)
    else:
        done = run_row(row, scratch)
    left = set(scratch.iterdir()) - before
    for path in left:  # removed, so that only this row fails for it
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    assert "Traceback" not in done.stderr, done.stderr[-3000:]
    assert done.returncode == row.code, (done.returncode, done.stderr[-2000:])
    said = done.stderr.splitlines() + (done.stdout or "").splitlines()
    assert any(line.startswith(("valter", "{")) for line in said), "a failure says why"
    messages = [line for line in done.stderr.splitlines() if line.startswith("valter")]
    assert all(len(line) <= 400 for line in messages), max(messages, key=len)[:600]
    assert (scratch / "precious.txt").read_text() == "not the emulator's\n"
    assert os.readlink(scratch / "to-passwd") == "/etc/passwd"
    # refused before any work (no demo output, key store, pty link) or cleaned up (view)
    assert not left, sorted(p.name for p in left)


def test_decode_reads_an_endless_device_in_bounded_memory():
    """``valter decode /dev/zero`` with the default bound, under a 1 GiB address-space
    limit: it stops at --max-bytes with exit 1 instead of reading forever (MemoryError)."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))

    done = subprocess.run(
        [*VALTER, "decode", "/dev/zero"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
        preexec_fn=limit,
    )
    assert "Traceback" not in done.stderr and "MemoryError" not in done.stderr, done.stderr
    assert done.returncode == 1 and "--max-bytes" in done.stderr


def test_a_pty_link_the_emulator_made_is_removed_at_exit_and_nothing_else(tmp_path):
    """The link exists while the emulator runs and is gone after SIGTERM; a file put in
    the link's place meanwhile is not the emulator's to delete."""
    link = tmp_path / "ttyVAL"
    proc = subprocess.Popen(
        [*EMU, "--pty-link", str(link)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline()
        assert link.is_symlink() and os.readlink(link).startswith("/dev/pts/")
        proc.terminate()
        assert proc.wait(20) == 0
        assert not os.path.lexists(link)
        proc2 = subprocess.Popen(
            [*EMU, "--pty-link", str(link)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        assert proc2.stdout.readline()
        link.unlink()
        link.write_text("mine now\n")  # someone else's file where the link was
        proc2.terminate()
        assert proc2.wait(20) == 0
        assert link.read_text() == "mine now\n"
        proc2.stdout.close()
        proc2.stderr.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()


def test_a_junit_file_that_cannot_be_written_fails_after_the_results_are_printed(
    tmp_path, capsys, monkeypatch
):
    """``--junit /dev/full`` passes the check made before the run (a device can be
    written); the write at the end fails: the JSON results are on stdout all the same, and
    the failure is one line naming the flag and the cause, exit 1 (the role's run itself
    is skipped here: what it finds is not what this test is about)."""
    from valter.cli import main
    from valter.conformance.as_controller import ControllerRole

    monkeypatch.setattr(ControllerRole, "run", lambda self: None)
    argv = ["conformance", "--role", "host", "--pty-link", str(tmp_path / "l")]
    code = main([*argv, "--json", "--junit", "/dev/full"])
    out, err = capsys.readouterr()
    assert code == 1, err
    assert "figures" in json.loads(out)
    assert err == "valter conformance: --junit /dev/full: No space left on device\n"

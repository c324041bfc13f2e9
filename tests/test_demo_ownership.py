"""``valter demo`` owns its processes (issue 11, defect 8): killed by SIGTERM, SIGINT or
SIGHUP it stops every child and exits 128 + N; killed by SIGKILL, its children die with
it; when a child fails, the others are stopped. No process it started survives, and the
gateway's serial path is a per-run link that no later run reuses. Bad arguments are one
line and exit 2 (defect 9)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

CHILDREN = ("valter-emulator", "valter-sensor-ultrasound", "valter-gateway")


def processes_mentioning(text: str) -> dict[int, list[str]]:
    """Live processes (not zombies) whose command line mentions ``text``."""
    found: dict[int, list[str]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        args = [a.decode(errors="replace") for a in argv if a]
        if state != "Z" and any(text in a for a in args):
            found[int(entry.name)] = args
    return found


def children_of_demo(out: Path) -> dict[str, tuple[int, list[str]]]:
    """The demo's children by program name: pid and command line."""
    by_name: dict[str, tuple[int, list[str]]] = {}
    for pid, argv in processes_mentioning(str(out)).items():
        for name in CHILDREN:
            if any(a.endswith(name) for a in argv[:2]):
                by_name[name] = (pid, argv)
    return by_name


@contextlib.contextmanager
def running_demo(out: Path) -> Iterator[tuple[subprocess.Popen[str], dict]]:
    """A wall-clock demo with all its children started and cycling; killed on exit if
    still running."""
    demo = subprocess.Popen(
        [sys.executable, "-m", "valter.cli", "demo", "--rings", "2", "--clock", "wall",
         "--skip-uncorrected", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while len(found := children_of_demo(out)) < len(CHILDREN):
            assert time.monotonic() < deadline, f"not all started: {found}"
            assert demo.poll() is None, demo.stderr.read() if demo.stderr else ""
            time.sleep(0.1)
        time.sleep(1.0)  # the loop is running: cycles flow
        yield demo, found
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()


def assert_no_survivor(out: Path, within_s: float = 15.0) -> None:
    """No process mentioning ``out`` after ``within_s``; a survivor is first asked for its
    threads' stacks (SIGUSR1, valter.entry), which the failure shows with the logs."""
    deadline = time.monotonic() + within_s
    while processes_mentioning(str(out)) and time.monotonic() < deadline:
        time.sleep(0.1)
    survivors = processes_mentioning(str(out))
    for pid in survivors:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGUSR1)
    if survivors:
        time.sleep(1.0)
    logs = {p.name: p.read_text(errors="replace")[-4000:] for p in out.rglob("*.log")}
    for name, text in logs.items():  # a child's forced exit (valter.sensors.plugin): shown
        if "after the stop signal" in text:
            warnings.warn(f"{name} did not stop cleanly:\n{text}", stacklevel=2)
    for pid in survivors:  # do not leave them to the next test
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    if survivors:  # pytest.fail, not assert: an assertion's message is cut short
        shown = "\n".join(f"--- {name}\n{text}" for name, text in logs.items())
        pytest.fail(f"survivors {survivors}\n{shown}", pytrace=False)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_signal_stops_the_demo_and_every_child(tmp_path: Path, signum: int) -> None:
    out = tmp_path / "out"
    with running_demo(out) as (demo, _):
        demo.send_signal(signum)
        _, err = demo.communicate(timeout=60)
    assert demo.returncode == 128 + signum, err
    assert signal.Signals(signum).name in err and "Traceback" not in err
    assert_no_survivor(out)


def test_children_die_with_a_killed_demo_and_the_serial_link_is_per_run(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with running_demo(out) as (demo, found):
        demo.kill()
        demo.wait(timeout=30)
    argv = found["valter-gateway"][1]
    port = argv[argv.index("--port") + 1]
    assert Path(port).parent == out and Path(port).name.startswith("with-alter-")
    assert not port.startswith("/dev/")  # never a /dev/pts/N a later run may get
    assert_no_survivor(out)


def test_a_failing_child_stops_the_others(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with running_demo(out) as (demo, found):
        os.kill(found["valter-sensor-ultrasound"][0], signal.SIGKILL)
        _, err = demo.communicate(timeout=60)
    assert demo.returncode == 1, err
    assert "ultrasound exited with -9" in err
    assert_no_survivor(out)


def demo_refusing(out: str, *argv: str) -> subprocess.CompletedProcess[str]:
    """``valter demo --out OUT ARGV...`` that must refuse at once (no process started)."""
    return subprocess.run(
        [sys.executable, "-m", "valter.cli", "demo", "--out", out, *argv],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--offset-mm", "nan"], "--offset-mm nan"),
        (["--offset-mm", "1e9"], "--offset-mm"),
        (["--tilt-deg", "inf"], "--tilt-deg inf"),
        (["--seed", "-1"], "--seed -1"),
        (["--rings", "0"], "--rings 0"),
        (["--rings", "x"], "invalid int"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(tmp_path: Path, argv: list[str], words: str) -> None:
    done = demo_refusing(str(tmp_path / "o"), *argv)
    assert done.returncode == 2
    assert words in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "o").exists()  # nothing started, nothing written


def test_out_must_be_new_empty_or_a_previous_demos(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "with-alter.mcap").write_text("someone's recording")
    done = demo_refusing(str(out))
    assert done.returncode == 2 and "new or empty folder" in done.stderr
    assert (out / "with-alter.mcap").read_text() == "someone's recording"


def test_out_must_be_a_folder(tmp_path: Path) -> None:
    target = tmp_path / "file"
    target.write_text("keep me")
    for out in (target, target / "sub"):
        done = demo_refusing(str(out))
        assert done.returncode == 2, done.stderr
        assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert target.read_text() == "keep me"


@pytest.mark.parametrize("problem", ["another robot", "expired"])
def test_a_key_store_that_is_not_the_demos_is_refused(tmp_path: Path, problem: str) -> None:
    from valter.security import init_keystore

    out = tmp_path / "out"
    keys = init_keystore(out / "keys", "cell1" if problem == "another robot" else "demo")
    if problem == "expired":
        manifest = json.loads((keys.root / "deployment.json").read_text())
        manifest["expires_utc"] = "2020-01-01T00:00:00+00:00"
        (keys.root / "deployment.json").write_text(json.dumps(manifest))
    before = (keys.root / "gateway" / "key.pem").read_bytes()
    done = demo_refusing(str(out))
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert ("cell1" if problem == "another robot" else "expired") in done.stderr
    assert (keys.root / "gateway" / "key.pem").read_bytes() == before  # never replaced

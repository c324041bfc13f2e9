"""Issue 11 defects 4 and 10 as the user meets them on the command line: a malformed port
URL is a usage error (exit 2, one line), an absent port is retried with backoff and
logged once per backoff step, ``loop://`` does not spin, and ``--pty-link`` never
replaces a file the emulator did not create. Outsider5 finding 4 (docs/gateway.md,
"One host per port"): a port another process holds is refused at open (exit 1, the
reason last); the raw /dev/pts/N hang-up that ends the run the same way is
tests/test_gateway_port.py."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from valter.bus import free_port
from valter.line import PtyLine, open_line


def _gateway(port: str, *extra: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable, "-m", "gateway.cli", "--port", port,
            "--listen", f"tcp/127.0.0.1:{free_port()}", *extra,
        ],
        capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


@pytest.mark.parametrize("url", ["bogus://x", "socket://localhost:notaport", "rfc2217://:1"])
def test_malformed_port_url_is_a_usage_error(url: str) -> None:
    run = _gateway(url, "--duration-s", "5")
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    last = run.stderr.strip().splitlines()[-1]  # the one error line (valter.argv.OneLineParser)
    assert "--port" in last and url in last and "socket://HOST:PORT" in last


def test_absent_port_is_retried_with_backoff_logged_once_per_step(tmp_path) -> None:
    absent = str(tmp_path / "nonexistent")
    run = _gateway(
        absent, "--duration-s", "3", "--reopen-initial-s", "0.05", "--reopen-max-s", "0.4",
        "--log-level", "INFO",
    )  # fmt: skip
    assert run.returncode == 0  # --duration-s reached: a port that never came is not a crash
    tries = [line for line in run.stderr.splitlines() if "cannot open" in line]
    # waits 0.05, 0.1, 0.2, 0.4, then 0.4 s unlogged: about 9 attempts, 4 log lines
    assert 1 <= len(tries) <= 5, run.stderr
    assert "retrying in 0.4 s" in tries[-1]


def test_a_port_another_process_holds_is_refused_at_open() -> None:
    pty = PtyLine()
    held = open_line(pty.path)  # the first host
    try:
        run = _gateway(pty.path, "--duration-s", "30")
    finally:
        held.close()
        pty.close()
    assert run.returncode == 1, run.stderr[-2000:]
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith("valter-gateway: ") and "Traceback" not in run.stderr
    assert pty.path in last and "another process holds it" in last


def test_loop_url_does_not_spin() -> None:
    run = _gateway("loop://", "--duration-s", "2", "--log-level", "INFO")
    assert run.returncode == 0
    opened = [line for line in run.stderr.splitlines() if "opened loop://" in line]
    lost = [line for line in run.stderr.splitlines() if "lost loop://" in line]
    # before: 13,671 "opened" and as many "lost" lines in two seconds
    assert len(opened) <= 3 and len(lost) <= 3, run.stderr[-2000:]


def test_emulator_pty_link_refuses_an_existing_file(tmp_path) -> None:
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me")
    run = subprocess.run(
        [sys.executable, "-m", "emulator.cli", "--pty", "--pty-link", str(precious), "--no-truth"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert "Traceback" not in run.stderr and str(precious) in run.stderr
    assert precious.read_text() == "keep me" and not precious.is_symlink()


def test_emulator_malformed_port_url_is_a_usage_error() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "emulator.cli", "--port", "bogus://x", "--no-truth"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert "Traceback" not in run.stderr and "bogus://x" in run.stderr


def test_a_pty_link_another_gateway_serves_is_refused_at_open(tmp_path) -> None:
    """docs/gateway.md "One host per port": a second gateway with --port pty://LINK on a
    link that a live process serves is refused at open (exit 1, the reason last) and the
    link still leads to the first one's pty."""
    link = tmp_path / "line"
    first = PtyLine(link)  # the first host's pty behind LINK
    try:
        run = _gateway(f"pty://{link}", "--duration-s", "30")
        assert run.returncode == 1, run.stderr[-2000:]
        last = run.stderr.strip().splitlines()[-1]
        assert last.startswith("valter-gateway: ") and "Traceback" not in run.stderr
        assert str(link) in last and "another live process" in last
        assert os.readlink(link) == first.path
    finally:
        first.close()

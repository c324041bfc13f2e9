"""valter.children as docs/reliability.md ("Process ownership") describes it: stop() ends
each child's whole process group, kills what ignores SIGTERM after the grace period, and a
child dies with its parent even when the parent is SIGKILLed (and only then, whichever
thread started it); signals_raise() turns
SIGTERM, SIGINT and SIGHUP into Stopped."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from valter.children import Children, Stopped, signals_raise

STUBBORN = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(60)"


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_gone(pid: int, within_s: float = 10.0) -> bool:
    deadline = time.monotonic() + within_s
    while alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not alive(pid)


def test_stop_kills_a_child_that_ignores_sigterm_after_the_grace(tmp_path: Path) -> None:
    with Children(tmp_path, grace_s=0.5) as children:
        proc = children.start("stubborn", [sys.executable, "-c", STUBBORN])
        time.sleep(0.5)  # the handler is installed
        started = time.monotonic()
    assert proc.returncode == -signal.SIGKILL
    assert time.monotonic() - started < 5.0


def test_stop_ends_the_childs_whole_group(tmp_path: Path) -> None:
    grandchild_pid = tmp_path / "pid"
    script = textwrap.dedent(f"""
        import subprocess, sys, time
        p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
        open({str(grandchild_pid)!r}, "w").write(str(p.pid))
        time.sleep(60)
    """)
    with Children(tmp_path) as children:
        children.start("parent", [sys.executable, "-c", script])
        deadline = time.monotonic() + 20
        while not grandchild_pid.exists() or not grandchild_pid.read_text():
            assert time.monotonic() < deadline
            time.sleep(0.05)
    assert wait_gone(int(grandchild_pid.read_text()))


# the kernel's parent-death signal follows the thread that forked: a child started from a
# thread that then returned was stopped at once (the fault matrix's restarted emulator and
# gateway, started from its injection thread, exited within a second, logging nothing)
@pytest.mark.parametrize("from_thread", [False, True], ids=["main thread", "ended thread"])
def test_a_child_dies_with_its_parent_even_by_sigkill(tmp_path: Path, from_thread: bool) -> None:
    child_pid = tmp_path / "pid"
    script = textwrap.dedent(f"""
        import os, sys, threading, time
        from pathlib import Path
        from valter.children import Children
        children = Children(Path({str(tmp_path)!r}))
        argv = [sys.executable, "-c", "import time; time.sleep(60)"]
        started = []
        if {from_thread}:
            t = threading.Thread(target=lambda: started.append(children.start("sleeper", argv)))
            t.start()
            t.join()
            while os.path.exists(f"/proc/self/task/{{t.native_id}}"):  # the OS thread ended
                time.sleep(0.01)
            time.sleep(0.5)  # a parent-death signal, if sent, has had time to act
        else:
            started.append(children.start("sleeper", argv))
        open({str(child_pid)!r}, "w").write(str(started[0].pid))
        time.sleep(60)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 20
        while not child_pid.exists() or not child_pid.read_text():
            assert time.monotonic() < deadline and parent.poll() is None
            time.sleep(0.05)
        pid = int(child_pid.read_text())
        assert alive(pid)
        parent.kill()
        parent.wait()
        assert wait_gone(pid)
    finally:
        if parent.poll() is None:
            parent.kill()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_stop_signals_raise_stopped_and_handlers_come_back(signum: int) -> None:
    before = signal.getsignal(signum)
    with pytest.raises(Stopped) as info, signals_raise():
        os.kill(os.getpid(), signum)
        time.sleep(5)  # the handler runs at the next bytecode
    assert info.value.signum == signum
    assert signal.Signals(signum).name in str(info.value)
    assert signal.getsignal(signum) == before


def test_a_stop_signal_passes_through_code_that_catches_exception() -> None:
    """A signal that lands inside a library call wrapping every Exception (opening a Zenoh
    session does) still stops the program: `valter demo` exited 1 with "cannot open the
    zenoh session: stopped by SIGHUP" instead of 128 + 1 when the signal came early."""

    def library_call() -> None:
        try:
            os.kill(os.getpid(), signal.SIGHUP)
            time.sleep(5)
        except Exception as exc:
            raise RuntimeError(f"cannot open the zenoh session: {exc}") from None

    with pytest.raises(Stopped) as info, signals_raise():
        library_call()
    assert info.value.signum == signal.SIGHUP

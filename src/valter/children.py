"""Child processes that never outlive their parent.

:class:`Children` starts each child in a process group of its own (so a terminal's
Ctrl-C reaches the parent only, which then stops the children in order), asks the kernel
to send the child SIGTERM when the parent dies, however it dies, SIGKILL included
(Linux ``PR_SET_PDEATHSIG``), and stops every group on exit: SIGTERM, then SIGKILL after
``grace_s``. The kernel sends that signal when the *thread* that forked the child ends,
not the process (prctl(2)), so a child started from any thread but the main one is forked
by one spawner thread that lives as long as the process: a child started by a short-lived
thread (a fault harness restarting a process) would otherwise be stopped the moment that
thread returns. :func:`signals_raise` turns SIGTERM and SIGHUP into :class:`Stopped` (and
SIGINT into it instead of KeyboardInterrupt) so that ``with`` blocks unwind and clean
up; the caller exits with ``128 + signum``.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import functools
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

PR_SET_PDEATHSIG = 1
#: resolved before any fork: the child between fork and exec must not load libraries
_PRCTL = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith("linux") else None
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
#: forks the children started off the main thread (its one worker lives until exit)
_SPAWNER = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="valter-spawner")


class Stopped(BaseException):
    """The process received ``signum`` (one of :data:`STOP_SIGNALS`). A BaseException, as
    KeyboardInterrupt is: a signal that lands inside a library call that wraps
    ``Exception`` (opening a Zenoh session turns every Exception into a RuntimeError) must
    still stop the program with 128 + the signal's number."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """Within the block, SIGTERM, SIGINT and SIGHUP raise :class:`Stopped` in the main
    thread; the previous handlers are restored afterwards. A second signal while the
    first unwinds is ignored, so the cleanup finishes."""

    def handler(signum: int, _frame: object) -> None:
        for s in STOP_SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        raise Stopped(signum)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _die_with_parent(parent: int) -> None:
    """In the child, before exec: SIGTERM when the parent dies (and at once if it already
    has, the race between fork and prctl)."""
    assert _PRCTL is not None
    _PRCTL(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != parent:
        os.kill(os.getpid(), signal.SIGTERM)


class Children:
    """The child processes of one run, each logging to ``logs/<name>.log``; all stopped
    when the ``with`` block ends, whatever ends it."""

    def __init__(self, logs: Path, grace_s: float = 5.0) -> None:
        self.logs, self.grace_s = logs, grace_s
        self.children: list[tuple[str, subprocess.Popen[str]]] = []
        self._files: list[IO[str]] = []

    def start(self, name: str, argv: list[str], stdout: int | None = None) -> subprocess.Popen:
        """Start ``argv`` as ``name``: stderr (and stdout unless given, e.g. PIPE) to its log."""
        log = open(self.logs / f"{name}.log", "w")  # noqa: SIM115 - closed in stop()
        self._files.append(log)
        parent = os.getpid()
        kwargs: dict[str, Any] = {}
        if _PRCTL is not None:
            kwargs["preexec_fn"] = lambda: _die_with_parent(parent)
        spawn = functools.partial(
            subprocess.Popen,
            argv,
            stdout=stdout if stdout is not None else log,
            stderr=log,
            text=True,
            start_new_session=True,
            **kwargs,
        )
        on_main = threading.current_thread() is threading.main_thread()
        proc = spawn() if on_main else _SPAWNER.submit(spawn).result()
        self.children.append((name, proc))
        return proc

    def log_tail(self, name: str, lines: int = 15) -> str:
        path = self.logs / f"{name}.log"
        text = path.read_text(errors="replace").splitlines() if path.exists() else []
        return "\n".join(text[-lines:])

    def failed(self, besides: subprocess.Popen | None = None) -> tuple[str, int] | None:
        """The name and exit code of a child (other than ``besides``) that exited with an
        error, or None."""
        for name, proc in self.children:
            if proc is not besides and proc.poll() is not None and proc.returncode != 0:
                return name, proc.returncode
        return None

    def stop(self) -> None:
        """SIGTERM to each child's group (latest started first), SIGKILL to the groups
        still alive after ``grace_s``; waits for every child."""
        for _, proc in reversed(self.children):
            _signal_group(proc, signal.SIGTERM)
        deadline = time.monotonic() + self.grace_s
        for _, proc in reversed(self.children):
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(proc, signal.SIGKILL)
                proc.wait()
        for log in self._files:
            log.close()

    def __enter__(self) -> Children:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _signal_group(proc: subprocess.Popen, signum: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signum)

"""Process entry points: the exit codes, and one handling of an unwritable stdout for all.

Every command of the project (``valter``, ``valter-gateway``, ``valter-emulator``) wraps its
``main`` with :func:`entry_point`, which

- keeps descriptors 0, 1 and 2 taken: a process started with one of them closed would
  otherwise hand that number to the next file it opens (a pty, a recording), and a later
  ``print`` would write into it. A closed stdout is held by ``/dev/null`` and
  :data:`sys.stdout` refuses writes;
- turns a failed write to stdout (a closed pipe, ``/dev/full``, a closed descriptor) into
  one line on stderr naming the cause and exit code 1, with no traceback and no
  "Exception ignored" message at interpreter exit;
- writes every thread's Python stack to stderr on SIGUSR1 (:func:`stacks_on_sigusr1`), so
  a process that does not stop can be asked where it is (``kill -USR1 PID``; under
  ``valter demo`` stderr is the child's log). The sensor plugins do the same.

Long-running processes that must shut down cleanly when their output goes away catch
:class:`OutputError` where they write (it is an :class:`OSError`). A command whose work is
files it wrote prints its report of them inside :func:`report_of_done_work`: stdout going
away then (``| head -c0``) does not turn the work done into a failure.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import faulthandler
import functools
import os
import select
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


class OutputError(OSError):
    """Standard output cannot be written; ``strerror`` says why, naming stdout."""


class GuardedStdout:
    """A proxy of a text stream whose write errors are :class:`OutputError`.

    ``stream`` None: the descriptor was closed when the process started; every write
    fails with EBADF (the process was asked for output it cannot give)."""

    def __init__(self, stream: TextIO | None) -> None:
        self._stream = stream

    def _fail(self, exc: OSError) -> OutputError:
        return OutputError(exc.errno, f"cannot write to stdout: {exc.strerror}")

    def write(self, text: str) -> int:
        if self._stream is None:
            raise self._fail(OSError(errno.EBADF, "stdout is closed"))
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise self._fail(exc) from None

    def flush(self) -> None:
        if self._stream is None:
            return
        try:
            self._stream.flush()
        except OSError as exc:
            raise self._fail(exc) from None

    def __getattr__(self, name: str) -> Any:
        if self._stream is None:
            raise AttributeError(name)
        return getattr(self._stream, name)


def _hold(fd: int) -> None:
    """Open /dev/null on descriptor ``fd`` if it is closed."""
    try:
        os.fstat(fd)
    except OSError:
        null = os.open(os.devnull, os.O_RDWR)
        if null != fd:
            os.dup2(null, fd)
            os.close(null)


def guard_standard_streams() -> None:
    """Take descriptors 0-2 if closed; make :data:`sys.stdout` a :class:`GuardedStdout`."""
    for fd in (0, 1, 2):
        _hold(fd)
    if sys.stderr is None:
        sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (lives as long as the process)
    if not isinstance(sys.stdout, GuardedStdout):
        sys.stdout = GuardedStdout(sys.stdout)  # type: ignore[assignment]


def park_stdout() -> None:
    """After a failed write: point stdout's descriptor (1, or the one it moved to:
    valter.bus.refusal_tap) at /dev/null, so that what is still buffered is flushed there
    at exit instead of raising again."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        fd = 1
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, fd)
    os.close(null)


def stacks_on_sigusr1() -> None:
    """On SIGUSR1, write the Python stack of every thread to stderr, descriptor 2 (the
    process goes on). The descriptor, not ``sys.stderr``: a caller that replaced that with
    a stream without one (a test capturing it) still gets a working handler."""
    faulthandler.register(signal.SIGUSR1, file=2, all_threads=True)


def entry_point(prog: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    """Decorate a ``main(argv=None) -> int`` as described in the module docstring."""

    def decorate(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def run(argv: list[str] | None = None) -> int:
            guard_standard_streams()
            stacks_on_sigusr1()
            try:
                try:
                    return main(argv)
                finally:  # also after SystemExit: buffered output must reach the pipe
                    sys.stdout.flush()
            except OutputError as exc:
                park_stdout()
                print(f"{prog}: {exc.strerror}", file=sys.stderr)
                return EXIT_FAILURE

        return run

    return decorate


@contextmanager
def report_of_done_work(prog: str) -> Iterator[None]:
    """Around the printing of what a command wrote, once all of it is written: stdout
    failing there leaves the exit code as the work made it. With no reader (a pipe whose
    reader has gone, a closed descriptor) the report is dropped in silence, as nobody
    asked for it; lost otherwise (a full disk), one line on stderr says so. Either way the
    rest of the report goes to /dev/null (:func:`park_stdout`)."""
    try:
        yield
        sys.stdout.flush()
    except OutputError as exc:
        park_stdout()
        if exc.errno not in (errno.EPIPE, errno.EBADF):
            print(f"{prog}: done, but its report is lost: {exc.strerror}", file=sys.stderr)


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class SignalStop:
    """SIGINT and SIGTERM, once :meth:`install` has taken them: a long-running command waits
    for them (:meth:`wait`) or selects on :meth:`fileno` beside its other descriptors (the
    emulator's loop), then shuts down cleanly (exit 0), whichever of the two stopped it.
    :attr:`signal` is the latest signal received (None: none yet).

    The handler takes no lock: it notes the signal and writes a byte to a pipe. A
    ``threading.Event`` set from the handler did not do: its ``set`` takes the event's
    lock, and a second signal that came while the first handler held it ran the handler
    again inside it, which then waited for that lock for ever (in a scratch run 3 of 30
    processes sent 300 SIGTERMs at once hung so; the regression test is
    tests/test_entry_signals.py), and so would a signal that came while the main thread's
    own timed ``wait`` held it.
    At exit the two signals are ignored: the interpreter's finalization gives them back
    their default action, and a late one of a burst then killed a process that had
    stopped cleanly (exit -15 instead of 0)."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._read, self._write = os.pipe()
        os.set_blocking(self._read, False)
        os.set_blocking(self._write, False)
        self._closed = False

    def install(self) -> SignalStop:
        """Take SIGINT and SIGTERM from now on (from the main thread); returns itself."""
        for sig in _STOP_SIGNALS:
            signal.signal(sig, self._on_signal)
        atexit.register(_ignore_stop_signals)
        return self

    def _on_signal(self, signum: int, _frame: object) -> None:
        self.signal = signum
        if not self._closed:
            with contextlib.suppress(OSError):  # full: a wake-up already waits
                os.write(self._write, b"s")

    def is_set(self) -> bool:
        return self.signal is not None

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until a stop signal has come, at most ``timeout`` s (None: no limit);
        whether one has."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.signal is None:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                break
            select.select([self._read], [], [], left)  # a signal wakes it (PEP 475)
            self.drain()
        return self.signal is not None

    def fileno(self) -> int:
        """The descriptor that is readable once a signal came (:meth:`drain` empties it)."""
        return self._read

    def drain(self) -> None:
        with contextlib.suppress(BlockingIOError):
            os.read(self._read, 64)

    def close(self) -> None:
        self._closed = True
        for fd in (self._read, self._write):
            with contextlib.suppress(OSError):
                os.close(fd)


def _ignore_stop_signals() -> None:
    for sig in _STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)


def stop_on_signals() -> SignalStop:
    """What SIGINT and SIGTERM set from now on (:class:`SignalStop`)."""
    return SignalStop().install()

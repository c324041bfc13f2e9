"""Count Zenoh's refusals in the process that enforces them (valter.bus.refusal_log).

Zenoh writes its log to descriptor 1 (Rust's standard output), one line per event.
:meth:`RefusalTap.install` points descriptor 1 at an anonymous in-memory file
(``memfd_create``, opened for appending) instead, and starts a small reader process
(``python -m valter.bus.refusal_tap``) that reads the file behind Zenoh, counts the
lines, empties the file when it has read it all, and writes a JSON snapshot of the counts
at most every :data:`SNAPSHOT_S`; Python's :data:`sys.stdout` moves to a copy of the
original descriptor, so the process's own output (``--json-summary``) goes where it went.

Nothing waits for the reader: Zenoh's writes to a memory file never block, the reader is
a process (it never takes this process's GIL), and the parent reads the latest snapshot
without blocking (:meth:`RefusalTap.poll`). A reader that falls more than
:data:`MAX_BEHIND_BYTES` behind (a flood faster than it reads) skips what it has not read
and reports an estimate of the lines it skipped (``lost_lines``): the counts are then a
lower bound, and the file's memory stays bounded. The reader's standard input is a pipe
from the parent that is never written: its end (the parent closed it in :meth:`close`,
or died) ends the reader after a last read.

Limits: the log of one process is one global subscriber, set once; a process that set
its own (``zenoh.init_log_from_env_or`` elsewhere) is not counted. ``RUST_LOG`` in the
environment is kept: its directives are added to the tap's, and the lines that are not
refusals go to standard error (which is where a user who asked for Zenoh's log gets it).
A reader that died is noticed at the next :meth:`poll`, and Zenoh's log then goes to
/dev/null.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from typing import TYPE_CHECKING

from valter.bus.refusal_log import DIRECTIVES, RefusalCounter

#: the child writes the counts at most this often (s), and at its end
SNAPSHOT_S = 0.2
#: where a router's tap answers (a robot name cannot start with "_": no robot's key)
ROUTER_KEY = "valter/_router/refusals"
#: the reader looks at the file this often (s): at a 1 kHz line rate one look reads about
#: 50 lines, so the reader wakes 20 times a second whatever the rate
BATCH_S = 0.05
#: the reader reads the log file in pieces of this size (bytes)
READ_BYTES = 1 << 20
#: unread log beyond this is skipped (and estimated in lines): the file's memory bound
MAX_BEHIND_BYTES = 32 << 20
#: the reader empties the file once it has read this much of it and all of it (bytes)
EMPTY_AT_BYTES = 4 << 20

if TYPE_CHECKING:
    import zenoh

_tap: RefusalTap | None = None


class RefusalTap:
    """The parent's end: the child process and the latest counts it reported."""

    def __init__(self, child: subprocess.Popen, where: str) -> None:
        self._child = child
        self._fd = child.stdout.fileno()
        os.set_blocking(self._fd, False)
        self._pending = b""
        self._lock = threading.Lock()  # poll() may run on Zenoh's threads (valter router)
        self.where = where
        self.latest: dict = {"refused": {}, "detail": {}}
        self.lost = False  # the reader ended: the counts stop here
        self.closed = False  # by close(): the counts are final

    @classmethod
    def install(cls, where: str, config: zenoh.Config) -> RefusalTap:
        """Start counting this process's Zenoh refusals (once per process; later calls
        return the same tap). ``where`` names the process in the counts' description;
        ``config`` is the session's config (its access control's subjects)."""
        global _tap
        if _tap is not None:
            return _tap
        import zenoh

        subjects = json.loads(config.get_json("access_control/subjects")) or []
        sys.stdout.flush()
        user = os.environ.get("RUST_LOG")
        log = os.memfd_create("valter-zenoh-log", os.MFD_CLOEXEC)
        fcntl.fcntl(log, fcntl.F_SETFL, fcntl.fcntl(log, fcntl.F_GETFL) | os.O_APPEND)
        child = subprocess.Popen(
            [sys.executable, "-m", "valter.bus.refusal_tap", str(log), json.dumps(subjects),
             *(["--pass-on"] if user else [])],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, pass_fds=(log,),
        )  # fmt: skip
        _move_stdout(log)
        os.close(log)
        saved = {k: os.environ.get(k) for k in ("RUST_LOG", "NO_COLOR")}
        os.environ["NO_COLOR"] = "1"  # plain lines, no terminal colours
        os.environ["RUST_LOG"] = f"{user},{DIRECTIVES}" if user else DIRECTIVES
        try:
            zenoh.init_log_from_env_or(DIRECTIVES)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        _tap = cls(child, where)
        return _tap

    @property
    def reader_pid(self) -> int:
        """The process id of the reader."""
        return self._child.pid

    def poll(self) -> dict:
        """The latest counts (``refused``, ``detail``), without blocking."""
        with self._lock:
            return self._poll()

    def _poll(self) -> dict:
        if self.lost:
            return self.latest
        try:
            while chunk := os.read(self._fd, 65536):
                self._pending += chunk
            ended = True  # end of file: the child is gone
        except BlockingIOError:
            ended = False
        self._take_lines()
        if ended:
            self.lost = True
            _park_zenoh_log()
        return self.latest

    def close(self, timeout_s: float = 2.0) -> dict:
        """The final counts: Zenoh's log goes to /dev/null from now on, the reader counts
        what the file still holds, reports and ends (waited for up to ``timeout_s``)."""
        with self._lock:
            if not self.lost:
                self.lost = self.closed = True
                _park_zenoh_log()
                self._child.stdin.close()  # the reader's signal to finish
                deadline = time.monotonic() + timeout_s
                while (left := deadline - time.monotonic()) > 0:
                    if not select.select([self._fd], [], [], left)[0]:
                        break
                    chunk = os.read(self._fd, 65536)
                    if not chunk:
                        break
                    self._pending += chunk
                self._take_lines()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self._child.wait(max(0.0, deadline - time.monotonic()))
            return self.latest

    def _take_lines(self) -> None:
        *complete, self._pending = self._pending.split(b"\n")
        if complete and complete[-1]:
            with contextlib.suppress(ValueError):
                self.latest = json.loads(complete[-1])

    def summary(self) -> dict:
        """The counts for a summary: ``refused`` (reason -> n), ``detail``, ``where``,
        ``log_lines`` (Zenoh's lines read: the tap's cost), ``lost_lines`` when the
        reader skipped lines (an estimate; the counts are a lower bound), and ``lost``
        when the reader died before :meth:`close` (the counts stop there)."""
        latest = self.poll()
        out = {
            "refused": latest["refused"], "detail": latest["detail"], "where": self.where,
            "log_lines": latest.get("lines", 0),
        }  # fmt: skip
        if latest.get("lost_lines"):
            out["lost_lines"] = latest["lost_lines"]  # skipped in a flood: a lower bound
        for key in ("unrecognised_lines", "unrecognised_example"):  # another Zenoh's words
            if latest.get(key):
                out[key] = latest[key]
        if self.lost and not self.closed:
            out["lost"] = True
        return out


def wanted(config: zenoh.Config) -> bool:
    """Whether ``config`` gives Zenoh anything to refuse: access control, or a listener
    with user/password or mutual TLS authentication (a client that listens nowhere
    refuses nothing)."""

    def get(key: str):
        try:
            return json.loads(config.get_json(key))
        except Exception:  # zenoh raises its own error for a key it does not know
            return None

    if get("access_control/enabled"):
        return True
    listens = get("mode") != "client" or bool(get("listen/endpoints"))
    authenticates = get("transport/auth/usrpwd/dictionary_file") or get(
        "transport/link/tls/enable_mtls"
    )
    return bool(listens and authenticates)


def current() -> RefusalTap | None:
    """The tap of this process, or None when none was installed."""
    return _tap


def _move_stdout(fd: int) -> None:
    """Descriptor 1 becomes ``fd``; :data:`sys.stdout` keeps writing where 1 pointed."""
    from valter.entry import GuardedStdout

    old = sys.stdout
    inner = old._stream if isinstance(old, GuardedStdout) else old
    if inner is not None:
        copy = os.dup(1)
        stream = open(  # noqa: SIM115 (it is the process's stdout from now on)
            copy, "w", buffering=1 if inner.line_buffering else -1,
            encoding=inner.encoding, errors=inner.errors,
        )  # fmt: skip
        sys.stdout = GuardedStdout(stream) if isinstance(old, GuardedStdout) else stream
    os.dup2(fd, 1)


def _park_zenoh_log() -> None:
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.close(null)


def read_counts(
    log: int, subjects: list[dict], pass_on: bool = False, lifeline: int = 0, out=None
) -> None:
    """The reader: count the lines of the log file ``log`` as Zenoh appends them, empty
    it when all of it is read, write the counts to ``out`` (standard output) when they
    changed (at most every :data:`SNAPSHOT_S`), until ``lifeline`` (standard input)
    ends; ``pass_on`` writes the other lines to standard error."""
    sink = _Snapshots(out or sys.stdout)
    counter = RefusalCounter(subjects)
    offset, pending, read_bytes, skipped_bytes = 0, b"", 0, 0
    sent, due = "", 0.0
    while True:
        ending = bool(select.select([lifeline], [], [], BATCH_S)[0]) and not os.read(lifeline, 1)
        for _ in range(MAX_BEHIND_BYTES // READ_BYTES):  # then the others get their turn
            chunk = os.pread(log, READ_BYTES, offset)
            offset, read_bytes = offset + len(chunk), read_bytes + len(chunk)
            *lines, pending = (pending + chunk).split(b"\n")
            pending = pending[-READ_BYTES:]  # Zenoh ends its lines; this only bounds
            others = counter.feed(line.decode("utf-8", "replace") for line in lines)
            if pass_on and others:
                sys.stderr.write("".join(f"{line}\n" for line in others))
                sys.stderr.flush()
            if len(chunk) < READ_BYTES:
                break
        size = os.fstat(log).st_size
        if size - offset > MAX_BEHIND_BYTES:  # a flood: skip to now, estimate what was lost
            skipped_bytes += size - offset
            os.ftruncate(log, 0)
            offset, pending = 0, b""
        elif offset >= EMPTY_AT_BYTES and offset >= size:
            os.ftruncate(log, 0)  # lines appended since the read above are not counted
            offset = 0
        now = time.monotonic()
        if now >= due or ending:
            per_line = read_bytes / counter.lines if counter.lines else 250.0
            lost = round(skipped_bytes / per_line)
            sent, due = _send(counter, sent, lost, sink, final=ending), now + SNAPSHOT_S
        if ending:
            return


def _send(counter: RefusalCounter, sent: str, lost_lines: int, sink, final: bool) -> str:
    """Offer the counts to ``sink`` if they changed since ``sent``; the text offered last."""
    snapshot = {**counter.snapshot(), "lines": counter.lines}
    if lost_lines:
        snapshot["lost_lines"] = lost_lines
    text = json.dumps(snapshot)
    if text != sent or final:
        sink.offer(text + "\n", final)
    return text


class _Snapshots:
    """The reader's standard output, a pipe the parent reads only when it polls: a snapshot
    that finds the pipe full is dropped (each carries the whole counts, so the next one
    brings them up to date), never waited for, so the reader keeps reading Zenoh's log
    and the log file stays bounded; a line already begun is finished first. The final
    snapshot is written blocking: the parent reads it in :meth:`RefusalTap.close`."""

    def __init__(self, out) -> None:
        out.flush()
        self._out = out
        try:
            self._fd: int | None = out.fileno()
        except (AttributeError, OSError, ValueError):  # an in-memory stream: never full
            self._fd = None
        else:
            os.set_blocking(self._fd, False)
        self._partial = b""

    def offer(self, line: str, final: bool = False) -> None:
        if self._fd is None:
            self._out.write(line)
            return
        if final:
            os.set_blocking(self._fd, True)
        if self._partial:
            self._partial = self._write(self._partial)
            if self._partial and not final:
                return
        data = line.encode()
        rest = self._write(data)
        self._partial = b"" if rest == data and not final else rest

    def _write(self, data: bytes) -> bytes:
        """What of ``data`` the pipe did not take."""
        while data:
            try:
                n = os.write(self._fd, data)
            except BlockingIOError:
                return data
            data = data[n:]
        return data


if __name__ == "__main__":
    # the parent stops; stdin's end stops us: a SIGINT or SIGTERM sent to the parent's
    # process group (valter.children stops a child that way) must not end the count before
    # the parent takes its final counts
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    with contextlib.suppress(BrokenPipeError):
        read_counts(int(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3:] == ["--pass-on"])

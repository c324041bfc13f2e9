"""valter-emulator as a process on real ptys: start-up, the JSON line, the link, queries.

This module also holds the helpers the other process tests use: :class:`Emulator` (the
subprocess and its JSON events) and :class:`Host` (the host side of the wire, driven by
the shared :class:`valter.protocol.Link` and messages on the serial pty: the real codec).
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import select
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Callable
from pathlib import Path

import serial

from tests.alter_locations import LOCATIONS
from valter.protocol import (
    AlterData,
    CycleRequest,
    Link,
    LinkUp,
    LocationQuery,
    LocationReport,
    Message,
    MessageReceived,
    decode,
)
from valter.protocol.timing import budget

EMULATOR = [sys.executable, "-m", "emulator.cli"]
READY = (596.303, -150.05, 657.446, 90.0, 0.0, 0.0)  # the tool point at READY_JOINTS_DEG

ALTER_PROGRAM = (
    """\
.PROGRAM t()
{speed}    ALTON {mode}
    MOVES b
    ALTOFF
.END
"""
    + LOCATIONS
)
B = (646.30, -150.05, 657.45, 90.0, 0.0, 0.0)


def alter_program(mode: int = 3, speed: int | None = None) -> str:
    """The program ``t``: ALTON ``mode``, one straight move to :data:`B`, ALTOFF; at
    ``SPEED speed ALWAYS`` (percent) when given, a longer ALTER than the default speed's."""
    return ALTER_PROGRAM.format(
        mode=mode, speed="" if speed is None else f"    SPEED {speed} ALWAYS\n"
    )


def write_program(
    tmp_path: Path, mode: int = 3, text: str | None = None, *, speed: int | None = None
) -> Path:
    path = tmp_path / "t.v2"
    path.write_text(text if text is not None else alter_program(mode, speed))
    return path


class Emulator:
    """A running ``valter-emulator --pty --json-events``; events are read on a thread."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [*EMULATOR, "--pty", "--json-events", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = self.proc.stdout.readline()
        if not line:
            raise AssertionError(f"emulator did not start: {self.proc.stderr.read()}")
        self.info = json.loads(line)
        self.events: list[dict] = []
        self._queue: queue.Queue[dict | None] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self._queue.put(json.loads(line))
        self._queue.put(None)

    def drain(self) -> None:
        while True:
            try:
                event = self._queue.get_nowait()
            except queue.Empty:
                return
            if event is not None:
                self.events.append(event)

    def named(self, name: str) -> list[dict]:
        self.drain()
        return [e for e in self.events if e["event"] == name]

    def wait(self, timeout: float = 20.0) -> int:
        code = self.proc.wait(timeout)
        self._reader.join(5)
        self.drain()
        return code

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
        self.proc.stdout.close()
        self.proc.stderr.close()


Reply = Callable[[CycleRequest], AlterData | None]


def zero_reply(request: CycleRequest) -> AlterData:
    return AlterData(request.cycle & 0xFF)


class Host:
    """The host end of the serial pty: a DDCMP :class:`Link` on pyserial's descriptor.

    ``reply(request)`` gives the ALTER_DATA to answer each CYCLE_REQUEST with (None: no
    answer). Every decoded message is kept in :attr:`messages`, every byte read in
    :attr:`received`. ``path`` may be a symlink (``--pty-link``); with ``auto_reopen`` the
    host opens it again when the emulator closes the port, else it stops reading.
    """

    def __init__(
        self, path: str, baud: int = 19200, reply: Reply = zero_reply, auto_reopen: bool = False
    ) -> None:
        self.path, self.baud, self.reply, self.auto_reopen = path, baud, reply, auto_reopen
        self.messages: list[Message] = []
        self.received = bytearray()
        self.link_ups = 0
        self.hangups = 0
        self._t0 = time.monotonic()
        self._open()

    def _open(self) -> None:
        self.port = serial.Serial(self.path, self.baud, timeout=0)
        self.fd = self.port.fileno()
        self.link = Link(rep_timeout=budget(self.baud).rep_timeout_s)
        self.link.start(self.now())
        self._flush()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def _flush(self) -> None:
        data = self.link.data_to_send()
        if data and self.fd >= 0:
            # EIO: the emulator closed the pty; the next read counts the hang-up
            with contextlib.suppress(OSError):
                os.write(self.fd, data)

    def reopen(self) -> None:
        self.port.close()
        self._open()

    def send(self, message: Message) -> None:
        self.link.send(message.encode(), self.now())
        self._flush()

    def of(self, kind: type) -> list:
        return [m for m in self.messages if isinstance(m, kind)]

    def pump(self, timeout: float = 0.01) -> None:
        """Wait up to ``timeout`` for bytes, handle them, run the timers."""
        if self.fd < 0:
            time.sleep(timeout)
            return
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if ready:
            try:
                data = os.read(self.fd, 4096)
            except OSError:
                data = b""
            if not data:  # the emulator closed the port
                self.hangups += 1
                if not self.auto_reopen:
                    self.port.close()
                    self.fd = -1
                    return
                time.sleep(0.05)  # give the emulator time to move the link
                if os.path.exists(self.path):
                    self.reopen()
                else:  # the emulator has exited
                    self.port.close()
                    self.fd = -1
                return
            self.received += data
            for event in self.link.receive(data, self.now()):
                if isinstance(event, LinkUp):
                    self.link_ups += 1
                elif isinstance(event, MessageReceived):
                    message = decode(event.payload)
                    self.messages.append(message)
                    if isinstance(message, CycleRequest):
                        answer = self.reply(message)
                        if answer is not None:
                            self.link.send(answer.encode(), self.now())
        self.link.tick(self.now())
        self._flush()

    def run_until(self, done: Callable[[], bool], timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out; messages so far: {self.messages[-5:]}")
            self.pump()

    def close(self) -> None:
        if self.fd >= 0:
            self.port.close()


def run_session(emulator: Emulator, host: Host, timeout: float = 20.0) -> int:
    """Pump the host until the emulator exits; returns its exit code."""
    host.run_until(lambda: emulator.proc.poll() is not None, timeout)
    # the last bytes may still be in the pty
    for _ in range(5):
        host.pump(0.01)
    return emulator.wait()


def test_announces_ports_and_brings_the_link_up_raw_and_quiet(tmp_path):
    link = tmp_path / "serial"
    emulator = Emulator("--no-truth", "--clock", "lockstep", "--pty-link", str(link))
    try:
        info = emulator.info
        assert info["pid"] == emulator.proc.pid
        assert info["reply_lead"] == 1 and info["baud"] == 19200 and info["clock"] == "lockstep"
        assert os.path.realpath(link) == info["serial"]
        assert info["terminal"].startswith("/dev/") and info["terminal"] != info["serial"]
        host = Host(str(link))
        host.run_until(lambda: host.link.running and emulator.named("link_up"))
        attrs = termios.tcgetattr(host.fd)
        assert not attrs[3] & (termios.ECHO | termios.ICANON)  # raw, no echo
        host.send(LocationQuery())
        host.run_until(lambda: host.of(LocationReport))
        report = host.of(LocationReport)[0]
        got = (report.x, report.y, report.z, report.o, report.a, report.t)
        assert all(abs(g - r) < 0.01 for g, r in zip(got, READY, strict=True))
        assert report.joints == (0.0, 45.0, -180.0, 0.0, 45.0, 0.0)
        host.close()
    finally:
        emulator.stop()


def test_bad_usage_exits_2_with_a_message(tmp_path):
    cases = [
        ["--pty", "--baud", "1200"],
        ["--pty", "--execute", "x"],
        ["--pty", "--tool", "1,2,3"],
        ["--pty", "--no-truth", "--program", str(tmp_path / "missing.v2")],
        ["--pty", "--no-truth", "--realtime-priority", "100"],
        ["--pty", "--no-truth", "--cpus", "x"],
    ]
    for args in cases:
        done = subprocess.run([*EMULATOR, *args], capture_output=True, text=True, timeout=20)
        assert done.returncode == 2, args
        assert done.stderr.strip(), args
    bad = write_program(tmp_path, text=".PROGRAM t()\n    JUMP x\n.END\n")
    done = subprocess.run(
        [*EMULATOR, "--pty", "--no-truth", "--program", str(bad)],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert done.returncode == 2 and "line 2" in done.stderr


def test_refused_scheduling_exits_1_naming_the_cpu():
    done = subprocess.run(
        [*EMULATOR, "--pty", "--no-truth", "--cpus", "4095"],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert done.returncode == 1 and "CPU 4095 is not available" in done.stderr


def test_help_documents_clocks_faults_and_exit_codes():
    done = subprocess.run([*EMULATOR, "--help"], capture_output=True, text=True, timeout=20)
    assert done.returncode == 0
    for word in ("--clock", "lockstep", "--reopen-at", "--exit-when-done", "exit codes"):
        assert word in done.stdout


def test_a_socket_url_port_carries_the_link():
    import socket

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    url = f"socket://127.0.0.1:{server.getsockname()[1]}"
    proc = subprocess.Popen(
        [*EMULATOR, "--port", url, "--no-truth", "--json-events"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        conn, _ = server.accept()
        assert json.loads(proc.stdout.readline())["serial"] == url
        conn.settimeout(5)
        link = Link()
        link.start(0.0)
        conn.sendall(link.data_to_send())
        deadline = time.monotonic() + 10
        while not link.running:
            assert time.monotonic() < deadline
            link.receive(conn.recv(256), 0.0)
            conn.sendall(link.data_to_send())
        link.send(LocationQuery().encode(), 0.0)
        conn.sendall(link.data_to_send())
        reports = []
        while not reports:
            assert time.monotonic() < deadline
            for event in link.receive(conn.recv(256), 0.0):
                if isinstance(event, MessageReceived):
                    reports.append(decode(event.payload))
        assert isinstance(reports[0], LocationReport)
        proc.send_signal(2)
        assert proc.wait(10) == 0
        conn.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        server.close()

"""The rig of the gateway process tests: the real ``valter-gateway`` against a scripted
controller on a pty (the shared codec's Link on the master side) and real Zenoh sessions on
loopback (:class:`Controller`, :class:`Sensor`, the ``rig`` fixture), and helpers to start,
stop and replay it."""

from __future__ import annotations

import json
import os
import pty
import select
import signal
import socket
import subprocess
import sys
import time
import tty
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.program_pose import program_pose
from valter.bus import (
    free_port,
    loopback_config,
    open_session,
    sensor_key,
)
from valter.bus.payloads import UltrasoundSample
from valter.protocol import (
    AlterData,
    AlterMode,
    AlterStart,
    CycleRequest,
    Link,
    LinkUp,
    MessageReceived,
    decode,
)
from valter.recording import Recorder, Recording

REPORT, Q = program_pose(5)


class Controller:
    """The controller end of the line: a pty master driven by the shared Link (its link
    at ``link_path``, the port the gateway opens); :class:`SocketController` is the same
    on a TCP connection."""

    def __init__(self, link_path: Path) -> None:
        self.link_path = link_path
        self.open()

    def open(self) -> None:
        self.master, slave = pty.openpty()
        tty.setraw(self.master)
        tty.setraw(slave)
        self.slave_fd = slave
        if self.link_path.is_symlink():
            self.link_path.unlink()
        self.link_path.symlink_to(os.ttyname(slave))
        self.link = Link(rep_timeout=0.056)
        self.link.start(time.monotonic())
        self.inbox: list = []

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave_fd)

    def _read(self, timeout: float) -> bytes | None:
        """What the gateway sent within ``timeout`` s (b"": nothing), None if the line is
        gone (the gateway closed the pty)."""
        r, _, _ = select.select([self.master], [], [], timeout)
        try:
            return os.read(self.master, 4096) if r else b""
        except OSError:
            return None

    def _put(self, wire: bytes) -> None:
        os.write(self.master, wire)

    def pump(self, timeout: float = 0.02, corrupt: bool = False) -> list:
        events: list = []
        self._write(corrupt)
        data = self._read(timeout)
        if data is None:
            return events
        if data:
            events += self.link.receive(data, time.monotonic())
        events += self.link.tick(time.monotonic())
        self._write(False)
        return events

    def _write(self, corrupt: bool) -> None:
        wire = self.link.data_to_send()
        if wire:
            if corrupt:
                wire = wire[:-1] + bytes([wire[-1] ^ 0xFF])
            self._put(wire)

    def wait_up(self, timeout: float = 20.0, over: str = "") -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(isinstance(e, LinkUp) for e in self.pump(0.05)):
                return
        raise AssertionError(f"the gateway never brought the link up{over}")

    def send(self, message, corrupt: bool = False) -> None:
        self.link.send(message.encode(), time.monotonic())
        self._write(corrupt)

    def start_alter(self, mode: int = 3) -> None:
        self.send(AlterStart(AlterMode(mode)))
        self.send(REPORT)

    def request(self, cycle: int, corrupt: bool = False, timeout: float = 2.0) -> AlterData:
        first = (2 * cycle) % 6
        joints = tuple(Q[(first + i) % 6] for i in range(2))
        self.send(CycleRequest(cycle, first_joint=first, joints=joints), corrupt)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            reply = None
            for e in self.pump(0.01):  # the whole batch: an ERROR may follow the reply
                if isinstance(e, MessageReceived):
                    msg = decode(e.payload)
                    if reply is None and isinstance(msg, AlterData):
                        reply = msg
                    else:
                        self.inbox.append(msg)
            if reply is not None:
                return reply
        raise AssertionError(f"no ALTER_DATA for cycle {cycle}")

    def collect(self, seconds: float) -> list:
        """Messages received since the last call (those seen by :meth:`request` too)."""
        out, end = self.inbox, time.monotonic() + seconds
        self.inbox = []
        while time.monotonic() < end:
            out += [decode(e.payload) for e in self.pump(0.01) if isinstance(e, MessageReceived)]
        return out


class SocketController(Controller):
    """:class:`Controller` on ``conn``, a TCP connection to the gateway (a terminal
    server's line), its Link repeating after ``rep_timeout`` s."""

    def __init__(self, conn: socket.socket, rep_timeout: float) -> None:
        self.conn = conn
        self.link = Link(rep_timeout=rep_timeout)
        self.link.start(time.monotonic())
        self.inbox = []

    def _read(self, timeout: float) -> bytes:
        r, _, _ = select.select([self.conn], [], [], timeout)
        if not r:
            return b""
        data = self.conn.recv(4096)
        assert data, "the gateway closed the connection"
        return data

    def _put(self, wire: bytes) -> None:
        self.conn.sendall(wire)


class Sensor:
    """A Zenoh publisher of ultrasound samples on the gateway's sensor key."""

    def __init__(self, port: int) -> None:
        self.session = open_session(loopback_config(None, [port]))
        self.key = sensor_key("puma", "ultrasound", "ultrasound0")
        self.pub = self.session.declare_publisher(self.key)
        self.seq = 0

    def sample(self, standoff: float, *, cycle: int | None = None, mono_ns: int | None = None):
        self.seq += 1
        s = UltrasoundSample(
            robot="puma", id="ultrasound0", seq=self.seq, stamp_ns=time.time_ns(),
            mono_ns=time.monotonic_ns() if mono_ns is None else mono_ns, cycle=cycle,
            echo=True, standoff_mm=standoff, tof_us=2e3 * standoff / 1480, amplitude=1.0,
            tilt_deg=(0.0, 0.0), incidence_deg=0.0, sound_speed_m_s=1480.0,
        )  # fmt: skip
        self.pub.put(s.encode())

    def raw(self, data: bytes) -> None:
        self.pub.put(data)

    def close(self) -> None:
        self.session.close()


@pytest.fixture
def rig(tmp_path):
    zport = free_port()
    controller = Controller(tmp_path / "serial")
    record = tmp_path / "run.mcap"
    procs = []

    def start(*extra: str) -> subprocess.Popen:
        proc = subprocess.Popen(
            [
                sys.executable, "-m", "gateway.cli", "--port", str(controller.link_path),
                "--listen", f"tcp/127.0.0.1:{zport}", "--record", str(record),
                "--json-summary", "--reopen-max-s", "0.2", *extra,
            ],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        procs.append(proc)
        return proc

    yield controller, start, zport, record
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    controller.close()


def gateway_up(rig, *extra: str) -> subprocess.Popen:
    """The gateway started with ``extra``, its link up with the rig's controller."""
    controller, start, _zport, _record = rig
    gateway = start(*extra)
    controller.wait_up()
    return gateway


def gateway_and_sensor(rig, *extra: str) -> tuple[subprocess.Popen, Sensor]:
    """:func:`gateway_up`, and a :class:`Sensor` on its Zenoh port given 0.5 s to reach it
    (the Zenoh link between the two sessions)."""
    gateway = gateway_up(rig, *extra)
    sensor = Sensor(rig[2])  # on the rig's Zenoh port
    time.sleep(0.5)
    return gateway, sensor


def replay(record: Path, *flags: str) -> subprocess.CompletedProcess[str]:
    """``valter-gateway --replay RECORD FLAGS``, run to its end."""
    return subprocess.run(
        [sys.executable, "-m", "gateway.cli", "--replay", str(record), *flags],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def edited_copy(source: Recording, dest: Path, edit: Callable[[str, dict], dict | None]) -> Path:
    """``source`` written again at ``dest``: its schemas, and each message at its log time
    with the data ``edit(topic, data)`` returns (None: the message is left out)."""
    with Recorder(dest) as out:
        for topic, schema in source.schemas.items():
            out.register(topic, schema)
        for m in source.messages:
            data = edit(m.topic, m.data)
            if data is not None:
                out.write(m.topic, data, log_time_ns=m.log_time_ns)
    return dest


def stop_gateway(proc: subprocess.Popen, signalled: bool = False) -> tuple[int, dict]:
    if not signalled:
        proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=20)
    lines = [line for line in out.splitlines() if line.startswith("{")]
    return proc.returncode, (json.loads(lines[-1]) if lines else {"stderr": err})

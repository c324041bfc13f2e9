"""The transport over a terminal server: ``socket://`` (raw TCP; the gateway process
against a controller on a TCP socket this test listens on) and ``rfc2217://`` (telnet
with RFC 2217 port control, pyserial's server bridging to a pty), driven by the shared
Link."""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import subprocess
import sys

from tests.gateway_process_rig import SocketController
from tests.processes import running
from valter.bus import free_port
from valter.protocol import AlterMode


def _ten_cycles(conn: socket.socket, rep_timeout: float, what: str) -> list[int]:
    """Bring the link up over ``conn`` as the controller, start ALTER and send ten
    requests; the cycles the gateway's ALTER_DATA echoed, in order."""
    controller = SocketController(conn, rep_timeout)
    controller.wait_up(over=f" over {what}")
    controller.start_alter(AlterMode.CUMULATIVE)
    return [controller.request(cycle).cycle for cycle in range(1, 11)]


@contextlib.contextmanager
def _gateway(port: str, *extra: str):
    """The gateway process on ``port`` (a pyserial URL), killed if the test ends before
    :func:`_stopped` stopped it."""
    with running(
        [
            sys.executable, "-m", "gateway.cli", "--port", port,
            "--listen", f"tcp/127.0.0.1:{free_port()}", "--json-summary", *extra,
        ],
        stdout=subprocess.PIPE, text=True,
    ) as proc:  # fmt: skip
        yield proc


def _stopped(proc: subprocess.Popen) -> dict:
    """SIGTERM the gateway; it exits 0 and prints its JSON summary, returned."""
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0
    return json.loads(out.splitlines()[-1])


def test_socket_url_carries_the_session_and_reconnects():
    port = free_port()
    server = socket.create_server(("127.0.0.1", port))
    try:
        with _gateway(f"socket://127.0.0.1:{port}", "--reopen-max-s", "0.2") as gateway:
            for attempt in range(2):  # the second time after the "terminal server" dropped us
                server.settimeout(20)
                conn, _ = server.accept()
                echoes = _ten_cycles(conn, 0.056, "socket://")
                assert echoes == list(range(1, 11)), (attempt, echoes)
                if attempt == 0:
                    conn.close()  # the terminal server drops the TCP connection
            summary = _stopped(gateway)
    finally:
        server.close()
    assert summary["cycles"] == 20 and summary["sessions"] >= 1


class _Rfc2217Server:
    """A terminal server speaking RFC 2217 (pyserial's ``PortManager``, as its
    rfc2217_server example uses it) for one TCP client, bridged to the serial port at
    ``url`` (a ``socket://`` here: a pty refuses the modem-line ioctls PortManager makes)."""

    def __init__(self, url: str) -> None:
        import threading

        import serial
        import serial.rfc2217

        self.serial = serial.serial_for_url(url, do_not_open=True)
        self.serial.timeout = 0.05
        self.serial.open()
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.conn: socket.socket | None = None
        self._pump: threading.Thread | None = None
        self.alive = True
        self._rfc2217 = serial.rfc2217
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def write(self, data: bytes) -> None:  # PortManager sends its telnet answers here
        if self.conn is not None:
            self.conn.sendall(data)

    def _serve(self) -> None:
        import contextlib
        import threading

        import serial

        self.listener.settimeout(30)
        self.conn, _ = self.listener.accept()
        manager = self._rfc2217.PortManager(self.serial, self)

        def to_client() -> None:
            with contextlib.suppress(OSError, serial.SerialException):  # closed at the end
                while self.alive:
                    data = self.serial.read(self.serial.in_waiting or 1)
                    if data and self.alive:
                        self.conn.sendall(b"".join(manager.escape(data)))

        self._pump = threading.Thread(target=to_client, daemon=True)
        self._pump.start()
        with contextlib.suppress(OSError, serial.SerialException):
            while self.alive:
                data = self.conn.recv(1024)
                if not data:
                    break
                self.serial.write(b"".join(manager.filter(data)))

    def close(self) -> None:
        self.alive = False
        for closing in (self.conn, self.listener):
            if closing is not None:
                closing.close()
        for thread in (self._pump, self._thread):
            if thread is not None:
                thread.join(timeout=5)  # each stops within the line's 0.05 s read timeout
        self.serial.close()


def test_rfc2217_url_carries_the_session():
    """``rfc2217://`` (a terminal server exporting the controller's serial line): pyserial's
    client runs the telnet protocol on its own thread and the transport polls it."""
    line_port = free_port()
    line = socket.create_server(("127.0.0.1", line_port))
    server = _Rfc2217Server(f"socket://127.0.0.1:{line_port}")
    line.settimeout(20)
    conn, _ = line.accept()
    try:
        with _gateway(f"rfc2217://127.0.0.1:{server.port}") as gateway:
            echoes = _ten_cycles(conn, 0.1, "rfc2217://")
            assert echoes == list(range(1, 11))
            summary = _stopped(gateway)
    finally:
        server.close()
        conn.close()
        line.close()
    assert summary["cycles"] == 10

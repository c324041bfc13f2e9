"""valter.line from its docs: one Line interface, one class per URL kind, malformed URLs
refused as usage errors, absent devices as LineError (an OSError) to retry, devices opened
exclusively and raw pty paths never reopened (LineRefused), pty links that never replace a
file the process did not create, and the backoff between reopen attempts."""

from __future__ import annotations

import os
import select
import socket
import time

import pytest

from gateway.transport import Backoff
from valter.line import (
    ALLOWED,
    DeviceLine,
    LineError,
    LineRefused,
    LoopLine,
    OutputLine,
    PtyLine,
    SocketLine,
    open_line,
    parse_url,
)


@pytest.mark.parametrize(
    "url",
    [
        "bogus://x",
        "socket://localhost:notaport",
        "socket://localhost",
        "socket://localhost:0",
        "socket://localhost:70000",
        "rfc2217://:4001",
        "socket://host:4001/path",
        "loop://somewhere",
        "",
        "/dev/tty\x00S0",
    ],
)
def test_malformed_urls_are_value_errors_naming_the_url_and_the_allowed_forms(url: str) -> None:
    with pytest.raises(ValueError) as info:
        open_line(url)
    assert repr(url) in str(info.value) and ALLOWED in str(info.value)
    assert not isinstance(info.value, OSError)


def test_well_formed_urls_name_their_kind() -> None:
    kinds = {
        "/dev/ttyUSB0": "device",
        "socket://127.0.0.1:4001": "socket",
        "rfc2217://ts.example:2217": "rfc2217",
        "loop://": "loop",
        "pty://": "pty",
        "pty:///tmp/x": "pty",
    }
    for url, kind in kinds.items():
        assert parse_url(url).kind == kind


def test_an_absent_device_is_a_line_error_to_retry(tmp_path) -> None:
    with pytest.raises(LineError) as info:
        open_line(str(tmp_path / "nonexistent"))
    assert isinstance(info.value, OSError) and "nonexistent" in str(info.value)


def _read_until(line, want: bytes, timeout: float = 2.0) -> bytes:
    got = b""
    end = time.monotonic() + timeout
    while len(got) < len(want) and time.monotonic() < end:
        fd = line.fileno()
        if fd is not None:
            select.select([fd], [], [], 0.05)
        else:
            time.sleep(0.005)
        got += line.read()
    return got


def test_pty_and_its_slave_as_a_device_carry_bytes_both_ways_and_see_a_hangup() -> None:
    pty = open_line("pty://")
    assert isinstance(pty, PtyLine) and pty.path.startswith("/dev/pts/")
    device = open_line(pty.path, 19200)
    assert isinstance(device, DeviceLine) and device.fileno() is not None
    try:
        assert device.read() == b""  # nothing waiting: b"", never blocking
        assert device.write(b"host") == 4
        assert _read_until(pty, b"host") == b"host"
        assert pty.write(b"controller") == 10
        assert _read_until(device, b"controller") == b"controller"
        pty.close()  # the other end goes away
        with pytest.raises(LineError):
            select.select([device.fileno()], [], [], 1.0)
            device.read()
    finally:
        device.close()
        pty.close()


def test_a_device_is_opened_exclusively_and_a_raw_pty_path_is_never_reopened(tmp_path) -> None:
    """A second host on one port is refused (LineRefused), under any name of it; a raw
    /dev/pts/N that is gone or hung up is refused, a link to a pty and a device path are
    errors to retry (plain LineError)."""
    pty = PtyLine()
    link = tmp_path / "serial"
    link.symlink_to(pty.path)
    raw = open_line(pty.path)
    with pytest.raises(LineRefused, match="another process holds it"):
        open_line(str(link))
    raw.close()
    linked = open_line(str(link))  # free again
    hung = PtyLine()
    raw = open_line(hung.path)
    try:
        pty.close()
        hung.close()
        with pytest.raises(LineError) as info:
            select.select([linked.fileno()], [], [], 1.0)
            linked.read()
        assert not isinstance(info.value, LineRefused)
        with pytest.raises(LineRefused, match=r"pty number is reused.*--pty-link"):
            select.select([raw.fileno()], [], [], 1.0)
            raw.read()
    finally:
        linked.close()
        raw.close()
    with pytest.raises(LineRefused, match=r"/dev/pts/999999.*not retried.*--pty-link"):
        open_line("/dev/pts/999999")
    with pytest.raises(LineError) as info:
        open_line(str(link))  # dangling now: the emulator may move it to a new pty
    assert not isinstance(info.value, LineRefused)


def test_loop_url_echoes_and_never_raises_on_write() -> None:
    line = open_line("loop://")
    assert isinstance(line, LoopLine) and line.fileno() is None  # polled
    for _ in range(100):
        assert line.write(b"STRT") == 4
    assert _read_until(line, b"STRT" * 100) == b"STRT" * 100
    line.close()


def test_socket_url_reads_what_the_server_sends_and_sees_it_close() -> None:
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    line = open_line(f"socket://127.0.0.1:{port}")
    assert isinstance(line, SocketLine) and line.fileno() is not None
    conn, _ = server.accept()
    try:
        conn.sendall(b"hello")
        assert _read_until(line, b"hello") == b"hello"
        assert line.write(b"back") == 4
        assert conn.recv(16) == b"back"
        conn.close()
        with pytest.raises(LineError):
            for _ in range(100):
                select.select([line.fileno()], [], [], 0.05)
                line.read()
    finally:
        line.close()
        server.close()


def test_pty_link_never_replaces_a_file_it_did_not_create(tmp_path) -> None:
    # issue 11 defect 4: --pty-link EXISTING_FILE replaced the file, then deleted it
    precious = tmp_path / "precious"
    precious.write_text("keep me")
    with pytest.raises(ValueError, match="not a symlink"):
        PtyLine(precious)
    other = tmp_path / "other"
    other.symlink_to(precious)
    with pytest.raises(ValueError, match="not to a pty"):
        PtyLine(other)
    assert precious.read_text() == "keep me" and os.readlink(other) == str(precious)


def test_pty_link_follows_reopen_and_is_removed_at_close(tmp_path) -> None:
    link = tmp_path / "ttyV0"
    link.symlink_to("/dev/pts/999999")  # a stale link of an earlier run
    pty = PtyLine(link)
    first = pty.path
    assert os.readlink(link) == first
    second = pty.reopen()
    assert os.readlink(link) == second and pty.generation == 1
    pty.close()
    assert not link.exists() and not link.is_symlink()


def test_paced_output_hands_bytes_over_at_the_8n1_byte_time() -> None:
    pty = PtyLine()
    device = DeviceLine(pty.path, 19200)
    try:
        out = OutputLine(19200, paced=True)  # 10 bits / 19200 baud = 0.5208 ms a byte
        out.put(b"0123456789", release=0.0)
        out.pump(pty, now=0.0027)  # 5.2 byte times: the 5 bytes that crossed the line
        assert out.written == 5 and out.pending == 5
        out.pump(pty, now=0.0053)
        assert out.written == 10 and out.pending == 0
        assert _read_until(device, b"0123456789") == b"0123456789"
    finally:
        device.close()
        pty.close()


def test_backoff_doubles_to_its_cap_and_steps_are_reported_once() -> None:
    now = [0.0]
    backoff = Backoff(0.1, 1.0, clock=lambda: now[0])
    waits = [backoff.failed() for _ in range(7)]
    assert [w for w, _ in waits] == [0.1, 0.2, 0.4, 0.8, 1.0, 1.0, 1.0]
    assert [s for _, s in waits] == [True, True, True, True, True, False, False]
    backoff.opened()
    now[0] += 0.01
    assert backoff.lost() == (1.0, False)  # lost at once after opening: no spin
    backoff.opened()
    now[0] += 5.0
    assert backoff.lost() == (0.0, True)  # was up a while: reopen at once
    assert backoff.failed() == (0.1, True)


def test_a_pty_link_another_live_process_serves_is_refused(tmp_path) -> None:
    """docs: a pty link is never taken from another live process (two emulators, or two
    gateways with --port pty://LINK, on one path): the second was silently given the link
    and the first lost its controller. Once the first has gone, even by SIGKILL, the path
    is free again."""
    import subprocess
    import sys

    link = tmp_path / "serial"
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time; from valter.line import PtyLine; line = PtyLine(sys.argv[1]);"
         " print('up', flush=True); time.sleep(60)", str(link)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "up"
        first = os.readlink(link)
        with pytest.raises(ValueError, match="another live process"):
            PtyLine(link)
        with pytest.raises(ValueError, match="another live process"):
            open_line(f"pty://{link}")
        assert os.readlink(link) == first  # the live link was left alone
    finally:
        holder.kill()
        holder.wait()
    mine = PtyLine(link)  # its claim died with it; the link it left is stale
    assert os.readlink(link) == mine.path
    mine.close()
    again = PtyLine(link)  # closing released the claim
    again.close()

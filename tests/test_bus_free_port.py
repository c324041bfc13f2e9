"""valter.bus.free_port: a port it gave is not given again, by this process or another on
the machine, while the one it was meant for may still be starting (its docstring)."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from valter.bus import config, free_port


def test_a_port_it_gave_is_skipped_when_the_kernel_offers_it_again(monkeypatch) -> None:
    """The kernel may offer a just-probed port again (it is closed, so free); the second
    call must not hand it out a second time."""
    first = free_port()
    offers = iter([first, first, first])
    real = config._probe
    monkeypatch.setattr(config, "_probe", lambda host: next(offers, None) or real(host))
    second = free_port()
    assert second != first


def test_another_process_is_not_given_a_port_this_one_holds() -> None:
    port = free_port()
    child = (
        "import socket, sys\n"
        "s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)\n"
        f"try:\n    s.bind('\\0valter-port-{port}')\nexcept OSError:\n    sys.exit(3)\n"
    )
    assert subprocess.run([sys.executable, "-c", child], timeout=30).returncode == 3


def test_the_port_is_free_for_its_listener() -> None:
    port = free_port()
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", port))  # the reservation is not on the TCP port
        listener.listen()


def test_when_every_probe_is_held_it_says_so(monkeypatch) -> None:
    held = free_port()
    monkeypatch.setattr(config, "_probe", lambda host: held)
    with pytest.raises(OSError, match=r"no free TCP port on 127\.0\.0\.1"):
        free_port()

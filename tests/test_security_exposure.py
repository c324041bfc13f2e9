"""A gateway asked to listen where the network reaches it, without authentication, refuses
to start unless the operator says --insecure (issue 11; docs/security.md)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from valter.bus import session_config
from valter.security import exposure_problem, exposure_problem_of_config, init_keystore, is_loopback


@pytest.mark.parametrize(
    ("endpoint", "loopback"),
    [
        ("tcp/127.0.0.1:7447", True),
        ("tcp/127.3.4.5:7447", True),
        ("tcp/localhost:7447", True),
        ("tcp/[::1]:7447", True),
        ("unixsock-stream//tmp/z.sock", True),
        ("tcp/127.0.0.1:7447#iface=lo", True),
        ("tcp/0.0.0.0:7447", False),
        ("tcp/[::]:7447", False),
        ("tcp/192.168.1.10:7447", False),
        ("udp/10.0.0.1:7447", False),
        ("tls/robot-cell.example:7447", False),
        ("tcp/[fe80::1]:7447", False),
    ],
)
def test_loopback_endpoints(endpoint: str, loopback: bool) -> None:
    assert is_loopback(endpoint) is loopback


def test_loopback_listeners_need_no_authentication() -> None:
    assert exposure_problem(["tcp/127.0.0.1:7447"], None) is None
    assert exposure_problem([], None) is None  # connects only


def test_a_network_listener_without_authentication_is_a_problem() -> None:
    problem = exposure_problem(["tcp/0.0.0.0:7447"], None)
    assert problem is not None and "tcp/0.0.0.0:7447" in problem and "--insecure" in problem


def test_a_config_file_without_listen_endpoints_listens_everywhere() -> None:
    problem = exposure_problem([], {"mode": "peer"})
    assert problem is not None and "[::]" in problem


def test_what_counts_as_authenticated() -> None:
    usrpwd = {"transport": {"auth": {"usrpwd": {"dictionary_file": "/k/passwords.txt"}}}}
    mtls = {
        "transport": {"link": {"tls": {"enable_mtls": True, "root_ca_certificate": "/k/ca.pem"}}},
        "scouting": {"multicast": {"enabled": False}},  # else scouting opens it (below)
    }
    server_only = {"transport": {"link": {"tls": {"root_ca_certificate": "/k/ca.pem"}}}}
    assert exposure_problem(["tcp/0.0.0.0:7447"], usrpwd) is None
    assert exposure_problem(["tls/0.0.0.0:7447"], mtls) is None
    assert exposure_problem(["tcp/0.0.0.0:7447"], mtls) is not None  # mTLS guards tls links only
    assert exposure_problem(["tls/0.0.0.0:7447"], server_only) is not None
    per_mode = {"mode": "peer", "listen": {"endpoints": {"peer": ["tcp/10.1.1.1:1"]}}}
    assert exposure_problem([], per_mode) is not None


def test_multicast_scouting_without_user_password_is_a_problem() -> None:
    """Outsider finding 6: a loopback listener with multicast scouting on let a peer on the
    network find the gateway and put samples; multicast is on in Zenoh unless said off."""
    loopback = {"mode": "peer", "listen": {"endpoints": ["tcp/127.0.0.1:7447"]}}
    for scouting in ({"multicast": {"enabled": True}}, {}):
        problem = exposure_problem([], {**loopback, "scouting": scouting})
        assert problem is not None and "scouting/multicast/enabled" in problem
        assert "--insecure" in problem and "enabled: false" in problem
    off = {**loopback, "scouting": {"multicast": {"enabled": False}}}
    assert exposure_problem([], off) is None
    usrpwd = {"transport": {"auth": {"usrpwd": {"user": "gateway", "password": "p"}}}}
    assert exposure_problem([], {**loopback, **usrpwd}) is None
    mtls = {"transport": {"link": {"tls": {"enable_mtls": True, "root_ca_certificate": "/ca"}}}}
    assert exposure_problem([], {**loopback, **mtls}) is not None  # a scouted tcp locator


def test_gossip_over_an_unauthenticated_link_off_the_host_is_a_problem() -> None:
    def config(connect: str, gossip: bool = True, **extra) -> dict:
        return {
            "listen": {"endpoints": ["tcp/127.0.0.1:7447"]},
            "connect": {"endpoints": [connect]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": gossip}},
            **extra,
        }

    problem = exposure_problem([], config("tcp/10.0.0.5:7447"))
    assert problem is not None and "scouting/gossip/enabled" in problem
    assert "tcp/10.0.0.5:7447" in problem and "--insecure" in problem
    assert exposure_problem([], config("tcp/127.0.0.1:7448")) is None  # this host's peers
    assert exposure_problem([], config("tcp/10.0.0.5:7447", gossip=False)) is None
    tls = {"transport": {"link": {"tls": {"root_ca_certificate": "/k/ca.pem"}}}}
    assert exposure_problem([], config("tls/router.lan:7447", **tls)) is None
    login = {"transport": {"auth": {"usrpwd": {"user": "armA.gateway", "password": "p"}}}}
    assert exposure_problem([], config("tcp/router-host:7447", **login)) is None


def test_the_effective_session_config_is_checked(tmp_path: Path) -> None:
    """What Zenoh will open: the shipped configs with a network listener pass, Zenoh's
    defaults (a file without listen endpoints) and plain flags do not."""
    deployment = init_keystore(tmp_path / "k")
    for flavour, endpoint in (("tls", "tls/0.0.0.0:7447"), ("usrpwd", "tcp/0.0.0.0:7447")):
        config = session_config(deployment.zenoh_config("gateway", flavour), [endpoint])
        assert exposure_problem_of_config(config) is None
    bare = tmp_path / "bare.json5"
    bare.write_text("{mode: 'peer'}")
    assert "tcp/[::]:0" in exposure_problem_of_config(session_config(bare))
    assert exposure_problem_of_config(session_config(None, ["tcp/0.0.0.0:1"])) is not None
    assert exposure_problem_of_config(session_config(None, ["tcp/127.0.0.1:1"])) is None
    assert exposure_problem_of_config(session_config()) is None  # connects only
    # Zenoh's default for multicast scouting is on; valter's flag-only config says off
    quiet = tmp_path / "loopback.json5"
    quiet.write_text("{mode: 'peer', listen: {endpoints: ['tcp/127.0.0.1:1']}}")
    assert "multicast" in exposure_problem_of_config(session_config(quiet))
    remote = session_config(None, [], ["tcp/10.0.0.5:7447"])  # gossip on, as valter's default
    assert "gossip" in exposure_problem_of_config(remote)


def gateway(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gateway.cli", *argv],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def test_the_gateway_refuses_an_open_listener(tmp_path: Path) -> None:
    done = gateway(
        "--port", "/nonexistent-port", "--listen", "tcp/0.0.0.0:7447", "--duration-s", "1"
    )
    assert done.returncode == 2
    assert "without authentication" in done.stderr and "--insecure" in done.stderr
    assert "Traceback" not in done.stderr
    config = tmp_path / "open.json5"
    config.write_text(json.dumps({"mode": "peer"}))
    done = gateway(
        "--port", "/nonexistent-port", "--zenoh-config", str(config), "--duration-s", "1"
    )
    assert done.returncode == 2 and "without authentication" in done.stderr
    # outsider finding 6's config: loopback only, but multicast scouting on
    config.write_text(
        '{mode:"peer", listen:{endpoints:["tcp/127.0.0.1:17452"]}, '
        "scouting:{multicast:{enabled:true}}}"
    )
    done = gateway(
        "--port", "/nonexistent-port", "--zenoh-config", str(config), "--duration-s", "1"
    )  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert "scouting/multicast/enabled" in done.stderr and "--insecure" in done.stderr


def test_insecure_is_the_operators_explicit_choice() -> None:
    controller, port = os.openpty()  # a serial line no controller answers on
    try:
        done = gateway(
            "--port", os.ttyname(port), "--listen", "tcp/0.0.0.0:0", "--insecure",
            "--duration-s", "1",
        )  # fmt: skip
    finally:
        os.close(controller)
        os.close(port)
    assert done.returncode == 0, done.stderr
    assert "WARNING" in done.stderr and "without authentication" in done.stderr


def _catches(proc: subprocess.Popen, signum: int, within_s: float) -> bool:
    """Whether ``proc`` handles ``signum`` within ``within_s`` (its SigCgt mask in
    /proc/PID/status: the handler installed); False if it ended or never did."""
    deadline = time.monotonic() + within_s
    while proc.poll() is None and time.monotonic() < deadline:
        with open(f"/proc/{proc.pid}/status") as status:
            caught = next(int(line.split()[1], 16) for line in status if line.startswith("SigCgt:"))
        if caught >> (signum - 1) & 1:
            return True
        time.sleep(0.02)
    return False


def test_the_sensor_plugin_refuses_an_open_listener_too(tmp_path: Path) -> None:
    """An unauthenticated sensor listener would take ground truth from anyone, and the
    plugin would sign samples measured at a pose an attacker chose; multicast scouting
    opens it just the same."""
    plugin = [sys.executable, "-m", "valter.sensors.ultrasound"]
    scouting = tmp_path / "scouting.json5"
    scouting.write_text("{mode: 'peer', listen: {endpoints: ['tcp/127.0.0.1:0']}}")
    done = subprocess.run(
        [*plugin, "--zenoh-config", str(scouting)],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.returncode == 2 and "scouting/multicast/enabled" in done.stderr
    argv = [*plugin, "--listen", "tcp/0.0.0.0:0"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 2
    assert "without authentication" in done.stderr and "Traceback" not in done.stderr
    proc = subprocess.Popen([*argv, "--insecure"], stderr=subprocess.PIPE, text=True)
    try:
        # valter.sensors.plugin: a signal before the plugin has read its options ends it as
        # the default action does; on a loaded machine that took over 2 s (exit -15)
        assert _catches(proc, signal.SIGTERM, within_s=60.0), "never started"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err


@pytest.mark.parametrize("command", [["ros2", "--robot", "a"], ["view", "--live"]])
def test_the_ros2_bridge_and_the_live_view_apply_the_same_check(tmp_path, command) -> None:
    """They open Zenoh sessions of their own (valter ros2 takes samples it republishes to
    the gateway): a config file is checked like the gateway's, scouting included."""
    scouting = tmp_path / "scouting.json5"
    scouting.write_text("{mode: 'peer', listen: {endpoints: ['tcp/127.0.0.1:0']}}")
    done = subprocess.run(
        [sys.executable, "-m", "valter.cli", *command, "--zenoh-config", str(scouting)],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "scouting/multicast/enabled" in done.stderr and "--insecure" in done.stderr


def test_the_emulator_applies_it_to_its_truth_session(tmp_path: Path) -> None:
    """With gossip a peer let in through the emulator's session is passed on to the
    gateway's (issue 11, defect 1 was seen through the emulator's listener too)."""
    from emulator.cli import parse_args
    from emulator.setup import SetupError, build

    scouting = tmp_path / "scouting.json5"
    scouting.write_text("{mode: 'peer', listen: {endpoints: ['tcp/127.0.0.1:0']}}")
    for zenoh, words in (
        (["--zenoh-config", str(scouting)], "scouting/multicast/enabled"),
        (["--listen", "tcp/0.0.0.0:0"], "without authentication"),
    ):
        with pytest.raises(SetupError) as refused:
            build(parse_args(["--pty", *zenoh]))  # its ptys are closed again
        assert refused.value.exit_code == 2
        assert words in str(refused.value) and "--insecure" in str(refused.value)
    assert parse_args(["--pty", "--listen", "tcp/0.0.0.0:0", "--insecure"]).insecure

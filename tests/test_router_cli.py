"""`valter router` from the outside: usage errors are one line and exit 2, the generated
access control lets each user publish only its own keys, a port in use is exit 1."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import pytest

from valter.router import access_control, user_names


def run(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "valter.cli", "router", *argv],
                          capture_output=True, text=True, timeout=60)  # fmt: skip


def test_write_acl_names_every_user_and_only_its_keys(tmp_path):
    out = tmp_path / "acl.json"
    r = run("--arm", "a1", "--arm", "a2", "--sensor", "ultrasound/p", "--write-acl", str(out))
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    assert set(data["users"]) == {
        f"{a}.{role}" for a in ("a1", "a2")
        for role in ("emulator", "gateway", "ros2", "sensor.ultrasound.p")
    }  # fmt: skip
    acl = data["access_control"]
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {rule["id"]: rule for rule in acl["rules"]}
    probe = rules["a1_sensor_ultrasound_p"]
    assert probe["messages"] == ["put"] and probe["flows"] == ["ingress"]
    assert probe["key_exprs"] == [
        "valter/a1/sensor/ultrasound/p",
        "valter/a1/sensor/ultrasound/p/health",
    ]
    subject = {s["id"]: s for s in acl["subjects"]}
    policy = next(p for p in acl["policies"] if p["rules"] == ["a1_sensor_ultrasound_p"])
    assert subject[policy["subjects"][0]]["usernames"] == ["a1.sensor.ultrasound.p"]
    # no ingress put rule names another arm's key for a1's users
    for rule in acl["rules"]:
        if (
            "put" in rule["messages"]
            and rule["flows"] == ["ingress"]
            and rule["id"].startswith("a1_")
        ):
            assert all("a2" not in k for k in rule["key_exprs"]), rule
    assert access_control({"a1": [("ultrasound", "p")]})["rules"][0]["id"] == "a1_emulator"
    assert user_names("a1", []) == ["a1.emulator", "a1.gateway", "a1.ros2"]


@pytest.mark.parametrize(
    "argv, words",
    [
        ([], "--arm"),
        (["--arm", "a"], "--credentials"),
        (["--arm", "a b", "--insecure"], "robot"),
        (["--arm", "a", "--arm", "a", "--insecure"], "twice"),
        (["--arm", "a", "--sensor", "ultrasound", "--insecure"], "sensor id"),
        (["--arm", "a", "--listen", "nope", "--insecure"], "--listen"),
        (["--arm", "a", "--ros-domain", "300", "--insecure"], "0..232"),
    ],
)
def test_bad_usage_is_one_line_and_exit_2(argv, words):
    r = run(*argv)
    assert r.returncode == 2 and words in r.stderr and r.stderr.count("\n") == 1, r.stderr


def test_credentials_readable_by_others_or_missing_a_user_are_refused(tmp_path):
    creds = tmp_path / "users.txt"
    creds.write_text("a.emulator:x\n")
    creds.chmod(0o644)
    r = run("--arm", "a", "--credentials", str(creds))
    assert r.returncode == 2 and "0600" in r.stderr
    creds.chmod(0o600)
    r = run("--arm", "a", "--credentials", str(creds))
    assert r.returncode == 2 and "a.gateway" in r.stderr


def test_a_port_in_use_is_exit_1():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = run("--arm", "a", "--insecure", "--listen", f"tcp/127.0.0.1:{port}")
    assert r.returncode == 1 and "cannot start" in r.stderr


@pytest.fixture(scope="module")
def router_keys(tmp_path_factory):
    """The key store of arms a1 and a2 behind one router, and one of another CA that
    names the same roles (a stranger's, or a second site's)."""
    from valter.security.router_keys import init_router_keystore

    root = tmp_path_factory.mktemp("router-keys")
    port = _free_port()
    ours = init_router_keystore(root / "ours", ["a1", "a2"], ["ultrasound/p"],
                                router=f"tls/127.0.0.1:{port}")  # fmt: skip
    theirs = init_router_keystore(root / "theirs", ["a1", "a2"], ["ultrasound/p"],
                                  router=f"tls/127.0.0.1:{port}")  # fmt: skip
    return ours, theirs


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_keystore_certificates_name_each_process_and_the_acl_matches_them(router_keys, tmp_path):
    from valter.security.pki import common_name

    ours, _ = router_keys
    for user in ours.users():
        assert common_name((ours.role_dir(user) / "cert.pem").read_bytes()) == user
    out = tmp_path / "acl.json"
    r = run("--keystore", str(ours.root), "--write-acl", str(out))
    assert r.returncode == 0, r.stderr
    acl = json.loads(out.read_text())["access_control"]
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert subjects["user_a1_sensor_ultrasound_p"] == {
        "id": "user_a1_sensor_ultrasound_p", "cert_common_names": ["a1.sensor.ultrasound.p"],
    }  # fmt: skip
    assert all("usernames" not in s for s in acl["subjects"])
    # a gateway holds its own arm's sensors' keys only (and the ROS 2 bridge's); a
    # sensor, and the bridge, only its own
    keys = {u: json.loads(ours.sample_keys(u).read_text())["keys"]
            for u in ("a1.gateway", "a1.sensor.ultrasound.p", "a1.ros2")}  # fmt: skip
    probe, bridge = "valter/a1/sensor/ultrasound/p", "valter/a1/sensor/ultrasound/ros2-range"
    assert sorted(keys["a1.gateway"]) == [probe, bridge]
    assert list(keys["a1.sensor.ultrasound.p"]) == [probe]
    assert list(keys["a1.ros2"]) == [bridge]
    assert keys["a1.ros2"][bridge] == keys["a1.gateway"][bridge]
    assert not (ours.role_dir("a1.emulator") / "sample-keys.json").exists()


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--arm", "a1"], "--arm with --keystore"),
        (["--insecure"], "--insecure with --keystore"),
        (["--listen", "tcp/127.0.0.1:7447"], "tls/"),
    ],
)
def test_keystore_bad_usage_is_exit_2(router_keys, extra, words):
    ours, _ = router_keys
    r = run("--keystore", str(ours.root), *extra)
    assert r.returncode == 2 and words in r.stderr, r.stderr


def test_a_per_arm_keystore_is_not_a_router_keystore(tmp_path):
    from valter.security import init_keystore

    init_keystore(tmp_path / "k", "a1", ["ultrasound/p"])
    r = run("--keystore", str(tmp_path / "k"))
    assert r.returncode == 2 and "--arm" in r.stderr, r.stderr


def test_the_router_refuses_a_certificate_of_another_ca_with_a_known_name(router_keys):
    """A certificate whose common name is a1's probe but signed by another CA cannot
    connect; one of the key store's CA for a2's probe connects and may publish only on
    a2's key: its puts on a1's key never reach a subscriber of it. The router counts
    both (docs/security.md, "What Zenoh refused")."""
    import time

    import zenoh

    from valter.bus import config_from_file

    ours, theirs = router_keys
    proc = subprocess.Popen(
        [sys.executable, "-m", "valter.cli", "router", "--keystore", str(ours.root)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    sessions = []
    try:
        ready = json.loads(proc.stdout.readline() or "{}")
        assert ready.get("authentication") == "mtls", proc.stderr.read()
        seen: list[bytes] = []
        watcher = zenoh.open(config_from_file(ours.zenoh_config("a1.gateway")))
        sessions.append(watcher)
        watcher.declare_subscriber(
            "valter/*/sensor/ultrasound/p", lambda s: seen.append(s.payload.to_bytes())
        )
        with pytest.raises(zenoh.ZError, match="connect"):  # the TLS handshake fails
            sessions.append(
                zenoh.open(config_from_file(theirs.zenoh_config("a1.sensor.ultrasound.p")))
            )
        other_arm = zenoh.open(config_from_file(ours.zenoh_config("a2.sensor.ultrasound.p")))
        own = zenoh.open(config_from_file(ours.zenoh_config("a1.sensor.ultrasound.p")))
        sessions += [other_arm, own]
        time.sleep(1.0)
        assert len(list(other_arm.info.routers_zid())) == 1
        for _ in range(20):
            other_arm.put("valter/a1/sensor/ultrasound/p", b"other-arm")
            other_arm.put("valter/a2/sensor/ultrasound/p", b"other-arm-own")
            own.put("valter/a1/sensor/ultrasound/p", b"own")
            time.sleep(0.02)
        deadline = time.monotonic() + 5
        while seen.count(b"own") < 20 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        for session in sessions:
            session.close()
        proc.terminate()
        assert proc.wait(10) == 0
    assert seen.count(b"own") == 20 and seen.count(b"other-arm-own") == 20
    assert b"other-arm" not in seen
    # the router counted both refusals, each put once, named by key and certificate
    stopped = json.loads(proc.stdout.readline() or "{}")
    assert stopped.get("event") == "stopped", proc.stderr.read()
    refused = stopped["zenoh_refused"]
    assert refused["detail"]["acl_denied"] == {
        "put valter/a1/sensor/ultrasound/p from a2.sensor.ultrasound.p": 20
    }, refused
    handshakes = refused["detail"].get("tls_handshake_failed", {})
    assert handshakes.get("tls: received fatal alert: UnknownCA", 0) >= 1, refused


def test_the_ros2_identity_publishes_ros_topics_and_its_sample_but_no_other_valter_key():
    from valter.router import ROS2_SENSOR

    acl = access_control({"a1": [("ultrasound", "p")]}, ros_domains=[0, 7])
    ros2 = next(r for r in acl["rules"] if r["id"] == "a1_ros2")
    bridged = "valter/a1/sensor/" + "/".join(ROS2_SENSOR)
    assert ros2["key_exprs"] == ["0/a1/**", "7/a1/**", bridged, bridged + "/health"]
    assert not any(k.startswith("*") for r in acl["rules"] for k in r["key_exprs"])

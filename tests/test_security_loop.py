"""Issue 11's security test on the full loop (emulator, probe, gateway of ``valter demo``
with the shipped configuration from ``valter keys init``, lockstep clock, so the runs
are deterministic): an attacker publishing at 200 Hz a plausible but wrong sample
(standoff 35 mm where 20 is wanted, 5 degrees of tilt), tagged with the cycles to come
when it can read the ground truth, on the probe's key, connected to each process's
listener, has no effect on the corrections (the standoff error stays that of an
unattacked run, within noise):

- a session without credentials: refused by Zenoh's authentication (mutual TLS);
- a session with the operator's credentials: refused by Zenoh's access control;
- forged samples on the probe's own identity (its certificate but not its HMAC key) and
  replays of the probe's genuine signed samples, those recorded in an earlier run with
  the same keys and those of this run at once: refused by the gateway's HMAC check, and
  counted by reason in the gateway's summary.

The four attack one run together (each is told apart by what it is refused with), beside
an unattacked baseline: two demo runs instead of five.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import zenoh

from valter.bus import config_from_file, peer_config, sensor_key, truth_key
from valter.bus.payloads import UltrasoundSample
from valter.security import Deployment

ROBOT = "demo"
SENSOR = sensor_key(ROBOT, "ultrasound", "ultrasound0")
SENSOR_USER = "sensor.ultrasound.ultrasound0"
ATTACK_HZ = 200.0


def listeners(out: Path) -> list[str]:
    """The Zenoh endpoints the demo's processes listen on (from their command lines)."""
    found: list[str] = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = [a.decode() for a in (entry / "cmdline").read_bytes().split(b"\0") if a]
        except OSError:
            continue
        if any(str(out) in a for a in argv):
            found += [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--listen"]
    return sorted(set(found))


def bad_sample(seq: int, cycle: int) -> bytes:
    return UltrasoundSample(
        robot=ROBOT, id="ultrasound0", seq=seq, stamp_ns=time.time_ns(),
        mono_ns=time.monotonic_ns(), cycle=cycle, echo=True, standoff_mm=35.0, tof_us=46.7,
        amplitude=0.9, tilt_deg=(5.0, 5.0), incidence_deg=7.0, sound_speed_m_s=1500.0,
    ).encode()  # fmt: skip


class Attacker:
    """A session with ``config`` that connects to ``endpoints`` and runs ``kind``:
    ``capture`` only records the probe's signed samples; ``replayed`` puts each of ``old``
    again, and each sample of this run again at once; the others put :func:`bad_sample`."""

    def __init__(
        self, config: zenoh.Config, endpoints: list[str], kind: str, old: list = ()
    ) -> None:
        config.insert_json5("connect/endpoints", json.dumps(endpoints))
        config.insert_json5("listen/endpoints", "[]")
        self.session = zenoh.open(config)
        self.kind = kind
        self.sent = 0
        self.peers = 0  # the most peers its session had at once
        self.captured: list[tuple[bytes, bytes]] = []  # payload, attachment
        self.old = list(old)
        self.cycle = 0  # the latest ground-truth cycle seen (when it may read it)
        self._stop = threading.Event()
        self._subs = [self.session.declare_subscriber(truth_key(ROBOT), self._truth)]
        if kind in ("capture", "replayed"):
            self._subs.append(self.session.declare_subscriber(SENSOR, self._capture))
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _truth(self, sample: zenoh.Sample) -> None:
        self.cycle = json.loads(sample.payload.to_bytes())["cycle"]

    def _capture(self, sample: zenoh.Sample) -> None:
        if sample.attachment is not None:
            self.captured.append((sample.payload.to_bytes(), sample.attachment.to_bytes()))

    def _run(self) -> None:
        publisher = self.session.declare_publisher(SENSOR)
        forged_tag = b"VS1" + os.urandom(56)
        while not self._stop.wait(1.0 / ATTACK_HZ):
            if self.sent % 50 == 0:
                self.peers = max(self.peers, len(list(self.session.info.peers_zid())))
            if self.kind == "capture":
                continue
            if self.kind == "replayed":
                replays = [self.old[self.sent % len(self.old)]]  # an earlier run's: expired
                if self.captured:
                    replays.append(self.captured[-1])  # this run's, again at once: replayed
                for payload, attachment in replays:
                    publisher.put(payload, attachment=attachment)
                    self.sent += 1
                continue
            payload = bad_sample(self.sent, self.cycle + 1 + self.sent % 3)
            if self.kind == "forged" and self.sent % 2:
                publisher.put(payload, attachment=forged_tag)
            else:
                publisher.put(payload)
            self.sent += 1
        publisher.undeclare()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        for sub in self._subs:
            sub.undeclare()
        self.session.close()


@dataclass
class Run:
    """A demo's summary, and of each of its attackers (by kind): the most peers, the
    samples sent, the probe's signed samples it captured."""

    out: Path
    summary: dict
    peers: dict[str, int] = field(default_factory=dict)
    sent: dict[str, int] = field(default_factory=dict)
    captured: list = field(default_factory=list)


def _attacker(out: Path, endpoints: list[str], attack: str, old: list) -> Attacker:
    keys = Deployment.load(out / "keys")
    if attack == "no_credentials":
        config = peer_config()
        ca = keys.role_dir("operator") / "ca.pem"
        config.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(ca)))
    else:
        user = "operator" if attack == "acl" else SENSOR_USER
        config = config_from_file(keys.zenoh_config(user))
    return Attacker(config, endpoints, attack, old)


def run_demo(out: Path, attacks: tuple[str, ...], old: list = ()) -> Run:
    """A two-ring lockstep scan into ``out`` with one :class:`Attacker` of each kind in
    ``attacks`` at once (a key store already in ``out/keys`` is the demo's: it reuses it)."""
    demo = subprocess.Popen(
        [sys.executable, "-m", "valter.cli", "demo", "--rings", "2", "--clock", "lockstep",
         "--skip-uncorrected", "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    attackers: dict[str, Attacker] = {}
    try:
        deadline = time.monotonic() + 60
        while len(endpoints := listeners(out)) < 3:
            assert time.monotonic() < deadline and demo.poll() is None, demo.stderr.read()
            time.sleep(0.1)
        for attack in attacks:
            attackers[attack] = _attacker(out, endpoints, attack, old)
        _, err = demo.communicate(timeout=240)
        assert demo.returncode == 0, err
    finally:
        for attacker in attackers.values():
            attacker.stop()
        if demo.poll() is None:
            demo.kill()
    summary = json.loads((out / "summary.json").read_text())
    return Run(
        out, summary, {k: a.peers for k, a in attackers.items()},
        {k: a.sent for k, a in attackers.items()},
        [c for a in attackers.values() for c in a.captured],
    )  # fmt: skip


@pytest.fixture(scope="module")
def baseline(tmp_path_factory: pytest.TempPathFactory) -> Run:
    """The unattacked run; a passive listener on the probe's identity records its signed
    samples for a later replay (reading is allowed, and changes nothing)."""
    run = run_demo(tmp_path_factory.mktemp("baseline") / "out", ("capture",))
    assert run.summary["standoff_rms_mm_with_alter"] < 1.0 and len(run.captured) > 100
    assert run.summary["zenoh_refused"]["refused"] == {}, run.summary["zenoh_refused"]
    return run


@pytest.fixture(scope="module")
def attacked(tmp_path_factory: pytest.TempPathFactory, baseline: Run) -> Run:
    """One run under all four attacks at once (each is told apart by what it is refused
    with), with the baseline's keys, so its recorded samples carry good tags."""
    out = tmp_path_factory.mktemp("attacked") / "out"
    out.mkdir()
    shutil.copytree(baseline.out / "keys", out / "keys")
    return run_demo(out, ("no_credentials", "acl", "forged", "replayed"), baseline.captured)


def assert_unchanged(summary: dict, baseline: Run) -> None:
    """The corrections followed the real probe: the standoff error is that of the
    unattacked run within noise, and no attacker sample was taken."""
    baseline = baseline.summary
    for key in ("standoff_rms_mm_with_alter", "standoff_max_mm_with_alter"):
        assert abs(summary[key] - baseline[key]) <= 0.05, (key, summary, baseline)
    assert summary["cycles"] == baseline["cycles"]
    # the count varies by a few with the timing of the start (samples before ALTER); the
    # attackers' 200 Hz each would add hundreds
    assert summary["samples_accepted"] <= baseline["samples_accepted"] + 30


def test_all_four_attacks_at_once_have_no_effect(attacked: Run, baseline: Run) -> None:
    assert_unchanged(attacked.summary, baseline)
    # refused by Zenoh: the session without credentials and the operator's puts, and
    # nothing of the demo's own processes
    assert set(attacked.summary["zenoh_refused"]["refused"]) == {"no_credentials", "acl_denied"}


def test_a_session_without_credentials_has_no_effect(attacked: Run) -> None:
    assert attacked.peers["no_credentials"] == 0  # refused by every listener, kept trying
    assert attacked.sent["no_credentials"] > 100
    # the gateway's own listener refused its handshakes: counted and named
    zenoh = attacked.summary["zenoh_refused"]
    assert zenoh["refused"].get("no_credentials", 0) >= 1, zenoh
    assert zenoh["detail"]["no_credentials"].get("tls: peer sent no certificates"), zenoh


def test_credentials_without_the_right_to_the_key_have_no_effect(attacked: Run) -> None:
    # authenticated as the operator, denied by the ACL
    assert attacked.peers["acl"] >= 1 and attacked.sent["acl"] > 100
    # the gateway's access control dropped the operator's puts on the probe's key: counted
    # (a lower bound of what was sent: the attack starts before the gateway's link)
    zenoh = attacked.summary["zenoh_refused"]
    denied = zenoh["detail"]["acl_denied"].get(f"put {SENSOR} from operator", 0)
    assert zenoh["refused"]["acl_denied"] >= denied > 100, zenoh


def test_forged_samples_are_refused_and_counted(attacked: Run) -> None:
    # on the probe's own identity: through the ACL
    assert attacked.peers["forged"] >= 1 and attacked.sent["forged"] > 100
    rejected = attacked.summary["samples_rejected"]
    assert rejected["unsigned"] > 50 and rejected["bad_signature"] > 50, rejected


def test_replayed_samples_are_refused_and_counted(attacked: Run) -> None:
    """The baseline's keys, so its recorded samples carry good tags."""
    assert attacked.peers["replayed"] >= 1 and attacked.sent["replayed"] > 100
    rejected = attacked.summary["samples_rejected"]
    assert rejected["expired"] > 50 and rejected["replayed"] > 50, rejected

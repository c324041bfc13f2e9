"""Two arms, one Zenoh network: two lockstep ring scans at once (two emulators, two
probes, two gateways with distinct robot names) whose every process is a client of one
`valter router` with per-arm access control, once with user/password authentication and
once with the certificates of `valter keys init --arm` (mutual TLS, the router's subjects
matched by certificate common name, every sample signed and checked by its gateway). A
rogue session authenticated as arm B's probe (its password, or its certificate) publishes
forged samples on arm A's sensor key; the router refuses them, so arm A sees only its own
probe, and both arms meet their standoff figures; the router counts the refusals, names
the key and the rogue's user, and arm A's gateway brings them into its summary."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from valter.bus import UltrasoundEcho, UltrasoundSample, config_from_file, free_port, query_json
from valter.bus.refusal_tap import ROUTER_KEY
from valter.paths import BEAM_TOOL, Cylinder, circles_program
from valter.protocol.messages import AlterMode
from valter.router import client_config_text, user_names

BIN = Path(sys.executable).parent
ARMS = ("armA", "armB")
SENSOR = ("ultrasound", "probe")
OFFSET_MM = 3.0


def start(argv: list[str], log: Path, stdout=None) -> subprocess.Popen:
    return subprocess.Popen(
        argv, stdout=stdout if stdout is not None else open(log, "w"),
        stderr=open(log.with_suffix(".err"), "w"), text=True,
    )  # fmt: skip


def first_line(log: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> dict:
    """The first JSON line a process wrote to ``log`` (its stdout, kept whole for the
    failure report), waiting while it runs."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = log.read_text() if log.exists() else ""
        if "\n" in text:
            return json.loads(text.split("\n", 1)[0])
        assert proc.poll() is None, log.with_suffix(".err").read_text()
        time.sleep(0.05)
    raise AssertionError(f"{log.name}: no first line in {timeout_s:g} s")


@dataclass
class Network:
    """A running router and, per Zenoh user, a client config file; per role, the extra
    flags of its process (sample signing with certificates)."""

    endpoint: str
    configs: dict[str, Path]
    sign: bool

    def flags(self, arm: str, role: str) -> list[str]:
        if not self.sign:
            return []
        folder = self.configs[f"{arm}.{role}"].parent
        if role == "gateway":
            return ["--keystore", str(folder)]
        if role.startswith("sensor."):
            return ["--sample-key", str(folder / "sample-keys.json")]
        return []


def _usrpwd(tmp_path: Path) -> tuple[list[str], dict[str, Path], str]:
    users = {u: f"pw-{u}" for arm in ARMS for u in user_names(arm, [SENSOR])}
    credentials = tmp_path / "credentials.txt"
    credentials.write_text("".join(f"{u}:{p}\n" for u, p in users.items()))
    credentials.chmod(0o600)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    configs = {}
    for user, password in users.items():
        configs[user] = tmp_path / f"{user}.json5"
        configs[user].write_text(client_config_text(endpoint, user, password))
    argv = [*[a for arm in ARMS for a in ("--arm", arm)], "--sensor", "/".join(SENSOR),
            "--credentials", str(credentials), "--listen", endpoint]  # fmt: skip
    return argv, configs, endpoint


def _mtls(tmp_path: Path) -> tuple[list[str], dict[str, Path], str]:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    keys = tmp_path / "keys"
    r = subprocess.run(
        [sys.executable, "-m", "valter.cli", "keys", "init", str(keys), "--json",
         *[a for arm in ARMS for a in ("--arm", arm)], "--sensor", "/".join(SENSOR),
         "--router", endpoint],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    roles = json.loads(r.stdout)["roles"]
    configs = {u: Path(folder) / "zenoh.json5" for u, folder in roles.items() if u != "router"}
    return ["--keystore", str(keys)], configs, endpoint


@pytest.fixture(params=["usrpwd", "mtls"])
def router(request, tmp_path):
    """The router with user/password authentication, or with the certificates of
    `valter keys init --arm` (subjects by certificate common name, samples signed)."""
    argv, configs, endpoint = (_usrpwd if request.param == "usrpwd" else _mtls)(tmp_path)
    proc = subprocess.Popen(
        [sys.executable, "-m", "valter.cli", "router", *argv],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    ready = json.loads(proc.stdout.readline() or "{}")
    assert ready.get("event") == "ready", proc.stderr.read()
    assert ready["access_control"] and set(ready["users"]) == set(configs)
    assert ready["authentication"] == request.param
    yield Network(endpoint, configs, sign=request.param == "mtls")
    proc.terminate()
    assert proc.wait(10) == 0


def test_two_arms_scan_at_once_through_the_router_and_neither_takes_the_others_samples(
    tmp_path, router
):
    net = router
    nominal = Cylinder(base=(500.0, 150.0, 200.0), radius=40.0, height=200.0)
    scan = circles_program(
        nominal, rings=1, points_per_circle=36,
        alter_mode=int(AlterMode.CUMULATIVE | AlterMode.WORLD), name="RINGS",
    )  # fmt: skip
    program = tmp_path / scan.filename
    program.write_text(scan.text)
    tool = ",".join(f"{v:g}" for v in scan.tool.as_tuple())
    beam = ",".join(f"{v:g}" for v in BEAM_TOOL)
    workpiece = json.dumps(nominal.workpiece().to_dict())
    # an observer reading arm A's samples, and a rogue with arm B's probe credentials
    observer = zenoh.open(config_from_file(net.configs["armA.ros2"]))
    seen: queue.Queue[UltrasoundEcho] = queue.Queue()
    watch = observer.declare_subscriber(
        "valter/armA/sensor/*/*", lambda s: seen.put(UltrasoundEcho.decode(s.payload.to_bytes()))
    )
    own_key: queue.Queue[bytes] = queue.Queue()  # the rogue's own key: allowed, seen
    watch_own = observer.declare_subscriber(
        "valter/armB/sensor/ultrasound/probe/health", lambda s: own_key.put(s.payload.to_bytes())
    )
    rogue_user = "armB.sensor.ultrasound.probe"
    rogue = zenoh.open(config_from_file(net.configs[rogue_user]))
    stop_rogue = threading.Event()
    forged_puts = [0]

    def forge() -> None:
        seq = 10**12
        while not stop_rogue.is_set():
            if seq % 50 == 0:  # on its own key, allowed: shows the rogue is connected
                rogue.put("valter/armB/sensor/ultrasound/probe/health", b"rogue-marker")
            forged = UltrasoundSample(
                robot="armA", id="probe", seq=seq, stamp_ns=time.time_ns(),
                mono_ns=time.monotonic_ns(), cycle=None, echo=True, standoff_mm=60.0,
                tof_us=81.08, amplitude=1.0, tilt_deg=(20.0, -20.0), incidence_deg=28.0,
                sound_speed_m_s=1480.0,
            )  # fmt: skip
            rogue.put("valter/armA/sensor/ultrasound/probe", forged.encode())
            forged_puts[0] += 1
            seq += 1
            time.sleep(0.005)

    procs: list[subprocess.Popen] = []
    gateways: dict[str, subprocess.Popen] = {}
    emulators: dict[str, subprocess.Popen] = {}
    forger = threading.Thread(target=forge, daemon=True)
    try:
        for arm in ARMS:
            cfg = {role: net.configs[f"{arm}.{role}"] for role in ("emulator", "gateway")}
            cfg["sensor"] = net.configs[f"{arm}.sensor.{SENSOR[0]}.{SENSOR[1]}"]
            emu = start(
                [str(BIN / "valter-emulator"), "--pty", "--pty-link", str(tmp_path / f"{arm}.pty"),
                 "--clock", "lockstep",
                 "--program", str(program), "--execute", scan.name, f"--tool={tool}",
                 "--robot", arm, "--exit-when-done", "--json-events",
                 "--zenoh-config", str(cfg["emulator"])],
                tmp_path / f"{arm}-emulator.log",
            )  # fmt: skip
            procs.append(emu)
            emulators[arm] = emu
            info = first_line(tmp_path / f"{arm}-emulator.log", emu)
            procs.append(start(
                [str(BIN / "valter-sensor-ultrasound"), "--robot", arm, "--id", SENSOR[1],
                 "--trigger", "truth", "--workpiece", workpiece,
                 "--offset", f"{OFFSET_MM:g},0,0", f"--beam-dir={beam}",
                 "--noise-mm", "0.02", "--seed", "1", "--zenoh-config", str(cfg["sensor"]),
                 *net.flags(arm, f"sensor.{SENSOR[0]}.{SENSOR[1]}")],
                tmp_path / f"{arm}-probe.log",
            ))  # fmt: skip
            emulators[arm].serial = info["link"] or info["serial"]
        forger.start()
        time.sleep(1.5)  # subscriptions through the router before cycles start
        for arm in ARMS:
            gw = start(
                [str(BIN / "valter-gateway"), "--port", emulators[arm].serial,
                 "--clock", "lockstep", "--robot", arm, f"--beam-tool={beam}",
                 "--sources", "/".join(SENSOR), "--json-summary",
                 "--zenoh-config", str(net.configs[f"{arm}.gateway"]),
                 *net.flags(arm, "gateway")],
                tmp_path / f"{arm}-gateway.log", stdout=subprocess.PIPE,
            )  # fmt: skip
            procs.append(gw)
            gateways[arm] = gw
        for arm in ARMS:
            assert emulators[arm].wait(240) == 0, (tmp_path / f"{arm}-emulator.err").read_text()
        summaries = {}
        # the router counted its refusals of the rogue's puts, named by key and user
        router_counts = query_json(observer, ROUTER_KEY)
        for arm in ARMS:
            gateways[arm].terminate()
            out, _ = gateways[arm].communicate(timeout=30)
            lines = [ln for ln in out.splitlines() if ln.startswith("{")]
            assert lines, (tmp_path / f"{arm}-gateway.err").read_text()[-2000:]
            summaries[arm] = json.loads(lines[-1])
    finally:
        stop_rogue.set()
        if forger.is_alive():
            forger.join(5)
        for p in procs:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
        watch.undeclare()
        watch_own.undeclare()
        observer.close()
        rogue.close()
    samples = []
    while not seen.empty():
        samples.append(seen.get())
    assert samples, "the observer saw none of arm A's samples"
    assert all(s.robot == "armA" and s.seq < 10**12 for s in samples)  # no forged one passed
    assert own_key.get(timeout=1) == b"rogue-marker"  # the rogue was connected and heard
    assert len(router_counts) == 1, router_counts
    denied = router_counts[0]["detail"]["acl_denied"]
    rogue_puts = denied.get(f"put valter/armA/sensor/ultrasound/probe from {rogue_user}", 0)
    assert 0 < rogue_puts <= forged_puts[0], (denied, forged_puts)
    # and arm A's gateway brought the router's counts into its summary
    routers = summaries["armA"]["zenoh_refused"]["routers"]
    assert [r["zid"] for r in routers] == [router_counts[0]["zid"]]
    assert routers[0]["refused"]["acl_denied"] >= router_counts[0]["refused"]["acl_denied"]
    for arm, summary in summaries.items():
        if summary["misses"]:  # lockstep: a reply late in virtual time, or none in the grace
            events = (tmp_path / f"{arm}-emulator.log").read_text().splitlines()
            logs = "\n".join(
                [f"--- {p.name}\n{p.read_text(errors='replace')[-3000:]}"
                 for p in sorted(tmp_path.glob(f"{arm}-*.err"))]
                + ["--- the emulator's events (late_reply, reply_missed say which cycle)",
                   *events[-60:]]
            )  # fmt: skip
            pytest.fail(f"{arm}: {summary['misses']} missed\n{json.dumps(summary)}\n{logs}")
        assert summary["cycles"] > 100, (arm, summary)
        # each gateway corrected its own 3 mm offset from its own probe
        assert summary["samples_accepted"] >= summary["cycles"] - 5, (arm, summary)
        assert summary["standoff_rms_mm_settled"] < 0.5, (arm, summary)
    # same scan, seed and offset, lockstep: the attacked arm A does what B does (a forged
    # 60 mm, 20 degree sample taken even once moves the figures by millimetres)
    a, b = summaries["armA"], summaries["armB"]
    assert a["cycles"] == b["cycles"]
    assert abs(a["standoff_rms_mm"] - b["standoff_rms_mm"]) < 0.02
    assert abs(a["standoff_max_mm"] - b["standoff_max_mm"]) < 0.1

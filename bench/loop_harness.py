"""The full loop as separate processes, for the fault matrix and the soak.

``valter-emulator`` (pty, lockstep or wall clock), ``valter-sensor-ultrasound`` and
``valter-gateway`` (recording on), joined by loopback Zenoh peer sessions, exactly as
``valter demo`` wires them. Between the emulator's pty and the gateway sits a
:class:`FaultyLine`: a relay over a second pty that can flip bits at a bit error rate, drop
bytes and insert garbage bursts in either direction, so line faults are injected outside
both processes, as a bad cable would. The harness keeps its own Zenoh session for
impostor publishers and reads what each side reported: the emulator's JSON events (the
controller's view: ``reply_missed``, errors, its summary) and the gateway's JSON summary.
"""

from __future__ import annotations

import collections
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bench.faulty_line import FaultyLine
from bench.loop_run import RECORDING_LOSS_S, LoopRun, LoopSpec
from valter.bus import free_port
from valter.children import Children
from valter.paths import Cylinder, ScanProgram, circles_program

BIN = Path(sys.executable).parent
ROBOT = "puma"
SENSOR_KEY = f"valter/{ROBOT}/sensor/ultrasound/ultrasound0"
CYLINDER = Cylinder()
WORKPIECE = json.dumps(CYLINDER.workpiece().to_dict())


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def _raw(sample) -> tuple[bytes, bytes | None]:
    attachment = sample.attachment
    return sample.payload.to_bytes(), None if attachment is None else attachment.to_bytes()


def repeated(text: str, times: int) -> str:
    """The program ``text`` with its scan (from APPRO to DEPARTS) in ``FOR i = 1 TO times``."""
    if times <= 1:
        return text
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.strip().startswith("APPRO "))
    end = next(i for i, ln in enumerate(lines) if ln.strip().startswith("DEPARTS "))
    body = ["    " + ln for ln in lines[start : end + 1]]
    return (
        "\n".join(
            [*lines[:start], f"    FOR i = 1 TO {times}", *body, "    END", *lines[end + 1 :]]
        )
        + "\n"
    )


def run_keys(folder: Path) -> tuple[Path, Path]:
    """A key store made in ``folder`` for one run: the probe's HMAC key file and the
    gateway's role folder."""
    from valter.security.keystore import init_keystore

    keys = init_keystore(folder, ROBOT, ["ultrasound/ultrasound0"])
    return keys.sample_keys("sensor.ultrasound.ultrasound0"), keys.role_dir("gateway")


def emulator_argv(
    s: LoopSpec, program: ScanProgram, program_file: Path, link: Path, ports: dict[str, int]
) -> list[str]:
    """The emulator of a run: ``program`` from ``program_file``, its pty behind ``link``."""
    tool = ",".join(f"{v:g}" for v in program.tool.as_tuple())
    return [
        # the gateway opens the link's name, not /dev/pts/N: once this emulator is
        # gone the kernel gives its number to the next pty, another run's
        str(BIN / "valter-emulator"), "--pty", "--pty-link", str(link), "--clock", s.clock,
        "--program", str(program_file), "--execute", program.name, f"--tool={tool}",
        "--no-wrist-limits", "--robot", ROBOT, "--exit-when-done", "--json-events",
        "--listen", endpoint(ports["emulator"]), *s.emulator_args,
    ]  # fmt: skip


def sensor_argv(s: LoopSpec, ports: dict[str, int], keys: tuple[str, ...]) -> list[str]:
    """The ultrasound plugin of a run, its true cylinder 3 mm from the nominal one in WORLD
    X and tilted 1 degree about WORLD Y, signing with ``keys`` (its key flags, or none)."""
    return [
        str(BIN / "valter-sensor-ultrasound"), "--robot", ROBOT,
        "--connect", endpoint(ports["emulator"]), "--listen", endpoint(ports["sensor"]),
        "--workpiece", WORKPIECE, "--offset", "3,0,0", "--tilt", "0,1", "--beam-dir=-1,0,0",
        *keys, "--connect", endpoint(ports["harness"]), *s.sensor_args,
    ]  # fmt: skip


def gateway_argv(
    s: LoopSpec, ports: dict[str, int], port: str, recording: Path, keys: tuple[str, ...]
) -> list[str]:
    """The gateway of a run on serial ``port``, recording to ``recording``, verifying with
    ``keys`` (its key store flag, or none)."""
    return [
        sys.executable, "-m", "gateway.cli", "--port", port, "--clock", s.clock,
        "--robot", ROBOT, "--connect", endpoint(ports["emulator"]),
        "--connect", endpoint(ports["sensor"]), "--listen", endpoint(ports["gateway"]),
        "--record", str(recording), "--json-summary", *keys,
        "--connect", endpoint(ports["harness"]), *s.gateway_args,
    ]  # fmt: skip


class Loop:
    """Starts the three processes (and the relay) for ``spec`` in ``tmp``; :meth:`finish`
    waits for the program's end and collects a :class:`LoopRun`. Use as a context manager:
    every process is stopped on exit, whatever happened."""

    def __init__(self, spec: LoopSpec, tmp: Path, name: str = "run") -> None:
        self.spec = spec
        self.tmp = tmp
        self.name = name
        self.procs: dict[str, subprocess.Popen] = {}  # the latest process of each name
        self.starts: dict[str, int] = {}  # processes of each name started so far
        self._children = Children(tmp, grace_s=10.0)
        self.events: list[dict[str, Any]] = []
        self.cycle = 0
        self.line: FaultyLine | None = None
        self.recording = tmp / f"{name}.mcap"
        self.recordings = [self.recording]
        self.ports = {
            "emulator": free_port(), "sensor": free_port(), "gateway": free_port(),
            "harness": free_port(),
        }  # fmt: skip
        self._reader: threading.Thread | None = None
        self.probe_samples: collections.deque[tuple[bytes, bytes | None]] = collections.deque(
            maxlen=4096
        )
        self._zenoh = None
        self._probe_sub = None
        self._answered: Arrivals | None = None  # the gateway's per-cycle telemetry
        self.must_hold: dict[Path, int] = {}
        self.notes: list[str] = []  # what the harness did to the run, for the table
        self.sensor_key_file: Path | None = None  # the probe's HMAC keys, when signed

    # --- start ---------------------------------------------------------------------------
    def start(self) -> Loop:
        s = self.spec
        program = circles_program(
            CYLINDER, rings=s.rings, points_per_circle=s.points, alter_mode=3, speed=s.speed
        )
        program_file = self.tmp / f"{self.name}.v2"
        program_file.write_text(repeated(program.text, s.repeat))
        self._listen()
        link = self.tmp / f"{self.name}.pty"
        emulator = self._spawn(
            "emulator", emulator_argv(s, program, program_file, link, self.ports),
            stdout=subprocess.PIPE,
        )  # fmt: skip
        assert emulator.stdout is not None
        first = json.loads(emulator.stdout.readline() or "{}")
        serial = first.get("link") or first.get("serial")
        if not serial:
            raise RuntimeError(f"the emulator did not announce its port: {first}")
        self._reader = threading.Thread(target=self._read_events, daemon=True)
        self._reader.start()
        port = serial
        if s.relay:
            self.line = FaultyLine(first.get("serial") or serial)
            port = self.line.host_path
        sensor_keys: tuple[str, ...] = ()
        gateway_keys: tuple[str, ...] = ()
        if s.signed:
            self.sensor_key_file, gateway_store = run_keys(self.tmp / f"{self.name}-keys")
            sensor_keys = ("--sample-key", str(self.sensor_key_file))
            gateway_keys = ("--keystore", str(gateway_store))
        self._spawn("sensor", sensor_argv(s, self.ports, sensor_keys))
        gateway = gateway_argv(s, self.ports, port, self.recording, gateway_keys)
        self._spawn("gateway", gateway, stdout=subprocess.PIPE)
        return self

    def _listen(self) -> None:
        """The harness's own Zenoh session, listening before the probe and the gateway start
        (both connect to it), so it sees the probe's samples and the gateway's telemetry from
        the first: in lockstep the scan may be over before a late subscriber sees one."""
        from valter.bus import cycle_key, loopback_config, open_session

        self._zenoh = open_session(loopback_config(listen_port=self.ports["harness"]))
        self._probe_sub = self._zenoh.declare_subscriber(
            SENSOR_KEY, lambda sample: self.probe_samples.append(_raw(sample))
        )
        self._answered = Arrivals(self._zenoh, cycle_key(ROBOT))

    def latest_probe_samples(self, timeout_s: float = 5.0) -> list[tuple[bytes, bytes | None]]:
        """The probe's samples seen so far (payload and attachment; at most the last 4096),
        waiting for one."""
        deadline = time.monotonic() + timeout_s
        while not self.probe_samples and time.monotonic() < deadline:
            time.sleep(0.01)
        return list(self.probe_samples)

    def _spawn(self, name: str, argv: list[str], stdout: int | None = None) -> subprocess.Popen:
        """Start ``name``, logging to ``tmp/<run>-<name>.log`` (a restart to
        ``<run>-<name>-2.log``, so the first's log stays; :class:`valter.children.Children`:
        it dies with this process, and :meth:`close` stops it)."""
        self.starts[name] = self.starts.get(name, 0) + 1
        proc = self._children.start(self._log_name(name), argv, stdout)
        self.procs[name] = proc
        return proc

    def _log_name(self, name: str) -> str:
        """The log of the latest ``name`` started: ``<run>-<name>``, ``<run>-<name>-2``..."""
        n = self.starts[name]
        return f"{self.name}-{name}" + ("" if n == 1 else f"-{n}")

    def _read_events(self) -> None:
        stdout = self.procs["emulator"].stdout
        assert stdout is not None
        for line in stdout:
            try:
                event = json.loads(line)
            except ValueError:
                continue
            event["seen_s"] = time.monotonic()  # cycle numbers restart with the emulator
            self.events.append(event)
            self.cycle = max(self.cycle, int(event.get("cycle") or 0))

    # --- during the run ------------------------------------------------------------------
    def wait_for_alter_cycles(self, cycles: int, timeout_s: float = 60.0) -> bool:
        """Wait until the gateway has answered ``cycles`` ALTER cycles (its per-cycle
        telemetry, counted by the harness's subscriber since the gateway started)."""
        assert self._answered is not None, "start() first"
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._answered.count >= cycles:
                return True
            if self.procs["emulator"].poll() is not None:
                return False
            time.sleep(0.005)
        return False

    def pause(self, name: str, seconds: float) -> None:
        """SIGSTOP ``name`` for ``seconds``, then SIGCONT."""
        proc = self.procs[name]
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(seconds)
        os.kill(proc.pid, signal.SIGCONT)

    def kill(self, name: str) -> None:
        """SIGKILL ``name``; for the gateway, note the cycles its recording must hold."""
        proc = self.procs[name]
        if proc.poll() is None:
            proc.kill()
            killed_ns = time.time_ns()
            proc.wait(timeout=10)
            answered = self._answered.count if self._answered is not None else "?"
            self.notes.append(f"{name} SIGKILLed after {answered} answered cycles")
            if name == "gateway" and self._answered is not None:
                cut = killed_ns - int(RECORDING_LOSS_S * 1e9)
                self.must_hold[self.recording] = self._answered.before(cut)

    def restart_emulator(self) -> None:
        """Start the emulator again with the same arguments (a new pty, re-targeted by the
        relay, so the gateway's port path does not change)."""
        old = self.procs["emulator"]
        emulator = self._spawn("emulator", list(old.args), stdout=subprocess.PIPE)
        assert emulator.stdout is not None
        first = json.loads(emulator.stdout.readline() or "{}")
        if self.line is not None and first.get("serial"):
            self.line.retarget(first["serial"])
        self._reader = threading.Thread(target=self._read_events, daemon=True)
        self._reader.start()
        self.notes.append("emulator restarted")

    def restart_gateway(self, *extra: str) -> None:
        """Start the gateway again (same port, same recording file name + ``-2``)."""
        old = self.procs["gateway"]
        port = self.line.host_path if self.line is not None else None
        argv = list(old.args)
        if port is None:
            port = argv[argv.index("--port") + 1]
        self.recording = self.recording.with_name(self.recording.stem + "-2.mcap")
        self.recordings.append(self.recording)
        argv[argv.index("--record") + 1] = str(self.recording)
        self._spawn("gateway", [*argv, *extra], stdout=subprocess.PIPE)
        self.notes.append("restarted (the summary is the new gateway's)")

    # --- end -----------------------------------------------------------------------------
    def finish(self, notes: Callable[[], list[str]] | None = None) -> LoopRun:
        emulator = self.procs["emulator"]
        if not self._wait_for_the_program(emulator):
            emulator.send_signal(signal.SIGTERM)
            emulator.wait(timeout=10)
        if self._reader is not None:
            self._reader.join(timeout=5)
        gateway = self.procs["gateway"]
        if gateway.poll() is None:
            gateway.send_signal(signal.SIGTERM)
        try:
            out, _ = gateway.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            gateway.kill()
            out, _ = gateway.communicate()
        lines = [ln for ln in (out or "").splitlines() if ln.startswith("{")]
        summary = json.loads(lines[-1]) if lines else None
        emu_summary = next((e for e in reversed(self.events) if e.get("event") == "summary"), None)
        line = self.line.report() if self.line is not None else {}
        return LoopRun(
            summary=summary,
            events=list(self.events),
            emulator_summary=emu_summary,
            recording=self.recording,
            recordings=list(self.recordings),
            must_hold=dict(self.must_hold),
            line=line,
            exit_codes={n: p.poll() for n, p in self.procs.items()},
            exit_reasons=self._exit_reasons(),
            notes=[*self.notes, *(notes() if notes else [])],
        )

    def _wait_for_the_program(self, emulator: subprocess.Popen) -> bool:
        """Wait up to the spec's time-out for the emulator's program to end; False at the
        time-out, or as soon as the gateway has failed (it exited with an error: nobody
        answers the controller, which would wait out the time-out for nothing)."""
        deadline = time.monotonic() + self.spec.timeout_s
        while time.monotonic() < deadline:
            try:
                emulator.wait(timeout=0.5)
                return True
            except subprocess.TimeoutExpired:
                code = self.procs["gateway"].poll()
                if code is not None and code > 0:
                    return False
        return False

    def _exit_reasons(self) -> dict[str, str]:
        reasons = {}
        for name, proc in self.procs.items():
            if proc.poll() not in (0, None):
                tail = self._children.log_tail(self._log_name(name), 30)
                lines = [ln for ln in tail.splitlines() if ln.strip()]
                if lines:
                    reasons[name] = lines[-1][:400]
        return reasons

    def close(self) -> None:
        self._children.stop()
        if self.line is not None:
            self.line.close()
        if self._probe_sub is not None:
            self._probe_sub.undeclare()
        if self._answered is not None:
            self._answered.close()
        if self._zenoh is not None:
            self._zenoh.close()

    def __enter__(self) -> Loop:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()


class Arrivals:
    """Counts the samples on ``key`` the harness's ``session`` receives, keeping the
    arrival times (wall clock, ns) of the latest ``keep``, so :meth:`before` can tell how
    many had arrived by a recent moment. Zenoh calls back on its own threads."""

    def __init__(self, session, key: str, keep: int = 8192) -> None:
        self.count = 0
        self._recent: collections.deque[int] = collections.deque(maxlen=keep)
        self._lock = threading.Lock()
        self._closed = False
        self._subscriber = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, _sample) -> None:
        with self._lock:
            self.count += 1
            self._recent.append(time.time_ns())

    def before(self, t_ns: int) -> int:
        """Samples that had arrived by ``t_ns`` (exact while ``t_ns`` is within the kept
        window; earlier, a lower bound)."""
        with self._lock:
            return self.count - sum(1 for t in self._recent if t > t_ns)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._subscriber.undeclare()

"""What the wall-clock gateway benchmarks share: the real-time scheduling they run under,
starting and stopping the processes (pinning them, waiting for a listener), and a steady
ultrasound sensor."""

from __future__ import annotations

import json
import os
import resource
import socket
import subprocess
import sys
import time
from pathlib import Path

#: SCHED_FIFO priority of the gateway's loop thread when this user may set it
RT_PRIORITY = 50
#: where this interpreter's console scripts are (valter-emulator, valter-sensor-ultrasound)
BIN = Path(sys.executable).parent


def realtime_flags() -> list[str]:
    """``--realtime-priority`` for the gateway when SCHED_FIFO is allowed here (root or an
    rtprio limit), else none: the table says which scheduler the figures were taken with."""
    allowed = os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= RT_PRIORITY
    return ["--realtime-priority", str(RT_PRIORITY)] if allowed else []


def scheduler(flags: list[str]) -> str:
    return f"SCHED_FIFO {RT_PRIORITY}" if flags else "normal scheduler"


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def wait_gateway(proc: subprocess.Popen, started: float) -> tuple[dict, float]:
    """The gateway's JSON summary and its CPU share (user + system over wall time)."""
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.monotonic() - started
    lines = [line for line in out.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"valter-gateway failed (exit {proc.returncode}): {out[-500:]}")
    return json.loads(lines[-1]), (usage.ru_utime + usage.ru_stime) / wall


def stop(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def first_json_line(log, proc: subprocess.Popen, timeout_s: float = 30.0) -> dict:
    """The first JSON line the process wrote to ``log`` (its announcement)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        log.seek(0)
        for line in log.read().splitlines():
            if line.startswith("{"):
                return json.loads(line)
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    log.seek(0)
    raise RuntimeError(f"valter-emulator did not announce its ports: {log.read()[-500:]}")


def steady_sample(seq: int) -> bytes:
    """An encoded ultrasound sample of robot ``puma``, probe ``ultrasound0``: 20.5 mm
    standoff, 0.1 deg tilt, stamped now (the benchmarks' steady sensor)."""
    from valter.bus.payloads import UltrasoundSample

    return UltrasoundSample(
        robot="puma", id="ultrasound0", seq=seq, stamp_ns=time.time_ns(),
        mono_ns=time.monotonic_ns(), cycle=None, echo=True, standoff_mm=20.5, tof_us=27.7,
        amplitude=1.0, tilt_deg=(0.1, -0.1), incidence_deg=0.14, sound_speed_m_s=1480.0,
    ).encode()  # fmt: skip


def publish_samples(port: int) -> None:
    """Publish ultrasound samples at 1 kHz on loopback ``port`` until SIGTERM (this runs
    in its own process, :data:`PUBLISHER`, so it shares no GIL with the controller)."""
    import signal

    from valter.bus import loopback_config, open_session, sensor_key

    stopping: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    session = open_session(loopback_config(None, [port]))
    pub = session.declare_publisher(sensor_key("puma", "ultrasound", "ultrasound0"))
    seq, next_t = 0, time.monotonic()
    while not stopping:
        seq += 1
        pub.put(steady_sample(seq))
        next_t += 0.001
        time.sleep(max(0.0, next_t - time.monotonic()))
    session.close()


#: the sample publisher of the 4 ms run, as a command (port appended)
PUBLISHER = [
    sys.executable,
    "-c",
    "import sys; from bench.gateway_rig import publish_samples; publish_samples(int(sys.argv[1]))",
]


def with_repo_on_path() -> dict[str, str]:
    """The environment with this checkout on PYTHONPATH (``bench`` is not installed)."""
    root = str(Path(__file__).resolve().parent.parent)
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": root if not path else f"{root}{os.pathsep}{path}"}


def controller_flags(rt: list[str]) -> list[str]:
    """The emulator's ``--realtime-priority``, one above the gateway's, when the gateway
    gets SCHED_FIFO: a real controller's clock is hard real time, and an emulator that
    starts its cycles late makes the gateway's replies late by as much."""
    return ["--realtime-priority", str(RT_PRIORITY + 1)] if rt else []


def controller_priority(rt: list[str]) -> tuple | None:
    """Run this thread (the minimal controller) under SCHED_FIFO one above the gateway when
    the gateway gets SCHED_FIFO too, so the reference clock of the run is the most
    punctual thread; returns what to restore, or None."""
    if not rt:
        return None
    before = (os.sched_getscheduler(0), os.sched_getparam(0))
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY + 1))
    return before


def cpu_split() -> tuple[list[str], set[int] | None]:
    """The gateway's ``--cpus`` flags and the CPUs left for the rest, from
    ``BENCH_GATEWAY_CPUS`` (unset: no pinning, ``([], None)``)."""
    spec = os.environ.get("BENCH_GATEWAY_CPUS", "").strip()
    if not spec:
        return [], None
    mine = {int(c) for c in spec.split(",")}
    rest = os.sched_getaffinity(0) - mine
    if not rest or not mine <= os.sched_getaffinity(0):
        raise SystemExit(
            f"BENCH_GATEWAY_CPUS={spec!r}: must name some, not all, of this "
            f"process's CPUs {sorted(os.sched_getaffinity(0))}"
        )
    return ["--cpus", ",".join(map(str, sorted(mine)))], rest


def wait_listening(port: int, proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    """Until the gateway's Zenoh listener on 127.0.0.1:``port`` takes a connection."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and proc.poll() is None:
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return
        except OSError:
            time.sleep(0.05)
    raise RuntimeError(f"the gateway did not listen on port {port} within {timeout_s:g} s")

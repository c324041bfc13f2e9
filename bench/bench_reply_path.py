"""The gateway's reply path in one process, without the host's noise: how long from a
request's bytes to its reply's bytes, warm and after the loop slept through a cycle.

A :class:`gateway.loop.Gateway` (PUMA 560 correction with the null-space roll, WORLD
cumulative mode, wall-clock sample choice) is fed CYCLE_REQUEST frames by a controller-side
:class:`valter.protocol.Link` in the same thread; its replies go to an in-memory line. Per
request: three ultrasound samples come and are checked as the loop's sample tick checks
them between requests, the loop sleeps (or not), the request is fed to ``_on_data``
(link, session, the sample's freshness, :meth:`Corrector.step` with the reply computed
ahead at the quiet window's start as the loop computes it, ALTER_DATA encoded), and
the daemon's after-reply work runs (accounting, next-cycle preparation, samples, garbage
collection). A sample that came during the sleep would not be checked on the reply
path either: the loop checks samples only between requests (gateway.loop).
"Reply path" is the daemon's own latency figure (request read to reply written);
"after-reply work" is the rest. Three ways: back to back (warm caches), and sleeping
4 ms or 28 ms before each request, as the daemon sleeps in its loop between cycles: a
process that slept for most of a cycle finds its caches cold, which is why the reply path
is prepared in the slack and runs in plain Python (gateway/correction.py).
"""

from __future__ import annotations

import asyncio
import gc
import time

import numpy as np

from bench.gateway_rig import steady_sample
from gateway.next_request import QUIET_BEFORE_REQUEST_NS

TITLE = "Gateway reply path (in-process)"


class _Line:
    """The daemon's side of an in-memory serial line: what it writes is kept."""

    def __init__(self) -> None:
        self.out = bytearray()

    def write(self, data: bytes) -> None:
        self.out += data

    def read_now(self) -> bytes:
        return b""  # the harness hands each request to the gateway itself

    def close(self) -> None:
        pass


def _harness(cycle_us: int):
    """The gateway, ``one(cycle, gap_s)`` (a cycle: samples, a sleep of ``gap_s``, the
    request and its reply, the after-reply work) and the after-reply durations (ns)."""
    from gateway.config import build_config
    from gateway.loop import Gateway
    from gateway.telemetry import SensorMessage
    from valter.kinematics import ArmConfig, Puma560
    from valter.paths import Cylinder, circles_program
    from valter.protocol import AlterMode, AlterStart, CycleRequest, Link, LocationReport

    program = circles_program(Cylinder())
    loc = program.points[5]
    q = Puma560(tool=program.tool, wrist_limits=False).ik(loc, ArmConfig.parse("FLIP"))

    def wrap(a: float) -> float:
        return ((a + 180.0) % 360.0) - 180.0

    gw = Gateway(build_config({"port": "mem", "baud": 4_000_000}))
    gw.port.transport = line = _Line()  # type: ignore[assignment]
    gw._loop = asyncio.new_event_loop()
    ctl = Link(rep_timeout=0.5)

    def exchange() -> None:
        wire = ctl.data_to_send()
        if wire:
            gw._on_data(wire, time.monotonic_ns())
        if line.out:
            ctl.receive(bytes(line.out), time.monotonic())
            line.out.clear()

    ctl.start(time.monotonic())
    gw.session.start(time.monotonic())
    gw._flush()
    for _ in range(5):
        exchange()
    now = time.monotonic()
    ctl.send(AlterStart(AlterMode(3), cycle_us=cycle_us).encode(), now)
    report = LocationReport(0, loc.x, loc.y, loc.z, wrap(loc.o), wrap(loc.a), wrap(loc.t), q)
    ctl.send(report.encode(), now)
    for _ in range(3):
        exchange()
    if gw.path.corrector is None:
        raise RuntimeError("the gateway did not start its corrector")
    seq = 0
    key = "valter/puma/sensor/ultrasound/ultrasound0"

    def sample() -> SensorMessage:
        nonlocal seq
        seq += 1
        data = steady_sample(seq)
        return SensorMessage(
            key, data, time.monotonic_ns(), time.time_ns(), None, None, None, len(data)
        )

    after: list[int] = []

    def one(cycle: int, gap_s: float = 0.0) -> None:
        gw.intake.take(sample() for _ in range(3))
        gw.intake.drain()  # what the loop's sample tick does (gateway.loop)
        # the cut-off: the reply computed ahead at the quiet window's start, as the loop does
        quiet_s = min(gap_s, QUIET_BEFORE_REQUEST_NS / 1e9)
        if gap_s > quiet_s:
            time.sleep(gap_s - quiet_s)
        gw.samples.cut()
        if quiet_s:
            time.sleep(quiet_s)
        first = (2 * cycle) % 6
        joints = tuple(q[(first + i) % 6] for i in range(2))
        ctl.send(CycleRequest(cycle & 0xFFFF, first_joint=first, joints=joints).encode(), 0.0)
        gw._on_data(ctl.data_to_send(), time.monotonic_ns())
        t0 = time.perf_counter_ns()
        gw.slack.run_all()
        after.append(time.perf_counter_ns() - t0)
        ctl.receive(bytes(line.out), time.monotonic())
        line.out.clear()
        wire = ctl.data_to_send()
        if wire:
            gw._on_data(wire, time.monotonic_ns())

    return gw, one, after


def _measure(cycle_us: int, gap_s: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    gw, one, after = _harness(cycle_us)
    for c in range(1, 200):
        one(c)
    after.clear()
    latencies = []
    for c in range(200, 200 + n):
        one(c, gap_s)
        latencies.append(gw.books.deadline.last.latency_ms)
    return np.array(latencies) * 1e3, np.array(after) / 1e3


def run(quick: bool) -> str:
    n = 100 if quick else 600
    gc_was = gc.isenabled()
    gc.disable()  # as the daemon runs: it collects in its own after-reply work
    try:
        rows = [
            ("back to back", _measure(28_000, 0.0, n)),
            ("after sleeping 4 ms", _measure(4_000, 0.004, n)),
            ("after sleeping 28 ms", _measure(28_000, 0.028, n)),
        ]
    finally:
        if gc_was:
            gc.enable()
    lines = [
        "| requests | reply path p50 us | p99 us | max us | after-reply work p50 us | p99 us |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for label, (lat, work) in rows:
        lines.append(
            f"| {label} ({len(lat)}) | {np.percentile(lat, 50):.0f} | "
            f"{np.percentile(lat, 99):.0f} | {lat.max():.0f} | {np.percentile(work, 50):.0f} | "
            f"{np.percentile(work, 99):.0f} |"
        )
    return "\n".join(lines) + (
        "\n\nNo recording and no Zenoh here (the wall-clock section has both). The reply "
        "path's correction is a 6 x 3 map prepared after the previous reply; computing it "
        "in the reply path with numpy and Pinocchio, as the gateway first did, took "
        "about 80 us warm and 800 us after a 28 ms sleep on this machine."
    )

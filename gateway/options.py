"""The gateway's options, declared once each with their :mod:`valter.schema` kind (range,
unit), default and doc, in four groups; :class:`gateway.config.GatewayConfig` is all four.

A field's name is its TOML key and, in kebab case, its flag; its doc is its ``--help`` line.
Units are in the names: ``_mm`` millimetres, ``_deg`` degrees, ``_ms`` milliseconds, ``_s``
seconds, ``gain`` 1/s.
"""

from __future__ import annotations

from dataclasses import dataclass

from valter.bus.config import ENDPOINT
from valter.bus.keys import CHUNK_PATTERN
from valter.line import LineUrlKind
from valter.protocol.wire_types import STEP_MAX_DEG, STEP_MAX_MM, TOTAL_MAX_DEG, TOTAL_MAX_MM
from valter.realtime import CPUS
from valter.schema import Axis, Bool, Enum, Float, Int, List, Text, spec

PATH = Text(r"[^\x00]{0,4096}", "a file path, or empty for none")
ENDPOINTS = List(ENDPOINT, 64)
REPEATED = ("listen", "connect")
NAME = Text(CHUNK_PATTERN, "a name of letters, digits, _ . - (at most 64, no leading _ . -)")


@dataclass(frozen=True)
class LineOptions:
    """The serial line and the loop thread's scheduling (valter.realtime, valter.stall)."""

    port: str = spec(
        LineUrlKind(empty_ok=True),
        "serial port of the controller: /dev/ttyUSB0, the emulator's --pty-link path (a raw "
        "/dev/pts/N that hangs up is not reopened), socket://HOST:PORT or rfc2217://HOST:PORT",
        default="",
        metavar="PORT",
    )
    baud: int = spec(
        Int(1200, 4_000_000, "baud"),
        "line rate; sets the host deadline (protocols/val2-alter.md TIM-4); use a high rate "
        "for an unpaced pty",
        default=19200,
        metavar="BAUD",
    )
    reopen_initial_s: float = spec(
        Float(0.01, 10.0, "s"),
        "first wait before reopening a lost port; doubles per failure",
        default=0.1,
        metavar="S",
    )
    reopen_max_s: float = spec(
        Float(0.05, 60.0, "s"), "longest wait between reopen attempts", default=5.0, metavar="S"
    )
    realtime_priority: int = spec(
        Int(0, 98),
        "SCHED_FIFO priority of the loop thread (1-98; the stall monitor runs one above it; "
        "needs root, CAP_SYS_NICE or an rtprio limit; refused at start if not allowed); 0: "
        "the normal scheduler",
        default=0,
        metavar="PRIO",
    )
    cpus: tuple[int, ...] = spec(
        CPUS,
        "CPUs the loop thread and the stall monitor may run on, comma-separated (empty: all)",
        default=(),
        metavar="N,...",
    )
    stall_threshold_ms: float = spec(
        Float(1.5, 1000.0, "ms"),
        "a gap this long in the stall monitor's 0.5 ms wake-ups is a host stall, and misses "
        "it overlaps are classed host_stall (valter.stall; the daemon's GIL switch interval "
        "is 0.5 ms, so its own Python work delays the monitor by less)",
        default=2.5,
        metavar="MS",
    )


@dataclass(frozen=True)
class CorrectionOptions:
    """The clock, the correction law (paper eq. 6), the surface estimator and the
    redundancy term."""

    clock: str = spec(
        Enum(("wall", "lockstep")),
        "wall: use the latest sample checked before the request, never wait; lockstep "
        "(emulator --clock lockstep): "
        "use the sample tagged with the request's cycle, waiting at most lockstep_wait_ms",
        default="wall",
    )
    lockstep_wait_ms: float = spec(
        Float(1.0, 10_000.0, "ms"),
        "lockstep: longest wait for the sample of a cycle",
        default=500.0,
        metavar="MS",
    )
    correct: bool = spec(
        Bool(),
        "send corrections (false: answer every cycle with zero, to measure the uncorrected error "
        "or test a controller: no sensor is needed, ALTER runs until the controller ends it)",
        default=True,
    )
    gain: float = spec(
        Float(0.01, 30.0, "1/s"),
        "K of the first-order PV law (paper eq. 6); the loop gain per cycle K' T = "
        "K T / (1 + K T / 2) is 0.44 at the default with T = 28 ms, stable with a cycle "
        "of sensor delay on top of the reply lead (< 1)",
        default=20.0,
        metavar="K",
    )
    standoff_mm: float = spec(
        Float(0.0, 1000.0, "mm"),
        "desired standoff (water path along the beam)",
        default=20.0,
        metavar="MM",
    )
    beam_tool: tuple[float, ...] = spec(
        Axis("TOOL"),
        "the probe beam's direction in the TOOL frame (valter.paths)",
        default=(-1.0, 0.0, 0.0),
        metavar="X,Y,Z",
    )
    workpiece: str = spec(
        Text(r"[^\x00]{0,65536}", "a workpiece as JSON (valter.workpiece) or @FILE, or empty"),
        "the NOMINAL workpiece the scan was planned on, which the surface estimator fits "
        "(docs/sensing.md; empty: none)",
        default="",
        metavar="JSON|@FILE",
    )
    estimator: str = spec(
        Enum(("auto", "none", "cylinder")),
        "surface estimator giving the tilt when the probe measures none: cylinder (fit of the "
        "workpiece's misplacement plus a local fit), none (along the beam only), auto "
        "(cylinder for a cylinder workpiece, else none)",
        default="auto",
    )
    estimator_noise_mm: float = spec(
        Float(0.001, 10.0, "mm"),
        "noise of a measured surface point the fit weighs with: the probe's and that of the "
        "pose from the joint feedback",
        default=0.2,
        metavar="MM",
    )
    redundancy: bool = spec(
        Bool(),
        "add the null-space roll about the beam that improves `objective` (paper eq. 6)",
        default=True,
    )
    objective: str = spec(
        Enum(("singularity", "joint_limits")),
        "what the roll improves: the smallest singular value of the Jacobian or the distance "
        "to the joint limits",
        default="singularity",
    )
    roll_speed_deg_s: float = spec(
        Float(0.0, 90.0, "deg/s"), "fastest null-space roll", default=5.0, metavar="DEG_S"
    )
    roll_limit_deg: float = spec(
        Float(0.0, 60.0, "deg"),
        "largest sum of the roll angles the redundancy term may add (not a bound on the "
        "rotation offset: docs/gateway.md, Redundancy)",
        default=1.5,
        metavar="DEG",
    )


@dataclass(frozen=True)
class LimitOptions:
    """The caps (per component, in the ALTER frame) and the sensor gate."""

    step_cap_mm: float = spec(
        Float(0.01, STEP_MAX_MM, "mm"),
        "per-cycle cap of each translation component",
        default=1.0,
        metavar="MM",
    )
    step_cap_deg: float = spec(
        Float(0.001, STEP_MAX_DEG, "deg"),
        "per-cycle cap of each rotation component",
        default=0.25,
        metavar="DEG",
    )
    total_cap_mm: float = spec(
        Float(0.01, TOTAL_MAX_MM, "mm"),
        "cap of each component of the total offset",
        default=10.0,
        metavar="MM",
    )
    total_cap_deg: float = spec(
        Float(0.001, TOTAL_MAX_DEG, "deg"),
        "cap of each rotation component of the total offset",
        default=4.5,
        metavar="DEG",
    )
    sources: tuple[str, ...] = spec(
        List(
            Text(f"{CHUNK_PATTERN}/{CHUNK_PATTERN}", "a KIND/ID pair of names"),
            64,
            1,
            label="sensors",
        ),
        "sensors whose samples are accepted, KIND/ID, comma-separated on the command line",
        default=("ultrasound/ultrasound0",),
        metavar="KIND/ID,...",
    )
    max_age_ms: float = spec(
        Float(0.1, 10_000.0, "ms"),
        "a sample older than this when used is stale and rejected",
        default=60.0,
        metavar="MS",
    )
    min_standoff_mm: float = spec(
        Float(0.0, 1000.0, "mm"), "shortest plausible standoff", default=0.5, metavar="MM"
    )
    max_standoff_mm: float = spec(
        Float(0.0, 10_000.0, "mm"), "longest plausible standoff", default=100.0, metavar="MM"
    )
    max_tilt_deg: float = spec(
        Float(0.0, 90.0, "deg"), "largest plausible surface tilt", default=20.0, metavar="DEG"
    )
    hold_limit_ms: float = spec(
        Float(1.0, 600_000.0, "ms"),
        "after this long without valid data the gateway ends ALTER (with correct = false it "
        "only logs it)",
        default=1000.0,
        metavar="MS",
    )
    on_data_loss: str = spec(
        Enum(("alter_end", "host_fault")),
        "how ALTER ends past hold_limit_ms: ALTER_END (the program continues unaltered) "
        "or ERROR HOST_FAULT (the controller stops the arm)",
        default="alter_end",
    )


@dataclass(frozen=True)
class BusOptions:
    """Identity, Zenoh, recording, signatures, and when the gateway exits."""

    robot: str = spec(
        NAME,
        "robot name in the Zenoh keys",
        default="puma",
        metavar="NAME",
    )
    zenoh_config: str = spec(
        PATH, "Zenoh JSON5 config file (peer on loopback by default)", default="", metavar="FILE"
    )
    listen: tuple[str, ...] = spec(
        ENDPOINTS, "Zenoh endpoint to listen on (repeatable)", default=(), metavar="ENDPOINT"
    )
    connect: tuple[str, ...] = spec(
        ENDPOINTS, "Zenoh endpoint to connect to (repeatable)", default=(), metavar="ENDPOINT"
    )
    record: str = spec(PATH, "write an MCAP recording to PATH", default="", metavar="PATH")
    timing_log: str = spec(
        PATH,
        "write one JSON line per reply to PATH with the loop's own times (monotonic ns: end "
        "of the loop's last callback before the read, request read, reply written), for "
        "attributing the controller-observed response time (valter.response_attribution); "
        "for bounded runs: it grows ~130 bytes a reply (17 MB/h at 28 ms cycles)",
        default="",
        metavar="PATH",
    )
    keystore: str = spec(
        PATH,
        "check every sample's signature with the key store at PATH (valter keys init DIR); "
        "unsigned and mis-signed samples are refused and counted (empty: no check)",
        default="",
        metavar="PATH",
    )
    sessions: int = spec(
        Int(0, 1_000_000),
        "exit 0 after this many ALTER sessions have ended (0: run until signalled)",
        default=0,
        metavar="N",
    )
    duration_s: float = spec(
        Float(0.0, 1e7, "s"),
        "exit 0 after this many seconds (0: no limit)",
        default=0.0,
        metavar="S",
    )

"""Every payload schema of the Zenoh bus (protocols/zenoh.md): the emulator's ground
truth, the gateway's cycle state and status, and the sensors' samples and heartbeats.

Importing :mod:`valter.bus` registers them all with :mod:`valter.bus.codec`. Every sensor
sample schema starts with the common header fields of :class:`SampleHeader` (robot, id,
seq, stamp_ns, mono_ns, cycle), filled in by :class:`valter.sensors.SensorPlugin`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from valter.bus.codec import Payload
from valter.bus.keys import CHUNK_PATTERN
from valter.schema import (
    Bool,
    Counts,
    Enum,
    Float,
    Int,
    List,
    Nested,
    Record,
    SchemaError,
    Text,
    Vector,
    spec,
)

NAME = Text(CHUNK_PATTERN)
STAMP_NS = Int(0, 2**63 - 1, unit="ns")
COUNT = Int(0, 2**63 - 1)
CYCLE = Int(0, 2**53)
#: Six increments or offsets, X Y Z in mm and rotations about X Y Z in degrees.
SIX = Vector(6, -1e6, 1e6, "mm, mm, mm, deg, deg, deg")


@dataclass(frozen=True)
class Pose(Record):
    """A frame's pose in WORLD, twice: VAL-II X,Y,Z,O,A,T and the homogeneous matrix.

    Both forms are given so that consumers need no VAL-II angle code and plots can use
    the familiar X,Y,Z,O,A,T.
    """

    xyzoat: tuple[float, ...] = spec(
        Vector(6, -1e6, 1e6, "mm, mm, mm, deg, deg, deg"),
        "VAL-II location X, Y, Z (mm) and O, A, T (degrees, each in [-180, 180])",
    )
    matrix: tuple[float, ...] = spec(
        Vector(16, -1e3, 1e3, "m"),
        "4x4 homogeneous transform WORLD <- frame, row-major, translation in metres",
    )

    def check_consistency(self) -> None:
        for i, angle in enumerate(self.xyzoat[3:]):
            if not -180.0 <= angle <= 180.0:
                raise SchemaError(
                    "valter.pose", f"xyzoat[{3 + i}]", angle, "an angle in [-180, 180] deg"
                )
        if self.matrix[12:] != (0.0, 0.0, 0.0, 1.0):
            raise SchemaError("valter.pose", "matrix", self.matrix[12:], "last row 0, 0, 0, 1")

    @classmethod
    def from_arrays(cls, xyzoat: np.ndarray | list[float], matrix_m: np.ndarray) -> Pose:
        """Build from a 6-vector (mm, deg) and a 4x4 transform in metres."""
        m = np.asarray(matrix_m, dtype=float)
        if m.shape != (4, 4):
            raise ValueError(f"matrix_m has shape {m.shape}; allowed: (4, 4)")
        return cls(tuple(float(v) for v in xyzoat), tuple(float(v) for v in m.reshape(16)))

    def matrix_m(self) -> np.ndarray:
        """The 4x4 transform WORLD <- frame, translation in metres."""
        return np.array(self.matrix, dtype=float).reshape(4, 4)

    def matrix_mm(self) -> np.ndarray:
        """The 4x4 transform WORLD <- frame, translation in millimetres."""
        m = self.matrix_m()
        m[:3, 3] *= 1000.0
        return m


@dataclass(frozen=True)
class Truth(Payload):
    """The emulator's ground truth of one 28 ms trajectory cycle (emulation only).

    Published on ``valter/<robot>/sim/truth`` after the cycle's actual joints are known.
    """

    SCHEMA = "valter.sim.truth/1"

    robot: str = spec(NAME, "robot name, as in the key")
    cycle: int = spec(CYCLE, "trajectory cycle number, 0 at the emulator's start")
    time_s: float = spec(Float(0, 1e9, unit="s"), "controller time of the cycle (cycle * 0.028)")
    stamp_ns: int = spec(STAMP_NS, "wall clock (time.time_ns) when the payload was built")
    joints_deg: tuple[float, ...] = spec(
        Vector(6, -720, 720, "deg"), "actual joint angles, DH convention, degrees"
    )
    flange: Pose = spec(Nested(Pose), "flange pose (no TOOL) in WORLD")  # noqa: RUF009
    tool: Pose = spec(Nested(Pose), "tool-point pose (TOOL applied) in WORLD")  # noqa: RUF009


@dataclass(frozen=True)
class CycleState(Payload):
    """The gateway's state for one ALTER cycle, published once the reply is written."""

    SCHEMA = "valter.gateway.cycle/1"

    robot: str = spec(NAME, "robot name, as in the key")
    cycle: int = spec(CYCLE, "ALTER cycle number of the request")
    stamp_ns: int = spec(STAMP_NS, "wall clock (time.time_ns) when the reply was written")
    latency_ms: float = spec(
        Float(0, 1e6, unit="ms"), "request's last byte read to reply's last byte written"
    )
    margin_ms: float = spec(
        Float(-1e6, 1e6, unit="ms"), "deadline minus latency (negative: the reply was late)"
    )
    frame: str = spec(Enum(("WORLD", "TOOL")), "ALTER coordinate frame")
    cumulative: bool = spec(Bool(), "true: cumulative ALTER mode; false: non-cumulative")
    error: tuple[float, ...] | None = spec(
        SIX,
        "tool error fed to the command generator, in `frame`; null without sensor data",
        nullable=True,
    )
    correction: tuple[float, ...] = spec(SIX, "the ALTER data sent this cycle, as on the wire")
    total: tuple[float, ...] = spec(SIX, "the sum of the corrections sent since ALTER began")
    sensor_seq: int | None = spec(
        COUNT,
        "seq of the sensor sample used; null if none",
        nullable=True,
    )
    flags: tuple[str, ...] = spec(
        List(Text(r"[a-z][a-z0-9_]{0,39}")),
        "what happened this cycle, e.g. hold, stale, rejected, clamped, miss",
    )
    miss: str | None = spec(
        Enum(("gateway", "controller", "host_stall")),
        "class of a deadline miss; null when the reply was in time",
        nullable=True,
    )


@dataclass(frozen=True)
class GatewayStatus(Payload):
    """The gateway's answer to a query on ``valter/<robot>/gateway/status``."""

    SCHEMA = "valter.gateway.status/1"

    robot: str = spec(NAME, "robot name, as in the key")
    stamp_ns: int = spec(STAMP_NS, "wall clock (time.time_ns) of the answer")
    state: str = spec(
        Text(r"[a-z][a-z_]{0,31}"),
        "link and ALTER state: starting, linking, idle, altering or ending",
    )
    uptime_s: float = spec(Float(0, 1e9, unit="s"), "seconds since the gateway started")
    cycles: int = spec(CYCLE, "ALTER cycles answered")
    counters: dict[str, int] = spec(Counts(), "named event counts")  # noqa: RUF009
    message: str = spec(Text(r".{0,500}"), "human-readable detail, may be empty")


#: Most samples an A-scan may carry (4096 int8 samples, 5464 base64 characters).
@dataclass(frozen=True)
class SampleHeader:
    """The fields every sensor sample schema starts with (a sample type derives from this
    and :class:`~valter.bus.codec.Payload`); :class:`valter.sensors.SensorPlugin` fills
    them in."""

    robot: str = spec(NAME, "robot name, as in the key")
    id: str = spec(NAME, "sensor id, as in the key")
    seq: int = spec(COUNT, "sample number of this sensor, from 0")
    stamp_ns: int = spec(STAMP_NS, "wall clock (time.time_ns) of the measurement")
    mono_ns: int = spec(STAMP_NS, "monotonic clock (time.monotonic_ns) of the measurement")
    cycle: int | None = spec(
        CYCLE,
        "ground-truth cycle the measurement was taken at; null without ground truth",
        nullable=True,
    )


#: The names of :class:`SampleHeader`'s fields, in order.
HEADER_FIELDS = tuple(f.name for f in fields(SampleHeader))


ASCAN_MAX_SAMPLES = 4096


@dataclass(frozen=True)
class AScan(Record):
    """A gated A-scan: the received waveform from ``start_us`` after the pulse, one
    sample every ``period_ns``, each a signed byte (-127..127; value = count * scale / 127,
    in units of the normal-incidence front-surface echo), all of them base64 encoded
    (RFC 4648, standard alphabet, padded)."""

    SCHEMA = "valter.ascan"

    start_us: float = spec(Float(0, 1e6, unit="us"), "time of the first sample after the pulse")
    period_ns: float = spec(Float(1, 1e4, unit="ns"), "sample interval (40 ns: 25 MHz)")
    scale: float = spec(Float(1e-6, 100), "value of a count of 127")
    data: str = spec(
        Text(r"(?:[A-Za-z0-9+/]{4}){0,1365}(?:[A-Za-z0-9+/]{2}==|[A-Za-z0-9+/]{3}=)?"),
        f"base64 of at most {ASCAN_MAX_SAMPLES} int8 samples",
    )


@dataclass(frozen=True)
class UltrasoundEcho(SampleHeader, Payload):
    """One pulse-echo measurement of a single-element immersion transducer: what its
    hardware measures, no more (the surface's orientation is not among it).

    With ``echo`` false (no surface on the beam, echo below the detection threshold, or
    a simulated dropout) ``standoff_mm``, ``tof_us`` and ``ascan`` are null and
    ``amplitude`` is what was received (0 when nothing was).
    """

    SCHEMA = "valter.sensor.ultrasound/2"

    echo: bool = spec(Bool(), "true when a front-surface echo was detected")
    standoff_mm: float | None = spec(
        Float(0, 1e4, unit="mm"),
        "water path along the beam, tof_us * sound_speed_m_s / 2",
        nullable=True,
    )
    tof_us: float | None = spec(
        Float(0, 1e6, unit="us"),
        "round-trip time of flight of the front-surface echo",
        nullable=True,
    )
    amplitude: float = spec(Float(0, 1), "peak front-surface echo, relative to normal incidence")
    sound_speed_m_s: float = spec(Float(100, 1e4, unit="m/s"), "configured sound speed in water")
    ascan: AScan | None = spec(  # noqa: RUF009
        Nested(AScan), "the gated A-scan, when the probe is asked for it", nullable=True
    )

    def check_consistency(self) -> None:
        for name in ("standoff_mm", "tof_us"):
            value = getattr(self, name)
            if self.echo and value is None:
                raise SchemaError(self.SCHEMA, name, value, "a value when echo is true")
            if not self.echo and value is not None:
                raise SchemaError(self.SCHEMA, name, value, "null when echo is false")
        if not self.echo and self.ascan is not None:
            raise SchemaError(self.SCHEMA, "ascan", "...", "null when echo is false")


@dataclass(frozen=True)
class UltrasoundSample(SampleHeader, Payload):
    """One measurement of a slope-measuring ultrasound probe (several elements, e.g. the
    tripod model of ``valter-sensor-ultrasound --model tripod``): the tilt and incidence
    come from the elements' own ranges. A single-element probe publishes
    ``valter.sensor.ultrasound/2`` (:class:`UltrasoundEcho`) instead.

    With ``echo`` false (no surface on the beam, echo below the detection threshold, or
    a simulated dropout) the measurement fields are null and ``amplitude`` is what was
    received (0 when nothing was).
    """

    SCHEMA = "valter.sensor.ultrasound/1"

    echo: bool = spec(Bool(), "true when a surface echo was detected")
    standoff_mm: float | None = spec(
        Float(0, 1e4, unit="mm"), "water path along the beam to the surface", nullable=True
    )
    tof_us: float | None = spec(
        Float(0, 1e6, unit="us"), "round-trip time of flight, 2 * standoff / c", nullable=True
    )
    amplitude: float = spec(Float(0, 1), "mean echo amplitude relative to normal incidence")
    tilt_deg: tuple[float, ...] | None = spec(
        Vector(2, -90, 90, "deg"),
        "rotations about the two TOOL axes perpendicular to the beam (u, v) that would "
        "align the beam with the normal of the plane through the elements' hit points",
        nullable=True,
    )
    incidence_deg: float | None = spec(
        Float(0, 90, unit="deg"),
        "angle between the beam and the normal of that plane",
        nullable=True,
    )
    sound_speed_m_s: float = spec(Float(100, 1e4, unit="m/s"), "sound speed used for tof")

    def check_consistency(self) -> None:
        measured = ("standoff_mm", "tof_us", "tilt_deg", "incidence_deg")
        for name in measured:
            value = getattr(self, name)
            if self.echo and value is None:
                raise SchemaError(self.SCHEMA, name, value, "a value when echo is true")
            if not self.echo and value is not None:
                raise SchemaError(self.SCHEMA, name, value, "null when echo is false")


@dataclass(frozen=True)
class SensorHealth(Payload):
    """A sensor plugin's heartbeat, published at 1 Hz on ``<sample key>/health``."""

    SCHEMA = "valter.sensor.health/1"

    robot: str = spec(NAME, "robot name, as in the key")
    kind: str = spec(NAME, "sensor kind, as in the key")
    id: str = spec(NAME, "sensor id, as in the key")
    seq: int = spec(COUNT, "heartbeat number, from 0")
    stamp_ns: int = spec(STAMP_NS, "wall clock (time.time_ns) of the heartbeat")
    mono_ns: int = spec(STAMP_NS, "monotonic clock (time.monotonic_ns) of the heartbeat")
    state: str = spec(
        Enum(("ok", "waiting", "stopping")),
        "ok: publishing; waiting: no ground truth yet; stopping: shutting down",
    )
    sample_schema: str = spec(Text(r"valter(\.[a-z0-9_]+)+/[1-9][0-9]*"), "schema of the samples")
    samples: int = spec(COUNT, "samples published so far")
    truths: int = spec(COUNT, "ground-truth messages received")
    rejected: int = spec(COUNT, "received ground-truth payloads that failed validation")
    trigger: str = spec(
        Enum(("truth", "rate", "both")),
        "what starts a measurement: each ground-truth message, a periodic timer, or both",
    )
    rate_hz: float = spec(Float(0, 1e5, unit="Hz"), "periodic rate (0 when trigger is truth)")
    uptime_s: float = spec(Float(0, 1e9, unit="s"), "seconds since the plugin started")

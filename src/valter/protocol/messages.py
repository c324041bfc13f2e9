"""Application messages of VAL-II external ALTER (protocols/val2-alter.md, "Application layer").

Each message is the payload of one DDCMP data message: a type byte, then fixed fields,
little-endian. Physical units: translations in mm, rotations and joint angles in degrees;
on the wire they are integers of the stated resolution. :func:`encode` refuses a value
outside its field's range with a :class:`FieldRangeError` naming the field, the value and
the allowed range; :func:`decode` refuses a malformed payload with a :class:`MessageError`.
Both directions share one type space, so any payload decodes without knowing its sender.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from valter.protocol.wire_types import (  # the vocabulary, also importable from here
    AXES,
    DEG,
    JOINT_FB,
    MM,
    NO_STATUS,
    PROTOCOL_VERSION,
    STEP_MAX,
    STEP_MAX_DEG,  # noqa: F401
    STEP_MAX_MM,  # noqa: F401
    STEP_MIN,
    TOTAL_MAX_DEG,  # noqa: F401
    TOTAL_MAX_MM,  # noqa: F401
    V1_ALTER_START_SIZE,
    AlterMode,
    EndReason,
    ErrorCode,
    FieldRangeError,
    MessageError,
    MsgType,
    Status,
    VersionError,
    _count,
    _int,
)

#: the names the package :mod:`valter.protocol` re-exports (its vocabulary: wire_types)
__all__ = ["AlterData", "AlterEnd", "AlterStart", "CycleRequest", "Error", "LocationQuery"]
__all__ += ["LocationReport", "Message", "decode", "encode"]

_CUMULATIVE, _WORLD = int(AlterMode.CUMULATIVE), int(AlterMode.WORLD)


@dataclass(frozen=True, slots=True)
class AlterStart:
    """Controller -> host: external ALTER begins. Limits are per axis (each of dx, dy, dz
    in mm; rx, ry, rz in degrees); ``reply_lead``: the reply to the request of cycle k is
    applied in cycle k + reply_lead; ``timeout_cycles``: consecutive missing replies the
    controller tolerates before it stops the arm; ``feedback_joints``: joint angles carried
    per CYCLE_REQUEST (0..6, taken round-robin); ``first_cycle``: number of the first
    request; ``version``: the protocol version (2, spec VER-1)."""

    mode: AlterMode
    cycle_us: int = 28000
    reply_lead: int = 1
    timeout_cycles: int = 3
    feedback_joints: int = 2
    step_limit_mm: float = 2.0
    step_limit_deg: float = 0.5
    total_limit_mm: float = 20.0
    total_limit_deg: float = 5.0
    first_cycle: int = 0
    version: int = PROTOCOL_VERSION

    TYPE = MsgType.ALTER_START
    _FMT = struct.Struct("<BBHBBBHHHHHB")

    # int() first: IntFlag's own ``&`` is Python code, and the reply path asks these
    @property
    def cumulative(self) -> bool:
        return bool(int(self.mode) & _CUMULATIVE)

    @property
    def world(self) -> bool:
        return bool(int(self.mode) & _WORLD)

    def encode(self) -> bytes:
        n = "ALTER_START"
        return self._FMT.pack(
            self.TYPE,
            _int(n, "mode", int(self.mode), 0, 3),
            _int(n, "cycle_us", self.cycle_us, 1000, 65535),
            _int(n, "reply_lead", self.reply_lead, 1, 4),
            _int(n, "timeout_cycles", self.timeout_cycles, 0, 255),
            _int(n, "feedback_joints", self.feedback_joints, 0, 6),
            _count(n, "step_limit_mm", self.step_limit_mm, MM, 0, STEP_MAX),
            _count(n, "step_limit_deg", self.step_limit_deg, DEG, 0, STEP_MAX),
            _count(n, "total_limit_mm", self.total_limit_mm, MM, 0, 65535),
            _count(n, "total_limit_deg", self.total_limit_deg, DEG, 0, 65535),
            _int(n, "first_cycle", self.first_cycle, 0, 65535),
            _int(n, "version", self.version, PROTOCOL_VERSION, PROTOCOL_VERSION),
        )

    @classmethod
    def decode(cls, payload: bytes) -> AlterStart:
        """The version is read first (VER-2): a 17-byte payload is version 1, and a version
        other than 2 raises :class:`VersionError` before any other field is looked at."""
        if len(payload) == V1_ALTER_START_SIZE:
            raise VersionError(1)
        if len(payload) > 17 and payload[17] != PROTOCOL_VERSION:
            raise VersionError(payload[17])
        _length(payload, cls._FMT.size, "ALTER_START")
        fields = cls._FMT.unpack(payload)
        _, mode, cyc, lead, tmo, fb, s_mm, s_deg, t_mm, t_deg, first, _version = fields
        if mode > 3:
            raise MessageError(f"ALTER_START.mode = {mode:#04x}; allowed bits 0x01, 0x02")
        if not 1 <= lead <= 4 or fb > 6 or cyc < 1000 or s_mm > STEP_MAX or s_deg > STEP_MAX:
            raise MessageError(
                f"ALTER_START fields out of range: cycle_us {cyc} (>= 1000), reply_lead {lead}"
                f" (1..4), feedback_joints {fb} (0..6), step limits {s_mm}, {s_deg} (<= 2047)"
            )
        return cls(
            AlterMode(mode), cyc, lead, tmo, fb, s_mm / MM, s_deg / DEG, t_mm / MM,
            t_deg / DEG, first,
        )  # fmt: skip


#: every value of CYCLE_REQUEST's status byte as a :class:`Status` (unassigned bits kept,
#: MSG-6), looked up rather than built per request
_STATUSES = tuple(Status(value) for value in range(256))
#: the 1-based joint numbers a request carries, by its first joint (0..5) and count (0..6)
_JOINT_NUMBERS = tuple(
    tuple(tuple((first + i) % 6 + 1 for i in range(count)) for count in range(7))
    for first in range(6)
)


@dataclass(frozen=True, slots=True)
class CycleRequest:
    """Controller -> host, at the start of every cycle: cycle number (mod 65536), status,
    and ``len(joints)`` actual joint angles in degrees (resolution 0.01, range +-327.67)
    of joints ``first_joint``+1, +2, ... (1-based joint = (first_joint + i) % 6 + 1)."""

    cycle: int
    status: Status = NO_STATUS
    first_joint: int = 0
    joints: tuple[float, ...] = ()

    TYPE = MsgType.CYCLE_REQUEST
    _HEAD = struct.Struct("<BHBB")
    #: the joint counts' layout by how many are carried (0..6)
    _JOINTS = tuple(struct.Struct(f"<{n}h") for n in range(7))

    def encode(self) -> bytes:
        n = "CYCLE_REQUEST"
        _int(n, "cycle", self.cycle, 0, 65535)
        _int(n, "status", int(self.status), 0, 255)
        _int(n, "first_joint", self.first_joint, 0, 5)
        _int(n, "len(joints)", len(self.joints), 0, 6)
        head = self._HEAD.pack(
            self.TYPE, self.cycle, self.status, self.first_joint << 4 | len(self.joints)
        )
        counts = [
            _count(n, f"joints[{i}]", v, JOINT_FB, -32768, 32767) for i, v in enumerate(self.joints)
        ]
        return head + self._JOINTS[len(counts)].pack(*counts)

    def joint_numbers(self) -> tuple[int, ...]:
        """1-based numbers of the joints carried (a valid request: first joint 0..5, at
        most six joints, as :meth:`decode` makes them and :meth:`encode` checks)."""
        return _JOINT_NUMBERS[self.first_joint][len(self.joints)]

    @classmethod
    def decode(cls, payload: bytes) -> CycleRequest:
        if len(payload) < cls._HEAD.size:
            _length(payload, cls._HEAD.size, "CYCLE_REQUEST")
        _, cycle, status, fb = cls._HEAD.unpack_from(payload)
        first, count = fb >> 4, fb & 0x0F
        if first > 5 or count > 6:
            raise MessageError(
                f"CYCLE_REQUEST feedback byte {fb:#04x}: first joint {first} (0..5), count "
                f"{count} (0..6)"
            )
        _length(payload, cls._HEAD.size + 2 * count, "CYCLE_REQUEST")
        counts = cls._JOINTS[count].unpack_from(payload, cls._HEAD.size)
        return cls(cycle, _STATUSES[status], first, tuple([c / JOINT_FB for c in counts]))


@dataclass(frozen=True, slots=True)
class LocationReport:
    """Controller -> host: the full location (X, Y, Z mm resolution 0.01; O, A, T deg
    resolution 0.001) of the tool point in WORLD, the six joint angles (deg, 0.001), and the
    arm configuration (LEFTY, BELOW, FLIP; all False = RIGHTY ABOVE NOFLIP)."""

    cycle: int
    x: float
    y: float
    z: float
    o: float
    a: float
    t: float
    joints: tuple[float, float, float, float, float, float]
    lefty: bool = False
    below: bool = False
    flip: bool = False

    TYPE = MsgType.LOCATION_REPORT
    _FMT = struct.Struct("<BH3i3i6iB")

    def encode(self) -> bytes:
        n = "LOCATION_REPORT"
        big = 2**31 - 1
        if len(self.joints) != 6:
            raise FieldRangeError(n, "len(joints)", len(self.joints), 6, 6)
        pos = [_count(n, k, getattr(self, k), MM, -big, big) for k in "xyz"]
        ang = [_count(n, k, getattr(self, k), DEG, -180 * DEG, 180 * DEG) for k in "oat"]
        jts = [_count(n, f"joints[{i}]", v, DEG, -big, big) for i, v in enumerate(self.joints)]
        config = int(self.lefty) | int(self.below) << 1 | int(self.flip) << 2
        return self._FMT.pack(
            self.TYPE, _int(n, "cycle", self.cycle, 0, 65535), *pos, *ang, *jts, config
        )

    @classmethod
    def decode(cls, payload: bytes) -> LocationReport:
        _length(payload, cls._FMT.size, "LOCATION_REPORT")
        f = cls._FMT.unpack(payload)
        config = f[-1]
        if config > 7:
            raise MessageError(f"LOCATION_REPORT.config = {config:#04x}; allowed bits 0x01..0x04")
        for name, count in zip("OAT", f[5:8], strict=True):
            if not -180 * DEG <= count <= 180 * DEG:
                raise MessageError(
                    f"LOCATION_REPORT.{name} = {count / DEG:g} deg outside [-180, 180] (MSG-9)"
                )
        return cls(
            f[1], *(v / MM for v in f[2:5]), *(v / DEG for v in f[5:8]),
            joints=tuple(v / DEG for v in f[8:14]),  # type: ignore[arg-type]
            lefty=bool(config & 1), below=bool(config & 2), flip=bool(config & 4),
        )  # fmt: skip


@dataclass(frozen=True, slots=True)
class AlterEnd:
    """Controller -> host: ALTER has ended (``reason``); host -> controller: please end it."""

    cycle: int
    reason: EndReason

    TYPE = MsgType.ALTER_END
    _FMT = struct.Struct("<BHB")

    def encode(self) -> bytes:
        return self._FMT.pack(
            self.TYPE, _int("ALTER_END", "cycle", self.cycle, 0, 65535), EndReason(self.reason)
        )

    @classmethod
    def decode(cls, payload: bytes) -> AlterEnd:
        _length(payload, cls._FMT.size, "ALTER_END")
        _, cycle, reason = cls._FMT.unpack(payload)
        return cls(cycle, _enum(EndReason, reason, "ALTER_END.reason"))


@dataclass(frozen=True, slots=True)
class Error:
    """Either direction: an error ``code`` at ``cycle`` with a code-specific ``arg``."""

    cycle: int
    code: ErrorCode
    arg: int = 0

    TYPE = MsgType.ERROR
    _FMT = struct.Struct("<BHBh")

    def encode(self) -> bytes:
        n = "ERROR"
        return self._FMT.pack(
            self.TYPE,
            _int(n, "cycle", self.cycle, 0, 65535),
            ErrorCode(self.code),
            _int(n, "arg", self.arg, -32768, 32767),
        )

    @classmethod
    def decode(cls, payload: bytes) -> Error:
        _length(payload, cls._FMT.size, "ERROR")
        _, cycle, code, arg = cls._FMT.unpack(payload)
        return cls(cycle, _enum(ErrorCode, code, "ERROR.code"), arg)


@dataclass(frozen=True, slots=True)
class AlterData:
    """Host -> controller, the reply to CYCLE_REQUEST ``cycle`` (echoed modulo 256): six
    increments, dx, dy, dz in mm (resolution 0.01, range [-20.48, 20.47]) and rx, ry, rz in
    degrees (a rotation vector; resolution 0.001, range [-2.048, 2.047]), in WORLD or TOOL
    coordinates as the active mode says. Cumulative mode: this cycle's increment;
    non-cumulative mode: the whole offset. On the wire: six 12-bit two's-complement
    counts, packed two per three bytes, low bits first (MSG-14)."""

    cycle: int
    dx: float = 0.0
    dy: float = 0.0
    dz: float = 0.0
    rx: float = 0.0
    ry: float = 0.0
    rz: float = 0.0

    TYPE = MsgType.ALTER_DATA
    SIZE = 11

    @property
    def vector(self) -> tuple[float, float, float, float, float, float]:
        return (self.dx, self.dy, self.dz, self.rx, self.ry, self.rz)

    def encode(self) -> bytes:
        echo = _int("ALTER_DATA", "echo", self.cycle, 0, 255)
        try:  # MSG-5, all six at once; a value it refuses is named by _checked_counts
            counts = (
                round(self.dx * MM), round(self.dy * MM), round(self.dz * MM),
                round(self.rx * DEG), round(self.ry * DEG), round(self.rz * DEG),
            )  # fmt: skip
            if min(counts) < STEP_MIN or max(counts) > STEP_MAX:
                counts = self._checked_counts()
        except (ValueError, OverflowError):  # nan, infinite
            counts = self._checked_counts()
        c0, c1, c2, c3, c4, c5 = counts
        # a pair (a, b) in three bytes, low bits first, is the 24-bit number a | b << 12
        bits = (
            (c0 & 0xFFF) | (c1 & 0xFFF) << 12 | (c2 & 0xFFF) << 24
            | (c3 & 0xFFF) << 36 | (c4 & 0xFFF) << 48 | (c5 & 0xFFF) << 60
        )  # fmt: skip
        return bytes((self.TYPE, echo)) + bits.to_bytes(9, "little")

    def _checked_counts(self) -> tuple[int, ...]:
        """The counts, or :class:`FieldRangeError` naming the first value refused."""
        return tuple(
            _count("ALTER_DATA", axis, value, MM if i < 3 else DEG, STEP_MIN, STEP_MAX)
            for i, (axis, value) in enumerate(zip(AXES, self.vector, strict=True))
        )

    @classmethod
    def decode(cls, payload: bytes) -> AlterData:
        _length(payload, cls.SIZE, "ALTER_DATA")
        counts = []
        for i in range(2, 11, 3):
            b0, b1, b2 = payload[i], payload[i + 1], payload[i + 2]
            counts += [b0 | (b1 & 0x0F) << 8, b1 >> 4 | b2 << 4]
        signed = [c - 0x1000 if c & 0x800 else c for c in counts]
        return cls(payload[1], *(c / MM for c in signed[:3]), *(c / DEG for c in signed[3:]))


@dataclass(frozen=True, slots=True)
class LocationQuery:
    """Host -> controller: send a LOCATION_REPORT."""

    TYPE = MsgType.LOCATION_QUERY

    def encode(self) -> bytes:
        return bytes((self.TYPE,))

    @classmethod
    def decode(cls, payload: bytes) -> LocationQuery:
        _length(payload, 1, "LOCATION_QUERY")
        return cls()


Message = AlterStart | CycleRequest | LocationReport | AlterEnd | Error | AlterData | LocationQuery
CLASSES: dict[int, type] = {
    cls.TYPE: cls
    for cls in (AlterStart, CycleRequest, LocationReport, AlterEnd, Error, AlterData, LocationQuery)
}


def _length(payload: bytes, expected: int, name: str) -> None:
    if len(payload) != expected:
        raise MessageError(f"{name} payload is {len(payload)} bytes; expected {expected}")


def _enum(enum: type[IntEnum], value: int, name: str) -> IntEnum:
    try:
        return enum(value)
    except ValueError:
        allowed = ", ".join(str(int(m)) for m in enum)
        raise MessageError(f"{name} = {value}; allowed {allowed}") from None


def encode(message: Message) -> bytes:
    """The payload bytes of ``message``."""
    return message.encode()


def decode(payload: bytes) -> Message:
    """The message in ``payload``; :class:`MessageError` if there is none."""
    if not payload:
        raise MessageError("empty payload")
    cls = CLASSES.get(payload[0])
    if cls is None:
        known = ", ".join(f"{t:#04x} {MsgType(t).name}" for t in CLASSES)
        raise MessageError(f"unknown message type {payload[0]:#04x}; known: {known}")
    return cls.decode(bytes(payload))

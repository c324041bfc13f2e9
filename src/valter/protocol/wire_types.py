"""The vocabulary of the ALTER messages (protocols/val2-alter.md, "Application layer"):
message types, mode and status bits, end reasons, error codes, the protocol version, the
errors of the codec, the wire resolutions (0.01 mm, 0.001 deg, 0.01 deg for feedback) and
the range-checked conversions every message field goes through (MSG-5: nearest count, ties
to even). :mod:`valter.protocol.messages` builds the messages from these."""

from __future__ import annotations

from enum import IntEnum, IntFlag

#: the names the package :mod:`valter.protocol` re-exports
__all__ = [
    "PROTOCOL_VERSION",
    "AlterMode",
    "EndReason",
    "ErrorCode",
    "FieldRangeError",
    "MessageError",
    "MsgType",
    "Status",
    "VersionError",
]


class MsgType(IntEnum):
    ALTER_START = 0x01  # controller -> host
    CYCLE_REQUEST = 0x02  # controller -> host, once per cycle
    LOCATION_REPORT = 0x03  # controller -> host
    ALTER_END = 0x04  # controller -> host (ended), host -> controller (please end)
    ERROR = 0x05  # either direction
    ALTER_DATA = 0x11  # host -> controller, the reply to a CYCLE_REQUEST
    LOCATION_QUERY = 0x12  # host -> controller


class AlterMode(IntFlag):
    """ALTER mode bits, as V+'s ALTON: bit 0 cumulative, bit 1 WORLD (clear: TOOL)."""

    CUMULATIVE = 0x01
    WORLD = 0x02


class Status(IntFlag):
    """Controller status bits in every CYCLE_REQUEST."""

    MOVING = 0x01  # the trajectory generator is moving the arm
    STEP_CLAMPED = 0x02  # the last increment applied exceeded the per-cycle limit
    TOTAL_CLAMPED = 0x04  # the total offset reached the cumulative limit
    REPLY_MISSED = 0x08  # the reply due for this cycle was missing or late
    WAITING = 0x10  # the program is waiting (DELAY, end of path) with ALTER active


NO_STATUS = Status(0)


class EndReason(IntEnum):
    PROGRAM = 1  # ALTOFF executed, or the program ended
    HOST_REQUEST = 2  # the host sent ALTER_END
    ERROR = 3  # an ERROR stopped the arm (sent just before)
    ABORT = 4  # operator ABORT, E-stop or controller shutdown


class ErrorCode(IntEnum):
    REPLY_TIMEOUT = 1  # more consecutive missing replies than timeout_cycles
    BAD_CYCLE = 2  # ALTER_DATA echoing a cycle that was never requested (arg: the echo)
    JOINT_LIMIT = 3  # arg: joint number 1..6
    JOINT_SPEED = 4  # arg: joint number 1..6
    OUT_OF_RANGE = 5  # location out of reach
    SINGULARITY = 6  # arg: 1 shoulder, 2 elbow, 3 wrist
    ESTOP = 7
    PROTOCOL = 8  # undecodable or unexpected message (arg: its type byte)
    NOT_ACTIVE = 9  # ALTER_DATA or ALTER_END while no ALTER is active
    HOST_FAULT = 10  # host side: sensors lost or a safety limit hit (host -> controller)
    VERSION = 11  # the peer speaks another protocol version (arg: the sender's version)


PROTOCOL_VERSION = 2  # val2-alter/2 (spec VER-1)
V1_ALTER_START_SIZE = 17  # a 17-byte ALTER_START is version 1 (spec VER-2)


class MessageError(ValueError):
    """A payload that is not a valid application message."""


class VersionError(MessageError):
    """An ALTER_START of a protocol version this implementation does not speak (VER-2)."""

    def __init__(self, version: int) -> None:
        super().__init__(
            f"ALTER_START of protocol version {version} (val2-alter/{version}); this "
            f"implementation speaks val2-alter/{PROTOCOL_VERSION} only"
        )
        self.version = version


class FieldRangeError(ValueError):
    """A field value outside what its wire field can carry or the spec allows."""

    def __init__(self, message: str, field: str, value: float, low: float, high: float):
        super().__init__(
            f"{message}.{field} = {value:g} outside the allowed range [{low:g}, {high:g}]"
        )
        self.field, self.value, self.low, self.high = field, value, low, high


MM = 100  # wire counts per mm (0.01 mm)
DEG = 1000  # wire counts per degree (0.001 deg)
JOINT_FB = 100  # CYCLE_REQUEST joint feedback: counts per degree (0.01 deg)
STEP_BITS = 12
STEP_MIN, STEP_MAX = -(1 << (STEP_BITS - 1)), (1 << (STEP_BITS - 1)) - 1
AXES = ("dx", "dy", "dz", "rx", "ry", "rz")
STEP_MAX_MM = STEP_MAX / MM  # largest per-cycle translation ALTER_DATA carries (20.47 mm)
STEP_MAX_DEG = STEP_MAX / DEG  # largest per-cycle rotation ALTER_DATA carries (2.047 deg)
TOTAL_MAX_MM = 65535 / MM  # largest total-offset limit ALTER_START announces (655.35 mm)
TOTAL_MAX_DEG = 65535 / DEG  # largest total-offset limit ALTER_START announces (65.535 deg)


_NON_FINITE = (float("inf"), float("-inf"))


def _count(msg: str, name: str, value: float, scale: int, low: int, high: int) -> int:
    if value != value or value in _NON_FINITE:
        raise FieldRangeError(msg, name, value, low / scale, high / scale)
    count = round(value * scale)  # nearest, ties to even, in binary64 (MSG-5)
    if not low <= count <= high:
        raise FieldRangeError(msg, name, value, low / scale, high / scale)
    return count


def _int(msg: str, name: str, value: int, low: int, high: int) -> int:
    if not isinstance(value, int) or not low <= value <= high:
        raise FieldRangeError(msg, name, value, low, high)
    return int(value)

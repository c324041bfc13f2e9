"""DDCMP V4.1 frames and the sans-I/O framer (asynchronous, point-to-point form).

Frame layouts (DEC DDCMP V4.1, AA-K175A-TK; see protocols/val2-alter.md, "Link layer")::

    data      SOH  COUNTlo  QSYNC|SELECT|COUNThi  RESP  NUM  ADDR  CRC1(2)  DATA(count)  CRC2(2)
    maint.    DLE  COUNTlo  QSYNC|SELECT|COUNThi  0     0    ADDR  CRC1(2)  DATA(count)  CRC2(2)
    control   ENQ  TYPE     QSYNC|SELECT|SUBTYPE  RESP  NUM  ADDR  CRC1(2)

Bytes in, frames out: :class:`Framer` accepts bytes in arbitrary chunks and yields
:class:`DataFrame`, :class:`ControlFrame` and :class:`MaintenanceFrame` objects, or typed
:class:`FrameError` items. It never raises on any input; after an error it drops exactly
the start byte of the failed frame and hunts again, so a valid frame that begins inside the
bytes of a failed one is still found.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from enum import IntEnum

from valter.protocol.crc import TABLE, crc16

#: the names the package :mod:`valter.protocol` re-exports
__all__ = ["ControlFrame", "ControlType", "DataFrame", "FrameError", "Framer", "NakReason"]

SOH = 0x81
ENQ = 0x05
DLE = 0x90
SYN = 0x96
DEL = 0xFF
QSYNC = 0x40
SELECT = 0x80
HEADER_LEN = 8
MAX_COUNT = 0x3FFF
DEFAULT_MAX_DATA = 512
NOISE_RUN = 4096  # longest noise run held back before it is reported
STATION_ADDRESS = 1


class ControlType(IntEnum):
    ACK = 1
    NAK = 2
    REP = 3
    STRT = 6
    STACK = 7


class NakReason(IntEnum):
    HEADER_CRC = 1
    DATA_CRC = 2
    REP_RESPONSE = 3
    BUFFER_UNAVAILABLE = 8
    RECEIVER_OVERRUN = 9
    MESSAGE_TOO_LONG = 16
    HEADER_FORMAT = 17


def _seq(name: str, value: int) -> None:
    if not 0 <= value <= 255:
        raise ValueError(f"{name} = {value} outside the sequence-number range 0..255")


@dataclass(frozen=True, slots=True)
class DataFrame:
    """A DDCMP data message. ``num`` is its sequence number, ``resp`` the piggy-backed
    acknowledgement (the number of the last message received in sequence)."""

    num: int
    resp: int
    data: bytes
    addr: int = STATION_ADDRESS
    qsync: bool = False
    select: bool = False
    raw: bytes = field(default=b"", compare=False, repr=False)  # as received (FRM-4)

    def encode(self) -> bytes:
        _seq("num", self.num)
        _seq("resp", self.resp)
        count = len(self.data)
        if not 0 < count <= MAX_COUNT:
            raise ValueError(f"data length {count} outside 1..{MAX_COUNT} bytes")
        flags = (QSYNC if self.qsync else 0) | (SELECT if self.select else 0)
        return _data_bytes(flags | count >> 8, self.resp, self.num, self.addr, self.data)


def encode_data(num: int, resp: int, data: bytes) -> bytes:
    """The bytes of the data message ``num`` acknowledging ``resp``, to station 1, neither
    QSYNC nor SELECT set: :meth:`DataFrame.encode` for a sender whose counters keep
    ``num`` and ``resp`` in 0..255 and whose ``data`` has 1..:data:`MAX_COUNT` bytes
    (the link checks the length when a message is queued), so nothing is checked here."""
    count = len(data)
    return _data_bytes(count >> 8, resp, num, STATION_ADDRESS, data)


def _data_bytes(third: int, resp: int, num: int, addr: int, data: bytes) -> bytes:
    header = bytes((SOH, len(data) & 0xFF, third, resp, num, addr))
    return _with_crc(header) + _with_crc(data)


@dataclass(frozen=True, slots=True)
class MaintenanceFrame:
    """A DDCMP maintenance message (DLE); reported, never used by the link (see the spec)."""

    data: bytes
    addr: int = STATION_ADDRESS
    raw: bytes = field(default=b"", compare=False, repr=False)  # as received (FRM-4)

    def encode(self) -> bytes:
        count = len(self.data)
        if not 0 < count <= MAX_COUNT:
            raise ValueError(f"data length {count} outside 1..{MAX_COUNT} bytes")
        header = bytes((DLE, count & 0xFF, QSYNC | SELECT | count >> 8, 0, 0, self.addr))
        return _with_crc(header) + _with_crc(self.data)


@dataclass(frozen=True, slots=True)
class ControlFrame:
    """A DDCMP control message: ACK, NAK (``subtype`` = reason), REP, STRT or STACK."""

    type: ControlType
    resp: int = 0
    num: int = 0
    subtype: int = 0
    addr: int = STATION_ADDRESS
    qsync: bool = False
    select: bool = False
    raw: bytes = field(default=b"", compare=False, repr=False)  # as received (FRM-4)

    def encode(self) -> bytes:
        _seq("resp", self.resp)
        _seq("num", self.num)
        if not 0 <= self.subtype <= 0x3F:
            raise ValueError(f"subtype = {self.subtype} outside 0..63")
        flags = (QSYNC if self.qsync else 0) | (SELECT if self.select else 0)
        return _with_crc(
            bytes((ENQ, int(self.type), flags | self.subtype, self.resp, self.num, self.addr))
        )


def ack(resp: int) -> ControlFrame:
    return ControlFrame(ControlType.ACK, resp=resp)


def nak(resp: int, reason: NakReason) -> ControlFrame:
    return ControlFrame(ControlType.NAK, resp=resp, subtype=int(reason))


def rep(num: int) -> ControlFrame:
    return ControlFrame(ControlType.REP, num=num)


def strt() -> ControlFrame:
    return ControlFrame(ControlType.STRT, qsync=True, select=True)


def stack() -> ControlFrame:
    return ControlFrame(ControlType.STACK, qsync=True, select=True)


Frame = DataFrame | ControlFrame | MaintenanceFrame


@dataclass(frozen=True, slots=True)
class FrameError:
    """A received sequence that is not a valid frame. ``nak`` is the NAK reason the receiver
    reports for it (None where DDCMP sends no NAK, e.g. noise or a truncated tail);
    ``resp`` is the acknowledgement field of a data message whose header was valid (its
    data CRC was not), which DDCMP still processes; ``raw`` holds the bytes concerned."""

    kind: str
    raw: bytes
    nak: NakReason | None = None
    resp: int | None = None
    detail: str = ""


NOISE = "noise"
HEADER_CRC = "header-crc"
DATA_CRC = "data-crc"
TOO_LONG = "too-long"
HEADER_FORMAT = "header-format"
TRUNCATED = "truncated"
ADDRESS = "address"

_START = re.compile(b"[\x81\x05\x90]")
_FILL = frozenset((SYN, DEL))
_CONTROL_TYPES = frozenset(int(t) for t in ControlType)


def _with_crc(block: bytes) -> bytes:
    crc = crc16(block)
    return block + bytes((crc & 0xFF, crc >> 8))


def _crc_ok(block: bytes | memoryview) -> bool:
    crc = 0
    table = TABLE
    for byte in block:
        crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF]
    return crc == 0


class Framer:
    """Sans-I/O DDCMP receiver framing.

    ``feed(data)`` appends bytes and returns every frame or error now complete, in stream
    order. Bytes that cannot start a frame are reported as one ``noise`` error per run, a
    run of SYN and DEL fill only is dropped silently (FRM-8: the whole run decides); a run
    is reported once the next start byte (or ``close()``) shows where it ends, or in slices
    of :data:`NOISE_RUN` bytes, so the items do not depend on how the stream was split into
    chunks (FRM-17). ``close()`` reports an incomplete frame left at the end of the stream
    as ``truncated``. ``max_data`` bounds the data count accepted (longer: NAK reason 16).

    Only the first error after a valid frame carries a NAK reason: once sync is lost, the
    false starts found while hunting are reported without one (as pydecnet and DDCMP's
    "header CRC" resynchronisation do), FRM-9.
    """

    def __init__(self, max_data: int = DEFAULT_MAX_DATA) -> None:
        if not 1 <= max_data <= MAX_COUNT:
            raise ValueError(f"max_data = {max_data} outside 1..{MAX_COUNT}")
        self.max_data = max_data
        self._buf = bytearray()
        self._synced = True
        self._consumed = 0  # bytes dropped from the front of the buffer so far

    def resync(self) -> None:
        """A new line was opened (FRM-7): drop a partial frame held from the old one and
        start in sync. Stream offsets go on counting (the dropped bytes included)."""
        self._consumed += len(self._buf)
        self._buf.clear()
        self._synced = True

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame | FrameError]:
        return [item for item, _ in self.feed_with_ends(data)]

    def feed_with_ends(
        self, data: bytes | bytearray | memoryview
    ) -> list[tuple[Frame | FrameError, int]]:
        """As :meth:`feed`, each item with the stream offset just after its last byte
        (bytes counted since the framer was made), for arrival times (TIM-10)."""
        buf = self._buf
        buf += data
        base = self._consumed
        out: list[tuple[Frame | FrameError, int]] = []
        pos = 0
        while True:
            match = _START.search(buf, pos)
            if match is None:
                # Hold a noise run until its end is known, so the items reported do not
                # depend on how the stream was chunked (bounded by NOISE_RUN).
                # A longer run is reported in slices of exactly NOISE_RUN bytes, which
                # fall at the same stream offsets however the reads split (FRM-17).
                slices = []
                while len(buf) - pos >= NOISE_RUN:
                    slices.append(self._noise(bytes(buf[pos : pos + NOISE_RUN])))
                    pos += NOISE_RUN
                out += [(item, base + pos) for item in slices if item is not None]
                break
            start = match.start()
            if start > pos:
                noise = self._noise(bytes(buf[pos:start]))
                if noise is not None:
                    out.append((noise, base + start))
                pos = start
            if len(buf) - pos < HEADER_LEN:
                break
            item, used = self._parse(buf, pos)
            if item is None:  # need more bytes
                break
            if isinstance(item, FrameError) and item.kind != ADDRESS:
                if not self._synced:
                    item = replace(item, nak=None)
                self._synced = False
            else:  # a valid frame (for this station or not) restores sync (FRM-7)
                self._synced = True
            pos += used
            out.append((item, base + pos))
        del buf[:pos]
        self._consumed = base + pos
        return out

    def _noise(self, junk: bytes) -> FrameError | None:
        """A run of bytes that start no frame: reported unless it is SYN and DEL fill."""
        if all(b in _FILL for b in junk):
            return None
        self._synced = False
        return FrameError(NOISE, junk)

    def close(self) -> list[Frame | FrameError]:
        """End of stream: report a partial frame left in the buffer, then reset. Frames that
        lie wholly inside the unfinished one (it may be a false start) are still reported."""
        rest = bytes(self._buf)
        self._consumed += len(rest)
        self._buf.clear()
        out: list[Frame | FrameError] = []
        if not rest:
            return out
        if rest[0] not in (SOH, ENQ, DLE):
            noise = self._noise(rest)
            return [] if noise is None else [noise]
        out.append(FrameError(TRUNCATED, rest, detail=f"{len(rest)} bytes of an unfinished frame"))
        inner = Framer(self.max_data)
        found = inner.feed(rest[1:]) + inner.close()
        out += [item for item in found if not isinstance(item, FrameError)]
        return out

    def _parse(self, buf: bytearray, pos: int) -> tuple[Frame | FrameError | None, int]:
        header = bytes(buf[pos : pos + HEADER_LEN])
        if not _crc_ok(header):
            return FrameError(HEADER_CRC, header[:1], nak=NakReason.HEADER_CRC), 1
        kind = header[0]
        if kind == ENQ:
            if header[1] not in _CONTROL_TYPES:
                return (
                    FrameError(
                        HEADER_FORMAT,
                        header,
                        nak=NakReason.HEADER_FORMAT,
                        detail=f"control type {header[1]} not in {sorted(_CONTROL_TYPES)}",
                    ),
                    1,
                )
            if header[5] != STATION_ADDRESS:
                return _foreign(header), HEADER_LEN
            return (
                ControlFrame(
                    ControlType(header[1]),
                    resp=header[3],
                    num=header[4],
                    subtype=header[2] & 0x3F,
                    addr=header[5],
                    qsync=bool(header[2] & QSYNC),
                    select=bool(header[2] & SELECT),
                    raw=header,
                ),
                HEADER_LEN,
            )
        count = header[1] | (header[2] & 0x3F) << 8
        if count == 0:
            return (
                FrameError(HEADER_FORMAT, header, nak=NakReason.HEADER_FORMAT, detail="count 0"),
                1,
            )
        if count > self.max_data:
            return (
                FrameError(
                    TOO_LONG,
                    header,
                    nak=NakReason.MESSAGE_TOO_LONG,
                    detail=f"count {count} > {self.max_data}",
                ),
                1,
            )
        total = HEADER_LEN + count + 2
        if len(buf) - pos < total:
            return None, 0
        body = bytes(buf[pos + HEADER_LEN : pos + total])
        if not _crc_ok(body):
            resp = header[3] if kind == SOH else None
            return (
                FrameError(
                    DATA_CRC,
                    header + body,
                    nak=NakReason.DATA_CRC,
                    resp=resp,
                    detail=f"count {count}",
                ),
                1,
            )
        data = body[:-2]
        if header[5] != STATION_ADDRESS:
            return _foreign(header + body), total
        if kind == DLE:
            return MaintenanceFrame(data, addr=header[5], raw=header + body), total
        return (
            DataFrame(
                num=header[4],
                resp=header[3],
                data=data,
                addr=header[5],
                qsync=bool(header[2] & QSYNC),
                select=bool(header[2] & SELECT),
                raw=header + body,
            ),
            total,
        )


def _foreign(raw: bytes) -> FrameError:
    """A valid frame for another station: discarded, no NAK, sync kept (FRM-16)."""
    return FrameError(
        ADDRESS,
        raw,
        detail=f"address {raw[5]}; this point-to-point link uses {STATION_ADDRESS} (FRM-16)",
    )

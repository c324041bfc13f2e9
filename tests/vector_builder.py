"""Builds the golden vectors in protocols/vectors/ from the reference codec.

The JSON files are the contract; this script only writes them. ``python -m
tests.vector_builder --write`` regenerates them after a deliberate protocol change (review
the diff!); ``tests/test_protocol_vectors.py`` fails if the files and this builder drift
apart, and runs every vector through the codec in both directions.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from tests.link_vectors import link_file
from tests.vector_rules import rules
from valter import protocol
from valter.protocol import ddcmp
from valter.protocol.crc import crc16
from valter.protocol.ddcmp import DataFrame, Framer, NakReason
from valter.protocol.describe import describe, message_fields

VECTORS = Path(__file__).resolve().parent.parent / "protocols" / "vectors"


def _frames(data: bytes) -> list[dict[str, Any]]:
    framer = Framer()
    return [describe(item) for item in framer.feed(data) + framer.close()]


def _vector(name: str, description: str, data: bytes) -> dict[str, Any]:
    return {
        "name": name,
        "rules": rules(name),
        "description": description,
        "hex": data.hex(" "),
        "items": _frames(data),
    }


MESSAGES = [
    (
        "alter-start-default",
        protocol.AlterStart(protocol.AlterMode.CUMULATIVE | protocol.AlterMode.WORLD),
    ),
    (
        "alter-start-tool-noncumulative",
        protocol.AlterStart(protocol.AlterMode(0), reply_lead=2, feedback_joints=0),
    ),
    (
        "alter-start-max",
        protocol.AlterStart(
            protocol.AlterMode.WORLD, 65535, 4, 255, 6, 20.47, 2.047, 655.35, 65.535, 65535
        ),
    ),
    ("cycle-request-no-feedback", protocol.CycleRequest(0)),
    (
        "cycle-request-two-joints",
        protocol.CycleRequest(
            1234, protocol.Status.MOVING | protocol.Status.REPLY_MISSED, 2, (-12.34, 225.0)
        ),
    ),
    (
        "cycle-request-six-joints-limits",
        protocol.CycleRequest(
            65535, protocol.Status(0x1F), 5, (327.67, -327.68, 0.01, -0.01, 266.0, -266.0)
        ),
    ),
    (
        "location-report",
        protocol.LocationReport(
            7,
            600.25,
            -150.5,
            432.18,
            90.0,
            -180.0,
            179.999,
            (0.0, 90.0, -90.0, 0.0, 45.5, -266.0),
            lefty=False,
            below=True,
            flip=True,
        ),
    ),
    ("alter-end-program", protocol.AlterEnd(99, protocol.EndReason.PROGRAM)),
    ("alter-end-host-request", protocol.AlterEnd(65535, protocol.EndReason.HOST_REQUEST)),
    ("error-reply-timeout", protocol.Error(300, protocol.ErrorCode.REPLY_TIMEOUT, 4)),
    ("error-joint-limit", protocol.Error(12, protocol.ErrorCode.JOINT_LIMIT, 5)),
    ("error-host-fault-negative-arg", protocol.Error(0, protocol.ErrorCode.HOST_FAULT, -32768)),
    ("alter-data-zero", protocol.AlterData(0)),
    ("alter-data-example", protocol.AlterData(7, 1.23, -20.48, 20.47, 0.001, -2.048, 2.047)),
    ("alter-data-max", protocol.AlterData(255, 20.47, 20.47, 20.47, 2.047, 2.047, 2.047)),
    ("alter-data-min", protocol.AlterData(128, -20.48, -20.48, -20.48, -2.048, -2.048, -2.048)),
    ("alter-data-resolution", protocol.AlterData(1, 0.01, -0.01, 0.0, 0.001, -0.001, 0.0)),
    ("location-query", protocol.LocationQuery()),
    ("cycle-request-reserved-status-bits", protocol.CycleRequest(7, protocol.Status(0xE1))),
    ("error-version", protocol.Error(12, protocol.ErrorCode.VERSION, 2)),
]

INVALID_PAYLOADS = [
    ("empty", "", "empty payload"),
    ("unknown-type", "7f", "unknown message type 0x7f"),
    ("alter-data-short", "11 07 00", "ALTER_DATA payload is 3 bytes; expected 11"),
    ("alter-start-bad-mode", "01 04 60 6d 01 03 02 c8 00 f4 01 d0 07 88 13 00 00 02", "mode"),
    ("cycle-request-bad-feedback", "02 00 00 00 67", "first joint 6"),
    ("cycle-request-missing-joints", "02 00 00 00 02 00 00", "expected 9"),
    ("alter-end-bad-reason", "04 00 00 09", "ALTER_END.reason = 9"),
    ("error-bad-code", "05 00 00 63 00 00", "ERROR.code = 99"),
    ("alter-start-version-1", "01 03 60 6d 01 03 02 c8 00 f4 01 d0 07 88 13 00 00",
     "val2-alter/1"),
    ("alter-start-version-3", "01 03 60 6d 01 03 02 c8 00 f4 01 d0 07 88 13 00 00 03",
     "val2-alter/3"),
    ("location-report-o-190",
     protocol.LocationReport(0, 0, 0, 0, 0, 0, 0, (0,) * 6).encode()[:15].hex(" ")
     + " 30 e6 02 00" + " 00" * 33, "LOCATION_REPORT.O = 190 deg"),
]  # fmt: skip

OUT_OF_RANGE = [
    ("alter-data-dx-high", {"type": "ALTER_DATA", "echo": 1, "dx": 20.48}, "dx", 20.48),
    ("alter-data-rz-low", {"type": "ALTER_DATA", "echo": 1, "rz": -2.049}, "rz", -2.049),
    ("alter-data-echo", {"type": "ALTER_DATA", "echo": 256}, "echo", 256),
    (
        "alter-data-dx-rounds-off-range",
        {"type": "ALTER_DATA", "echo": 1, "dx": 20.475},
        "dx",
        20.475,
    ),
    ("cycle-request-cycle", {"type": "CYCLE_REQUEST", "cycle": 65536}, "cycle", 65536),
    (
        "cycle-request-joint",
        {"type": "CYCLE_REQUEST", "cycle": 0, "joints": [400.0]},
        "joints[0]",
        400.0,
    ),
    (
        "alter-start-lead",
        {"type": "ALTER_START", "mode": ["CUMULATIVE"], "reply_lead": 5},
        "reply_lead",
        5,
    ),
    (
        "location-report-angle",
        {
            "type": "LOCATION_REPORT",
            "cycle": 0,
            "x": 0,
            "y": 0,
            "z": 0,
            "o": 190.0,
            "a": 0,
            "t": 0,
            "joints": [0, 0, 0, 0, 0, 0],
        },
        "o",
        190.0,
    ),
]


def messages_file() -> dict[str, Any]:
    return {
        "description": "Application messages (payload of one DDCMP data message): payload "
        "hex and fields. Decode payload -> fields and encode fields -> payload must both hold.",
        "vectors": [
            {
                "name": n,
                "rules": rules(n),
                "payload_hex": m.encode().hex(" "),
                "message": message_fields(m),
            }
            for n, m in MESSAGES
        ],
        "invalid_payloads": [
            {"name": n, "rules": rules(n), "payload_hex": h, "error_contains": e}
            for n, h, e in INVALID_PAYLOADS
        ],
        "out_of_range": [
            {"name": n, "rules": rules(n), "message": f, "field": fld, "value": v}
            for n, f, fld, v in OUT_OF_RANGE
        ],
    }


def _data(num: int, resp: int, payload: bytes) -> bytes:
    return DataFrame(num=num, resp=resp, data=payload).encode()


def frames_file() -> dict[str, Any]:
    req = protocol.CycleRequest(5, protocol.Status.MOVING, 0, (10.0, 20.0)).encode()
    reply = protocol.AlterData(5, dz=0.5).encode()
    good = _data(3, 2, req)
    bad_header = bytearray(good)
    bad_header[4] ^= 0x01
    bad_data = bytearray(good)
    bad_data[10] ^= 0x80
    long_header = bytes((ddcmp.SOH, 0x01, 0x02, 0, 1, 1))  # count 513 > 512
    long_header += crc16(long_header).to_bytes(2, "little")
    bad_type = bytes((ddcmp.ENQ, 4, 0, 0, 0, 1))
    bad_type += crc16(bad_type).to_bytes(2, "little")
    maint = bytes((ddcmp.DLE, 2, 0x00, 5, 6, 1))
    maintenance = maint + crc16(maint).to_bytes(2, "little") + b"\x01\x02"
    maintenance += crc16(b"\x01\x02").to_bytes(2, "little")
    vectors = [
        _vector("crc-check-value", "CRC-16 of ASCII 123456789 is 0xBB3D: data frame of it",
                _data(1, 0, b"123456789")),
        _vector("ack", "ACK acknowledging message 17", ddcmp.ack(17).encode()),
        _vector("strt", "STRT (QSYNC and SELECT set)", ddcmp.strt().encode()),
        _vector("stack", "STACK", ddcmp.stack().encode()),
        _vector("rep", "REP asking about message 200", ddcmp.rep(200).encode()),
        *[
            _vector(f"nak-{r.name.lower().replace('_', '-')}", f"NAK reason {int(r)}",
                    ddcmp.nak(9, r).encode())
            for r in NakReason
        ],
        _vector("data-cycle-request", "CYCLE_REQUEST in data message num 3", good),
        _vector("data-alter-data", "ALTER_DATA in data message num 255, resp 3",
                _data(255, 3, reply)),
        _vector("sequence-wrap", "num 255 then num 0 (the sequence wraps modulo 256)",
                _data(255, 0, reply) + _data(0, 0, reply)),
        _vector("data-qsync-select", "flags QSYNC and SELECT set on a data message",
                DataFrame(num=1, resp=0, data=reply, qsync=True, select=True).encode()),
        _vector("data-max-count", "512-byte data message (the reference receiver's limit)",
                _data(1, 0, bytes(range(256)) * 2)),
        _vector("bad-header-crc", "header CRC broken by one bit: NAK reason 1, resync",
                bytes(bad_header)),
        _vector("bad-data-crc", "data CRC broken by one bit: NAK reason 2, RESP still valid",
                bytes(bad_data)),
        _vector("truncated-header", "a header cut after 5 bytes", good[:5]),
        _vector("truncated-data", "a data message cut before its data CRC", good[:-2]),
        _vector("over-long-count", "count 513 exceeds the receive buffer: NAK reason 16",
                long_header),
        _vector("unknown-control-type", "ENQ with TYPE 4: NAK reason 17", bad_type),
        _vector("noise-before-frame", "noise bytes, then a valid frame",
                bytes.fromhex("00 13 37 fe 42") + good),
        _vector("fill-between-frames", "SYN and DEL fill between frames is dropped silently",
                bytes((ddcmp.SYN,) * 4) + good + bytes((ddcmp.DEL,)) + ddcmp.ack(3).encode()),
        _vector("false-start-in-noise", "a stray SOH in noise, then a valid frame",
                bytes.fromhex("81 00 ff") + good),
        _vector("frame-inside-failed-frame",
                "a broken header whose 8 bytes contain the start of a valid frame",
                bytes.fromhex("81 07 00") + good),
        _vector("noise-burst-no-nak",
                "a burst of noise, then a broken header: no NAK for either (out of sync)",
                bytes.fromhex("00 13 37") + bytes(bad_header)),
        _vector("foreign-address", "a valid frame for station 2: discarded, no NAK, in sync",
                DataFrame(num=3, resp=2, data=req, addr=2).encode() + ddcmp.ack(3).encode()),
        _vector("maintenance-as-received",
                "a maintenance message with RESP and NUM set: reported as received",
                maintenance),
    ]  # fmt: skip
    return {
        "description": "Byte streams as a receiver sees them and the frames or errors it "
        "must report, in order (the objects `valter decode` prints).",
        "vectors": vectors,
    }


FILES = {"messages.json": messages_file, "frames.json": frames_file, "link.json": link_file}


def render(name: str) -> str:
    return json.dumps(FILES[name](), indent=1) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--write", action="store_true", help="rewrite protocols/vectors/*.json")
    args = parser.parse_args()
    for name in FILES:
        text = render(name)
        if args.write:
            (VECTORS / name).write_text(text)
        print(f"{name}: {len(text)} bytes")


if __name__ == "__main__":
    main()

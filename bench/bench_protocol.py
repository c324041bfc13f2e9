"""Codec throughput: encode + decode of ALTER frames, and bytes per second through the framer."""

from __future__ import annotations

import time

from valter.protocol.ddcmp import DataFrame, Framer
from valter.protocol.link import Link, link_up
from valter.protocol.messages import AlterData, CycleRequest, Status, decode

TITLE = "Protocol codec (valter.protocol)"


def _rate(fn, seconds: float) -> tuple[float, int]:
    n, start = 0, time.perf_counter()
    deadline = start + seconds
    while time.perf_counter() < deadline:
        fn()
        n += 1
    return n / (time.perf_counter() - start), n


def run(quick: bool) -> str:
    seconds = 0.5 if quick else 3.0
    reply = AlterData(7, dx=0.12, dz=-0.5, ry=0.01)
    request = CycleRequest(1234, Status.MOVING, 2, (10.0, -20.0))
    framer = Framer()

    def reply_round_trip() -> None:
        wire = DataFrame(num=5, resp=4, data=reply.encode()).encode()
        (frame,) = framer.feed(wire)
        decode(frame.data)

    def request_round_trip() -> None:
        wire = DataFrame(num=5, resp=4, data=request.encode()).encode()
        (frame,) = framer.feed(wire)
        decode(frame.data)

    stream = b"".join(
        DataFrame(num=i & 0xFF, resp=0, data=AlterData(i & 0xFF).encode()).encode()
        for i in range(2000)
    )

    def framer_stream() -> None:
        Framer().feed(stream)

    a, b = Link(ack_delay=0.0), Link(ack_delay=0.0)
    link_up(a, b)
    payload_req, payload_rep = request.encode(), reply.encode()

    def link_cycle() -> None:
        a.send(payload_req, 0.0)
        b.receive(a.data_to_send(), 0.0)
        b.send(payload_rep, 0.0)
        a.receive(b.data_to_send(), 0.0)

    rows = []
    for name, fn, unit_bytes in (
        ("ALTER_DATA encode + frame + deframe + decode", reply_round_trip, 21),
        ("CYCLE_REQUEST encode + frame + deframe + decode", request_round_trip, 19),
        ("two DDCMP links, one request and one reply each way", link_cycle, 40),
    ):
        rate, n = _rate(fn, seconds)
        rows.append(f"| {name} | {rate:,.0f} /s | {rate * unit_bytes / 1e6:.2f} MB/s | {n:,} |")
    rate, n = _rate(framer_stream, seconds)
    rows.append(
        f"| framer over a 2,000-frame stream ({len(stream):,} B) | {rate * 2000:,.0f} frames/s"
        f" | {rate * len(stream) / 1e6:.2f} MB/s | {n * 2000:,} |"
    )
    at_38400 = 38400 / 10
    return "\n".join(
        [
            "| operation | rate | bytes through | operations timed |",
            "|---|---|---|---|",
            *rows,
            "",
            f"A 38400-baud line carries {at_38400:,.0f} bytes/s each way, so the codec is not the"
            " bottleneck of the exchange by two to three orders of magnitude.",
        ]
    )

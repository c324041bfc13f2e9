"""The link traces of protocols/vectors/link.json: two DDCMP stations over a scripted line
(deliver, corrupt, drop, duplicate), the transcript of every frame; built by
tests/vector_builder.py, replayed by tests/test_protocol_vectors.py."""

from __future__ import annotations

from typing import Any

from tests.vector_rules import rules
from valter.protocol import ddcmp
from valter.protocol.ddcmp import Framer
from valter.protocol.link import Link
from valter.protocol.messages import CycleRequest


def run_script(script: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Runs two links, A and B, over a scripted line; returns the transcript of frames."""
    links = {"A": Link(rep_timeout=0.1, ack_delay=0.0), "B": Link(rep_timeout=0.1, ack_delay=0.0)}
    transcript: list[dict[str, Any]] = []
    in_flight: dict[str, bytes] = {"A": b"", "B": b""}
    for step in script:
        now = step["t"]
        op = step["op"]
        who = step.get("who", "A")
        if op == "start":
            links[who].start(now)
        elif op == "send":
            links[who].send(bytes.fromhex(step["payload"]), now)
        elif op == "tick":
            links[who].tick(now)
        elif op == "restack":  # a STACK repeated by the peer (our ACK to it was lost)
            in_flight[who] += ddcmp.stack().encode()
        for side in ("A", "B"):
            in_flight[side] += links[side].data_to_send()
        if op in ("deliver", "corrupt", "drop", "duplicate"):
            framer = Framer()
            frames = framer.feed(in_flight[who])
            in_flight[who] = b""
            peer = "B" if who == "A" else "A"
            for i, frame in enumerate(frames):
                raw = frame.encode()
                line = raw
                if op == "corrupt" and i == step.get("index", 0):
                    line = raw[:-1] + bytes((raw[-1] ^ 0x01,))
                if op == "drop" and i == step.get("index", 0):
                    line = b""
                if op == "duplicate" and i == step.get("index", 0):
                    line = raw + raw
                events = links[peer].receive(line, now)
                transcript.append(
                    {
                        "t": now,
                        "from": who,
                        "sent_hex": raw.hex(" "),
                        "line_hex": line.hex(" "),
                        "events": [type(e).__name__ for e in events],
                    }
                )
                in_flight[peer] += links[peer].data_to_send()
    return transcript


def _script_pair() -> list[dict[str, Any]]:
    steps = [("start", "A"), ("start", "B")] + [("deliver", w) for w in "ABAB"]
    return [{"t": 0.0, "op": op, "who": who} for op, who in steps]


def link_file() -> dict[str, Any]:
    payload = CycleRequest(0).encode().hex(" ")
    start = _script_pair()
    send = {"t": 1.0, "op": "send", "who": "A", "payload": payload}

    def steps(t: float, *ops: str) -> list[dict[str, Any]]:
        return [{"t": t, "op": op, "who": who} for op, who in (o.split(":") for o in ops)]

    scripts = {
        "startup": start,
        "corrupted-frame-nak-retransmit": [
            *start,
            send,
            *steps(1.0, "corrupt:A", "deliver:B", "deliver:A", "deliver:B"),
        ],
        "dropped-frame-rep-recovery": [
            *start,
            send,
            *steps(1.0, "drop:A"),
            *steps(1.2, "tick:A", "deliver:A", "deliver:B", "deliver:A", "deliver:B"),
        ],
        "duplicated-frame-suppressed": [*start, send, *steps(1.0, "duplicate:A", "deliver:B")],
        "stack-while-running": [*start, *steps(1.0, "restack:A", "deliver:A", "deliver:B")],
    }
    return {
        "description": "Link exchanges between two stations A and B (rep_timeout 0.1 s, "
        "ack_delay 0): the script of operations and the transcript of every frame sent, what "
        "the line delivered and the receiver's events.",
        "traces": [
            {
                "name": name,
                "rules": rules(name),
                "script": script,
                "transcript": run_script(script),
            }
            for name, script in scripts.items()
        ],
    }

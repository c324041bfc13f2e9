"""``valter-gateway --replay RUN.mcap``: rerun the reply path offline and compare.

The recording holds, per cycle, the inputs of the correction (``/gateway/correction``,
:class:`gateway.records.CorrectionEntry`: the joints the reply was computed at and those
its linearisation was prepared at, and which sample, by key and sequence number), the
accepted samples (``/sensor``), each session's ALTER_START and LOCATION_REPORT and the
config used (``/config``). The replay drives a :class:`gateway.reply.ReplyPath`, the
object the live loop uses, with the same calls in the same order (location, then per
cycle: request, prepare the next), taking the joints from the recording instead of the
controller's feedback. The sample *selection* (freshness, lockstep wait) is taken from the
recording, since it depended on arrival times; everything after it (error, PV law,
redundancy, clamps, mode, encoding) is recomputed and each reply's bytes compared with the
recorded ones, and, in a recording whose ``/gateway/correction`` schema has them (version
3), the surface estimate's incidence and the standoff prediction too.

The replies are taken in the order the gateway computed them, not the file's: the loop
records a read's replies after the read, but an ALTER_END of the same read at once, so the
replies to the last requests before the controller's ALTER_END follow it in the file (and
may follow the next ALTER_START). The controller's ALTER_END names its last request's cycle
(MSG-10); a reply recorded after it to a cycle not later than that one belongs to the ended
session and is replayed there (:func:`in_reply_order`; the slack records them within
milliseconds, long before the next ALTER_START can come, TIM-6). Every recorded reply is compared:
one the replay cannot place in an ALTER session is a difference, never skipped.

The recording must hold every reply the gateway wrote: its ``/gateway/summary`` names
``replies_written``, and a recording with fewer corrections than that is not reproduced
(``missing`` says how many are absent). A recording cut short (SIGKILL) has no summary:
its recorded replies are compared and ``truncated`` says it may lack the last ones.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from gateway.config import build_config
from gateway.records import CorrectionEntry, estimate_of
from gateway.reply import ReplyPath
from gateway.safety import measurement_of
from valter.bus.codec import SchemaError, decode
from valter.bus.payloads import UltrasoundEcho, UltrasoundSample
from valter.protocol import AlterStart, CycleRequest, Cycles, LocationReport
from valter.protocol.describe import message_from_fields
from valter.recording import RecordedMessage, read_recording


@dataclass(frozen=True)
class ReplayResult:
    """Replies compared, sessions, the first difference (None when every reply matched),
    whether the file was cut short, and how many replies the gateway wrote that the
    recording lacks (None when it does not say how many it wrote)."""

    replies: int
    sessions: int
    first_difference: str | None
    truncated: bool
    missing: int | None = None
    #: replies the recording holds (``/gateway/correction``); all were compared when ok
    recorded: int = 0

    @property
    def ok(self) -> bool:
        return (
            self.first_difference is None
            and self.replies > 0
            and self.replies == self.recorded
            and not self.missing
        )


class _Joints:
    """The joints the replay's reply path asks for: those the current entry's reply was
    computed at, and for the next cycle those the next entry's linearisation was
    prepared at (the live loop's prediction, as recorded)."""

    def __init__(self, entries: list[CorrectionEntry]) -> None:
        self._entries = entries
        self._next = 0
        self.now: list[float] = []

    def take(self) -> CorrectionEntry:
        entry = self._entries[self._next]
        self._next += 1
        self.now = entry.joints_deg
        return entry

    def reset(self, _report: LocationReport) -> None:
        """The recording's joints need no feedback."""

    def observe(self, _request: CycleRequest) -> None:
        """The recording's joints need no feedback."""

    def at(self, _cycle: int) -> list[float]:
        return self.now

    def predict(self, cycle: int) -> list[float]:
        if self._next < len(self._entries) and self._entries[self._next].cycle == cycle:
            return self._entries[self._next].linearized_at_deg
        return self.now


def _not_after(cycle: int, last: int) -> bool:
    """``cycle`` is ``last`` or before it, on the 16-bit cycle counter."""
    return 0 <= last - Cycles.unwrap(cycle, last) < Cycles.WIRE // 2


def in_reply_order(messages: list[RecordedMessage]) -> list[RecordedMessage]:
    """``messages`` with each reply (``/gateway/correction``) recorded after a controller's
    ``/alter/end`` to a cycle not later than the one it names (MSG-10: its last request)
    moved before that end, in their order. The next ``/alter/start`` or the first reply to
    a later cycle ends the search: what follows is the next session's (a controller that
    restarted counts cycles anew, so a later session's can be lower)."""
    out: list[RecordedMessage] = []
    end: tuple[int, int] | None = None  # where the last /alter/end is in out, its cycle
    for msg in messages:
        if msg.topic == "/alter/end":
            end = (len(out), msg.data["cycle"])
        elif msg.topic == "/alter/start":
            end = None
        elif msg.topic == "/gateway/correction" and end is not None:
            at, last = end
            if _not_after(msg.data["cycle"], last):
                out.insert(at, msg)
                end = (at + 1, last)
                continue
            end = None
        out.append(msg)
    return out


def replay(path: str | Path) -> ReplayResult:
    rec = read_recording(path)
    configs = rec.topic("/config")
    if not configs:
        raise ValueError(f"{path}: no /config message; not a valter-gateway recording")
    config = build_config(configs[0].data, f"{path} /config")
    samples: dict[tuple[str, int], UltrasoundEcho | UltrasoundSample] = {}
    for msg in rec.topic("/sensor"):
        if msg.data.get("verdict") != "accepted":
            continue
        try:
            sample = decode(json.dumps(msg.data["payload"]))
            if not isinstance(sample, UltrasoundEcho | UltrasoundSample):
                raise SchemaError(sample.SCHEMA, "schema", sample.SCHEMA, "an ultrasound sample")
        except SchemaError as exc:
            raise ValueError(f"{path}: an accepted /sensor sample does not decode: {exc}") from None
        samples[(msg.data["key"], sample.seq)] = sample
    messages = in_reply_order(rec.messages)
    entries = [
        CorrectionEntry.from_json(m.data) for m in messages if m.topic == "/gateway/correction"
    ]
    channel = rec.schemas.get("/gateway/correction", {}).get("properties", {})
    with_estimate = "incidence_deg" in channel and "predicted_mm" in channel
    joints = _Joints(entries)
    reply_path = ReplyPath(config, joints)
    replies = 0

    def result(difference: str | None) -> ReplayResult:
        summaries = rec.topic("/gateway/summary")
        written = summaries[-1].data["replies_written"] if summaries else None
        missing = None if written is None else max(0, written - len(entries))
        return ReplayResult(
            replies, reply_path.session, difference, rec.truncated, missing, len(entries)
        )

    for msg in messages:
        if msg.topic == "/alter/start":
            start = message_from_fields(msg.data)
            assert isinstance(start, AlterStart)
            reply_path.on_start(start, 0.0)
        elif msg.topic == "/alter/end":
            reply_path.on_end()
        elif msg.topic == "/alter/location":
            report = message_from_fields(msg.data)
            assert isinstance(report, LocationReport)
            reply_path.on_location(report)
        elif msg.topic == "/gateway/correction":
            d = joints.take()
            m = None
            if d.sample_key is not None:
                sample = samples.get((d.sample_key, d.sample_seq))
                if sample is None:
                    return result(
                        f"cycle {d.cycle}: sample {d.sample_key} seq {d.sample_seq} is not in "
                        "the recording"
                    )
                m = measurement_of(d.sample_key, sample)
            answered = reply_path.on_request(CycleRequest(d.cycle), 0, m, ())
            if answered is None:
                return result(f"cycle {d.cycle}: a reply recorded outside an ALTER session")
            got = answered[0].encode().hex()
            reply_path.prepare_next()
            replies += 1
            if got != d.reply_hex:
                return result(f"cycle {d.cycle}: recorded reply {d.reply_hex}, replay gives {got}")
            estimate = estimate_of(answered[1].correction)
            if with_estimate and estimate != (d.incidence_deg, d.predicted_mm):
                return result(
                    f"cycle {d.cycle}: recorded incidence and prediction "
                    f"{(d.incidence_deg, d.predicted_mm)}, replay gives {estimate}"
                )
    return result(None)

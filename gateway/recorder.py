"""The gateway's MCAP channels (JSON-schema, Foxglove opens them) on
:class:`valter.recording.Recorder`.

Topics, each message a JSON object (schemas below, or the bus payload's own):

- ``/config``: the :class:`gateway.config.GatewayConfig` used (once, also as metadata);
- ``/alter/start``, ``/alter/request``, ``/alter/location``, ``/alter/end``, ``/alter/error``:
  the controller's messages as decoded (:func:`valter.protocol.describe.message_fields`),
  plus ``read_ns`` (monotonic ns of the last byte read) on requests;
- ``/alter/reply``: every ALTER_DATA (and the host's ALTER_END / ERROR) as sent;
- ``/sensor``: sensor samples received: key, receive times, the payload as received
  (a string when it was not valid JSON) and the verdict (``accepted`` or the rejection
  reason of :mod:`gateway.intake` / :mod:`gateway.safety`);
- ``/gateway/cycle``: the :class:`valter.bus.CycleState` of each cycle (timing, error,
  correction, total, flags, miss class);
- ``/gateway/correction``: per cycle the inputs the replay needs (joints, the sample used,
  the standoff) and Phi, the roll added (:class:`gateway.records.CorrectionEntry`);
- ``/gateway/event``: link and ALTER events, rejections, misses, faults, with a text;
- ``/gateway/summary``: at exit, the ``--json-summary`` object, with ``replies_written``
  (every reply the reply path wrote: the replay checks the recording holds them all);
- the cell for Foxglove, per answered cycle (:mod:`valter.foxglove.cell`): ``/tf``
  (foxglove.FrameTransforms, protobuf: base_link -> flange -> tool -> probe from the
  reported joints and tool), ``/scene`` (foxglove.SceneUpdate: the arm, the beam),
  ``/plot/standoff`` and ``/plot/latency``, so the recording opens with the shipped layout
  docs/foxglove/valter-layout.json (``valter view RUN.mcap --out`` adds the work piece).

``/sensor`` holds every accepted sample and a bounded sample of the rejected ones
(:mod:`gateway.intake`); the counts of all of them are in the summary. Samples Zenoh's
queue overwrote before the loop took them (gateway.telemetry) are in neither: ``valter
report`` counts them as gaps in the recorded ``seq``.

Chunks are closed only by the loop's chunk check (:meth:`GatewayRecorder.flush_if_due`,
slack work after each reply, or at the sample tick while no replies flow), when the
chunk holds :data:`CHUNK_BYTES` or its oldest message is 0.5 s old, and never inside a
write: closing one takes 0.5-7 ms on this project's VM, and before, a sample's write in
the check at the quiet window's cut-off often closed one (883 of the 5,962 chunks of a
ten-minute 19200-baud run closed in the 3 ms before a request was read), where a request
can come while the loop is still in it. A SIGKILL loses at most the last second.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from functools import partial
from typing import Any

from gateway.records import CORRECTION_SCHEMA, CorrectionEntry, CycleRecord
from gateway.telemetry import SensorMessage
from valter.bus import CycleState
from valter.protocol.describe import message_fields
from valter.recording import Recorder

_ANY_OBJECT = {"type": "object"}


def _schema(title: str, properties: dict[str, Any], required: list[str]) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
    }


NUM = {"type": "number"}
INT = {"type": "integer"}
STR = {"type": "string"}

MESSAGE = _schema(
    "valter.gateway.alter_message/1",
    {"type": STR, "cycle": INT, "read_ns": INT},
    ["type"],
)
SENSOR = _schema(
    "valter.gateway.sensor_sample/1",
    {
        "key": STR,
        "received_mono_ns": INT,
        "received_wall_ns": INT,
        "payload": {"anyOf": [_ANY_OBJECT, STR]},
        "verdict": STR,
    },
    ["key", "received_mono_ns", "payload", "verdict"],
)
EVENT = _schema(
    "valter.gateway.event/1", {"kind": STR, "text": STR, "mono_ns": INT}, ["kind", "text"]
)
SUMMARY = _schema(
    "valter.gateway.summary/1",
    {"replies_written": INT, "cycles": INT, "sessions": INT},
    ["replies_written", "cycles"],
)

TOPICS: dict[str, dict[str, Any] | type] = {
    "/config": _schema("valter.gateway.config/1", {}, []),
    "/alter/start": MESSAGE,
    "/alter/request": MESSAGE,
    "/alter/location": MESSAGE,
    "/alter/end": MESSAGE,
    "/alter/error": MESSAGE,
    "/alter/reply": MESSAGE,
    "/sensor": SENSOR,
    "/gateway/cycle": CycleState,
    "/gateway/correction": CORRECTION_SCHEMA,
    "/gateway/event": EVENT,
    "/gateway/summary": SUMMARY,
}


#: the gateway's MCAP chunk size (bytes); mcap's default is 1 MiB
CHUNK_BYTES = 64 * 1024


class GatewayRecorder:
    """All the gateway's channels in one MCAP file at ``path``."""

    def __init__(self, path: str, config: dict[str, Any]) -> None:
        # No flusher thread (the loop calls flush_if_due, which alone closes chunks) and
        # small chunks, so that no other thread takes the GIL from the loop and a close
        # is short (0.5 s of a 4 ms session with 1 kHz samples is ~0.4 MB of JSON).
        self.recorder = Recorder(
            path,
            profile="valter",
            chunk_size=CHUNK_BYTES,
            background_flush=False,
            owner_closes_chunks=True,
            message_index=False,  # its summary would grow ~1 KB/s in memory (issue 11)
        )
        for topic, schema in TOPICS.items():
            self.recorder.register(topic, schema)
        from valter.foxglove.cell import CHANNELS, RecordedCell  # foxglove: only when recording

        for c in CHANNELS:
            self.recorder.register_encoded(
                c.topic, c.schema_name, c.schema_encoding, c.schema_data, c.message_encoding
            )
        self._cell = RecordedCell(config)
        self.recorder.add_metadata("gateway.config", {k: str(v) for k, v in config.items()})
        self.recorder.write("/config", config)

    def write(
        self, topic: str, obj: dict[str, Any] | CycleState, log_time_ns: int | None = None
    ) -> None:
        self.recorder.write(topic, obj, log_time_ns=log_time_ns)

    def cycle_writes(
        self, record: CycleRecord, state: CycleState, standoff_mm: float
    ) -> list[Callable[[], None]]:
        """The writes of one answered cycle's four channels and the cell's, in three parts
        to run in order (each 0.1-0.3 ms on this project's VM, so that the loop can read a
        request between them): the request and the reply, the cycle state and the
        correction, the cell's channels."""
        return [
            partial(self._write_exchange, record),
            partial(self._write_state, record, state, standoff_mm),
            partial(self._write_cell, record, state),
        ]

    def _write_exchange(self, record: CycleRecord) -> None:
        fields = message_fields(record.request)
        fields["read_ns"] = record.read_ns
        self.recorder.write("/alter/request", fields)
        self.recorder.write("/alter/reply", message_fields(record.reply))

    def _write_state(self, record: CycleRecord, state: CycleState, standoff_mm: float) -> None:
        self.recorder.write("/gateway/cycle", state)
        self.recorder.write(
            "/gateway/correction", CorrectionEntry.of(record, standoff_mm).to_json()
        )

    def _write_cell(self, record: CycleRecord, state: CycleState) -> None:
        now = time.time_ns()
        sample = record.sample
        for topic, data in self._cell.cycle(
            now, record.joints, None if sample is None else sample.standoff_mm,
            state.latency_ms, state.margin_ms, record.start.cycle_us,
        ):  # fmt: skip
            self.recorder.write_encoded(topic, data, log_time_ns=now)

    def write_message(self, topic: str, message: Any) -> None:
        """A protocol message on ``topic`` (``/alter/...``), as decoded."""
        fields = message_fields(message)
        self.recorder.write(topic, fields)
        if topic == "/alter/location":
            self._cell.take_location(fields)
        elif topic == "/alter/start":
            self._cell.new_session()

    def write_event(self, kind: str, text: str) -> None:
        self.recorder.write(
            "/gateway/event", {"kind": kind, "text": text, "mono_ns": time.monotonic_ns()}
        )

    def write_summary(self, summary: dict[str, Any]) -> None:
        self.recorder.write("/gateway/summary", summary)

    def write_sample(self, message: SensorMessage, verdict: str) -> None:
        """One received sample with its verdict, at its receive time."""
        head = {
            "key": message.key,
            "received_mono_ns": message.received_mono_ns,
            "received_wall_ns": message.received_wall_ns,
            "verdict": verdict,
        }
        if verdict == "accepted":
            # The gate parsed this payload against its schema (finite numbers only), so
            # its bytes are the JSON to record: no second parse and encode.
            data = json.dumps(head).encode()
            self.recorder.write_json(
                "/sensor",
                data[:-1] + b', "payload": ' + message.data + b"}",
                log_time_ns=message.received_wall_ns,
            )
            return
        head["payload"] = _printable(message)
        self.recorder.write("/sensor", head, log_time_ns=message.received_wall_ns)

    def flush_if_due(self) -> bool:
        """Close the chunk if it holds :data:`CHUNK_BYTES` or messages older than the flush
        interval (0.5 s); the only place the gateway's chunks are closed."""
        return self.recorder.flush_if_due()

    def close(self) -> None:
        self.recorder.close()


#: characters of a rejected payload kept in the recording
REJECTED_PREVIEW = 1024


def _printable(message: SensorMessage) -> Any:
    """A rejected payload as the recording can hold it: the JSON object when it is one
    and small, else a string preview of at most :data:`REJECTED_PREVIEW` characters."""
    data = message.data
    if not data:
        return f"<{message.size} bytes, not kept>"
    if len(data) <= REJECTED_PREVIEW:
        try:
            payload = json.loads(data)
            json.dumps(payload, allow_nan=False)
            return payload if isinstance(payload, dict) else repr(payload)[:REJECTED_PREVIEW]
        except (ValueError, RecursionError):
            pass
    return data[:REJECTED_PREVIEW].decode("utf-8", "replace")

"""The gateway's MCAP channels (JSON-schema, Foxglove opens them) on
:class:`valter.recording.Recorder`.

Topics, each message a JSON object (schemas below, or the bus payload's own):

- ``/config``: the :class:`gateway.config.GatewayConfig` used (once, also as metadata);
- ``/alter/start``, ``/alter/request``, ``/alter/location``, ``/alter/end``, ``/alter/error``:
  the controller's messages as decoded (:func:`valter.protocol.describe.message_fields`),
  plus ``read_ns`` (monotonic ns of the last byte read) on requests;
- ``/alter/reply``: every ALTER_DATA (and the host's ALTER_END / ERROR) as sent;
- ``/sensor``: every sensor sample received: key, receive times, the payload as received
  (a string when it was not valid JSON) and the gate's verdict (``accepted`` or the
  rejection reason of :mod:`gateway.safety`);
- ``/gateway/cycle``: the :class:`valter.bus.CycleState` of each cycle (timing, error,
  correction, total, flags, miss class);
- ``/gateway/correction``: per cycle the inputs the replay needs (joints, the sample used,
  the standoff) and Phi, the roll added;
- ``/gateway/event``: link and ALTER events, rejections, misses, faults, with a text.

Chunks are flushed at least every 0.5 s (the recorder's own rule, checked on each write
and by the daemon's loop every 0.125 s through :meth:`GatewayRecorder.flush_if_due`), so
a SIGKILL loses at most the last second.
"""

from __future__ import annotations

from typing import Any

from valter.bus import CycleState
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
SIX_OR_NULL = {"anyOf": [{"type": "array", "items": NUM}, {"type": "null"}]}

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
CORRECTION = _schema(
    "valter.gateway.correction/1",
    {
        "cycle": INT,
        "joints_deg": {"type": "array", "items": NUM},
        "linearized_at_deg": {"type": "array", "items": NUM},
        "sample_key": {"anyOf": [STR, {"type": "null"}]},
        "sample_seq": {"anyOf": [INT, {"type": "null"}]},
        "standoff_error_mm": {"anyOf": [NUM, {"type": "null"}]},
        "change": SIX_OR_NULL,
        "phi": {"anyOf": [NUM, {"type": "null"}]},
        "roll_deg": NUM,
        "reply_hex": STR,
    },
    ["cycle", "joints_deg", "sample_key", "sample_seq", "reply_hex"],
)
EVENT = _schema(
    "valter.gateway.event/1", {"kind": STR, "text": STR, "mono_ns": INT}, ["kind", "text"]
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
    "/gateway/correction": CORRECTION,
    "/gateway/event": EVENT,
}


#: the gateway's MCAP chunk size (bytes); mcap's default is 1 MiB
CHUNK_BYTES = 64 * 1024


class GatewayRecorder:
    """All the gateway's channels in one MCAP file at ``path``."""

    def __init__(self, path: str, config: dict[str, Any]) -> None:
        # No flusher thread (the loop calls flush_if_due) and small chunks, so that no
        # other thread takes the GIL from the loop and closing a chunk takes well under a
        # millisecond (0.5 s of a 4 ms session with 1 kHz samples is ~0.4 MB of JSON).
        self.recorder = Recorder(
            path, profile="valter", chunk_size=CHUNK_BYTES, background_flush=False
        )
        for topic, schema in TOPICS.items():
            self.recorder.register(topic, schema)
        self.recorder.add_metadata("gateway.config", {k: str(v) for k, v in config.items()})
        self.recorder.write("/config", config)

    def write(
        self, topic: str, obj: dict[str, Any] | CycleState, log_time_ns: int | None = None
    ) -> None:
        self.recorder.write(topic, obj, log_time_ns=log_time_ns)

    def write_json(self, topic: str, data: bytes, log_time_ns: int | None = None) -> None:
        """Record pre-encoded JSON (see :meth:`valter.recording.Recorder.write_json`)."""
        self.recorder.write_json(topic, data, log_time_ns=log_time_ns)

    def flush_if_due(self) -> bool:
        """Close the chunk if it holds messages older than the flush interval (0.5 s)."""
        return self.recorder.flush_if_due()

    @property
    def check_period_s(self) -> float:
        """How often :meth:`flush_if_due` must be called (s)."""
        return self.recorder.flush_interval_s / 4

    def close(self) -> None:
        self.recorder.close()

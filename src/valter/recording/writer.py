"""Crash-safe MCAP recording with JSON-schema channels (Foxglove opens them).

Each topic is a channel with ``message_encoding`` ``"json"`` and a schema of encoding
``"jsonschema"``. ``mcap.writer.Writer`` keeps the open chunk in memory until it grows
past ``chunk_size``; :class:`Recorder` also closes the chunk with ``Writer.flush()``
(mcap >= 1.2: it finishes the chunk in progress and flushes the stream) whenever the
oldest message in it is ``flush_interval_s`` old, checked on every write and every
``flush_interval_s / 4`` by a background thread or, with ``background_flush=False``,
by the owner calling :meth:`Recorder.flush_if_due` (a real-time loop that must not share
the GIL with another busy thread). With ``owner_closes_chunks`` no write closes a chunk:
only :meth:`Recorder.flush_if_due` does, when the oldest message is ``flush_interval_s``
old or the chunk holds ``chunk_size`` bytes, so a real-time loop decides when it can
afford the close (the Writer's own limit, :data:`OWNER_CHUNK_LIMIT` times ``chunk_size``,
still bounds the memory if it does not call). So after a SIGKILL every message older than
``flush_interval_s`` (0.5 s) plus one check period is in the file: with host stalls of
up to 0.2 s, all but the last second reads back, with :mod:`.reader` or with the mcap
library's plain ``make_reader(f).iter_messages()`` (the file ends in a provisional footer
after every flush: :mod:`.tail`).

Cost (docs/benchmarks.md, "MCAP recording"): a write() is some tens of microseconds,
mostly JSON encoding; closing a chunk of 0.5 s of 1 kHz samples takes about 0.7 ms and
holds the lock meanwhile, so a real-time loop should record after it has sent its reply,
and close chunks itself (``owner_closes_chunks``): a write that closes one takes as long.
Memory does not grow with the recording: the open chunk is bounded by ``chunk_size`` and
the chunk index, one record per chunk until :meth:`Recorder.close` writes the summary,
waits in a temporary file (:mod:`.chunk_index`).
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, IndexType, Writer

from valter.recording.chunk_index import spill_chunk_index
from valter.recording.tail import FooterTailFile
from valter.schema import Record

#: with ``owner_closes_chunks``, the Writer closes a chunk by itself only at this many
#: times ``chunk_size`` (an owner that stopped calling :meth:`Recorder.flush_if_due`)
OWNER_CHUNK_LIMIT = 8


class Recorder:
    """Write JSON messages to an MCAP file, chunk-flushed at least every ``flush_interval_s``.

    Thread-safe: one lock serialises writes and flushes. Use as a context manager or call
    :meth:`close` (which writes the summary and footer, making the file seekable-complete).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        flush_interval_s: float = 0.5,
        chunk_size: int = 1024 * 1024,
        compression: str = "zstd",
        profile: str = "",
        background_flush: bool = True,
        message_index: bool = True,
        owner_closes_chunks: bool = False,
    ) -> None:
        if not 0 < flush_interval_s <= 1.0:
            raise ValueError(f"flush_interval_s {flush_interval_s!r}; allowed: 0 < s <= 1")
        kinds = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }
        if compression not in kinds:
            raise ValueError(f"compression {compression!r}; allowed: {', '.join(kinds)}")
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        # ends in a valid footer after every flush: mcap's plain reader reads a file
        # whose writer was killed (see .tail)
        self._file = FooterTailFile(self.path)
        # Without message indexes a reader still finds each chunk (and its time range) from
        # the chunk index; a long-running writer then keeps ~150 bytes a chunk, not ~500.
        indexes = IndexType.ALL if message_index else IndexType.ALL & ~IndexType.MESSAGE
        self._chunk_size, self._owner_closes = chunk_size, owner_closes_chunks
        self._writer = Writer(
            self._file,
            chunk_size=chunk_size * OWNER_CHUNK_LIMIT if owner_closes_chunks else chunk_size,
            compression=kinds[compression],
            index_types=indexes,
        )
        # its chunk index (one record per chunk) waits on disk for the summary, not in
        # memory: a recording of any length costs the same memory (.chunk_index)
        self._chunk_index = spill_chunk_index(self._writer, self.path.parent)
        self._writer.start(profile=profile, library="valter")
        self._lock = threading.Lock()
        self._channels: dict[str, int] = {}
        self._oldest_unflushed: float | None = None
        self._unflushed_bytes = 0
        self._closed = False
        self._counts: dict[str, int] = {}
        self._stop = threading.Event()
        self._flusher: threading.Thread | None = None
        if background_flush:
            self._flusher = threading.Thread(
                target=self._flush_loop, name="mcap-flush", daemon=True
            )
            self._flusher.start()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def register(
        self, topic: str, schema: dict[str, Any] | type[Record], schema_name: str | None = None
    ) -> int:
        """Add a channel for ``topic`` with a JSON Schema (a dict, or a
        :class:`valter.schema.Record` type, a bus :class:`~valter.bus.codec.Payload` for one,
        whose ``json_schema()`` is used); returns the channel id. Registering a topic twice
        is an error."""
        if isinstance(schema, type) and issubclass(schema, Record):
            schema_name = schema_name or schema.SCHEMA
            schema = schema.json_schema()
        if not isinstance(schema, dict):
            raise TypeError(f"schema for {topic!r} is {type(schema).__name__}; allowed: dict")
        with self._lock:
            if topic in self._channels:
                raise ValueError(f"topic {topic!r} is already registered")
            schema_id = self._writer.register_schema(
                name=schema_name or topic,
                encoding="jsonschema",
                data=json.dumps(schema).encode(),
            )
            channel = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id
            )
            self._channels[topic] = channel
            self._counts[topic] = 0
            return channel

    def register_encoded(
        self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes,
        message_encoding: str,
    ) -> int:  # fmt: skip
        """Add a channel whose messages are already encoded (e.g. ``protobuf`` with its
        ``FileDescriptorSet`` as the schema, as Foxglove's well-known schemas); write to it
        with :meth:`write_encoded`. Returns the channel id."""
        with self._lock:
            if topic in self._channels:
                raise ValueError(f"topic {topic!r} is already registered")
            schema_id = self._writer.register_schema(
                name=schema_name, encoding=schema_encoding, data=schema_data
            )
            channel = self._writer.register_channel(
                topic=topic, message_encoding=message_encoding, schema_id=schema_id
            )
            self._channels[topic] = channel
            self._counts[topic] = 0
            return channel

    def write_encoded(self, topic: str, data: bytes, log_time_ns: int | None = None) -> None:
        """Record ``data``, already in the topic's message encoding, on ``topic``."""
        self.write_json(topic, data, log_time_ns)

    def write(
        self,
        topic: str,
        obj: dict[str, Any] | Record,
        log_time_ns: int | None = None,
        publish_time_ns: int | None = None,
    ) -> None:
        """Record ``obj`` (a JSON-ready dict or a :class:`~valter.schema.Record`) on ``topic``.

        ``log_time_ns`` defaults to ``time.time_ns()`` (when it was recorded),
        ``publish_time_ns`` to ``log_time_ns`` (when it was produced)."""
        data = (
            obj.encode() if isinstance(obj, Record) else json.dumps(obj, allow_nan=False).encode()
        )
        self.write_json(topic, data, log_time_ns, publish_time_ns)

    def write_json(
        self,
        topic: str,
        data: bytes,
        log_time_ns: int | None = None,
        publish_time_ns: int | None = None,
    ) -> None:
        """Record ``data``, already a UTF-8 JSON object matching the topic's schema (the
        caller vouches for it: nothing is parsed), on ``topic``; times as :meth:`write`."""
        log_time = time.time_ns() if log_time_ns is None else log_time_ns
        with self._lock:
            if self._closed:
                raise RuntimeError(f"recording {self.path} is closed")
            channel = self._channels.get(topic)
            if channel is None:
                raise KeyError(
                    f"topic {topic!r} is not registered; registered: {sorted(self._channels)}"
                )
            sequence = self._counts[topic]
            self._counts[topic] = sequence + 1
            self._writer.add_message(
                channel_id=channel,
                log_time=log_time,
                data=data,
                publish_time=log_time if publish_time_ns is None else publish_time_ns,
                sequence=sequence & 0xFFFFFFFF,
            )
            self._unflushed_bytes += len(data)
            now = time.monotonic()
            if self._oldest_unflushed is None:
                self._oldest_unflushed = now
            elif not self._owner_closes and now - self._oldest_unflushed >= self.flush_interval_s:
                self._flush_locked()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Record a metadata record (e.g. the config used), string values only."""
        bad = [k for k, v in data.items() if not isinstance(v, str)]
        if bad:
            raise TypeError(f"metadata {name!r}: value of {bad[0]!r} is not a string")
        with self._lock:
            self._writer.add_metadata(name, data)
            self._file.flush()

    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        with self._lock:
            return dict(self._counts)

    def flush(self) -> None:
        """Close the open chunk and flush it to the OS now."""
        with self._lock:
            if not self._closed:
                self._flush_locked()

    def _flush_locked(self) -> None:
        self._writer.flush()
        self._oldest_unflushed = None
        self._unflushed_bytes = 0

    def flush_if_due(self) -> bool:
        """Close the open chunk if its oldest message is ``flush_interval_s`` old (or, with
        ``owner_closes_chunks``, it holds ``chunk_size`` bytes); True if it did. Call every
        ``flush_interval_s / 4`` without the background thread."""
        with self._lock:
            oldest = self._oldest_unflushed
            if self._closed or oldest is None:
                return False
            full = self._owner_closes and self._unflushed_bytes >= self._chunk_size
            if not full and time.monotonic() - oldest < self.flush_interval_s:
                return False
            self._flush_locked()
            return True

    def _flush_loop(self) -> None:
        while not self._stop.wait(self.flush_interval_s / 4):
            if self._closed:
                return
            self.flush_if_due()

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent)."""
        self._stop.set()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.finish()
            self._file.close()
            self._chunk_index.close()
        if self._flusher is not None:
            self._flusher.join()

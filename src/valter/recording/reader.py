"""Read valter MCAP recordings back, complete or cut short by a crash.

:func:`read_recording` streams the file with ``mcap.reader.NonSeekingReader`` in file
order (``log_time_order=False``), so it needs neither the summary nor the footer: a
file whose writer was killed reads up to its last complete chunk, and the truncated
tail is reported instead of raised.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.stream_reader import CRCValidationError
from zstandard import ZstdError

from valter.recording.tail import MAGIC, PROVISIONAL_TAIL


@dataclass(frozen=True)
class RecordedMessage:
    """One message: topic, times (ns, as written), per-topic sequence and decoded JSON."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: Any


@dataclass
class Recording:
    """What was read: the messages in file order, each topic's JSON Schema, and whether
    the file ended before its footer (``truncated``, with ``error`` saying where)."""

    messages: list[RecordedMessage] = field(default_factory=list)
    schemas: dict[str, dict[str, Any]] = field(default_factory=dict)
    truncated: bool = False
    error: str = ""

    def topic(self, name: str) -> list[RecordedMessage]:
        """The messages of one topic, in file order."""
        return [m for m in self.messages if m.topic == name]


def read_recording(path: str | Path, topics: Iterable[str] | None = None) -> Recording:
    """Read every readable JSON message of ``path`` (only ``topics`` when given); channels
    in another encoding (the Foxglove cell's protobuf ``/tf`` and ``/scene``) are skipped.

    A file cut anywhere (SIGKILL, full disk) yields the messages of its complete chunks
    and ``truncated=True``; a file that is not MCAP at all raises ValueError.
    """
    path = Path(path)
    out = Recording()
    seen_end = False
    with open(path, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise ValueError(f"{path} is not an MCAP file (bad magic)")
        f.seek(0)
        reader = NonSeekingReader(f, validate_crcs=True)
        wanted = None if topics is None else list(topics)
        try:
            for schema, channel, message in reader.iter_messages(
                topics=wanted, log_time_order=False
            ):
                if channel.message_encoding != "json":
                    continue  # e.g. the Foxglove cell's protobuf channels: for viewers
                if channel.topic not in out.schemas and schema is not None and schema.data:
                    out.schemas[channel.topic] = json.loads(schema.data)
                out.messages.append(
                    RecordedMessage(
                        channel.topic,
                        message.log_time,
                        message.publish_time,
                        message.sequence,
                        json.loads(message.data),
                    )
                )
            seen_end = True
        except (McapError, CRCValidationError, ZstdError, struct.error, EOFError) as exc:
            out.truncated, out.error = True, f"{type(exc).__name__}: {exc}"
    if seen_end:
        out.truncated, out.error = _ending(path)
    return out


def _ending(path: Path) -> tuple[bool, str]:
    """Whether the file was cut short, and how: no footer, or the provisional footer of a
    writer that never closed it (:mod:`.tail`)."""
    with open(path, "rb") as f:
        f.seek(0, 2)
        if f.tell() < len(PROVISIONAL_TAIL):
            return True, "file ends without a footer"
        f.seek(-len(PROVISIONAL_TAIL), 2)
        tail = f.read()
    if tail == PROVISIONAL_TAIL:
        return True, "the writer did not close the file (provisional footer)"
    if not tail.endswith(MAGIC):
        return True, "file ends without a footer"
    return False, ""

"""The MCAP writer's chunk index on disk, so a long recording does not grow in memory.

``mcap.writer.Writer`` keeps one ``ChunkIndex`` object per chunk written (about 400 bytes
of Python objects each) until :meth:`~mcap.writer.Writer.finish` copies them into the
file's summary section. A recorder that closes a chunk at least every 0.5 s (crash
safety, :mod:`.writer`) writes 2-10 chunks a second: 3-14 MB an hour in memory, the
largest part of the gateway's memory growth in the soak (issue 11, defect 13).

:class:`SpilledChunkIndex` stands in for that list: each ``ChunkIndex`` is serialised as
the record the summary will hold (about 70 bytes) into an unnamed temporary file beside
the recording (``O_TMPFILE``: nothing to clean up, even after a SIGKILL) and read back
once, in order, when the writer finishes. Memory stays constant whatever the length of
the recording; the file's chunk index is unchanged (the seeking reader, Foxglove and
``mcap info`` find every chunk).
"""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import ChunkIndex
from mcap.writer import Writer

#: the name-mangled attribute of ``mcap.writer.Writer`` that holds its chunk indexes
WRITER_ATTRIBUTE = "_Writer__chunk_indices"
_RECORD_HEAD = 9  # opcode (1 byte) and record length (8)


class SpilledChunkIndex:
    """A list of ``ChunkIndex`` records for ``mcap.writer.Writer`` (it only appends,
    takes the length and iterates), kept in a temporary file in ``directory``."""

    def __init__(self, directory: str | Path) -> None:
        self._file = tempfile.TemporaryFile(  # noqa: SIM115 - closed in close()
            dir=directory, prefix=".valter-chunk-index-"
        )
        self._count = 0

    def append(self, index: ChunkIndex) -> None:
        builder = RecordBuilder()
        index.write(builder)
        self._file.write(builder.end())
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[ChunkIndex]:
        """The records in the order appended (the file position is restored after)."""
        self._file.flush()
        end = self._file.tell()
        self._file.seek(0)
        stream = ReadDataStream(self._file)
        try:
            for _ in range(self._count):
                opcode, length = stream.read1(), stream.read8()
                if opcode != Opcode.CHUNK_INDEX:
                    raise ValueError(f"chunk index spill: opcode {opcode:#x} at {stream.count}")
                start = stream.count
                yield ChunkIndex.read(stream)
                stream.read(length - (stream.count - start))  # none unless mcap adds fields
        finally:
            self._file.seek(end, io.SEEK_SET)

    def close(self) -> None:
        self._file.close()


def spill_chunk_index(writer: Writer, directory: str | Path) -> SpilledChunkIndex:
    """Give a ``writer`` that has written no chunk yet a :class:`SpilledChunkIndex` in
    ``directory``; RuntimeError if this mcap version keeps its chunk index elsewhere."""
    held = getattr(writer, WRITER_ATTRIBUTE, None)
    if not isinstance(held, list) or held:
        raise RuntimeError(
            f"mcap.writer.Writer has no empty {WRITER_ATTRIBUTE} list (mcap "
            f"{_mcap_version()}): the chunk index cannot be kept on disk"
        )
    spill = SpilledChunkIndex(os.fspath(directory))
    setattr(writer, WRITER_ATTRIBUTE, spill)
    return spill


def _mcap_version() -> str:
    from importlib.metadata import version

    return version("mcap")

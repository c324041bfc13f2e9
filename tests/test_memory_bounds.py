"""The gateway's memory does not grow with the length of a run (issue 11, defect 13: RSS
+15.5 MB/h in the soak). Deterministic: the traced Python heap after many chunks or
sessions, not a wall-clock memory figure (that is the soak's, docs/benchmarks.md)."""

from __future__ import annotations

import gc
import tracemalloc
from pathlib import Path

from mcap.reader import make_reader

from valter.recording import Recorder, read_recording


def _traced_growth(step, warm: int, more: int) -> int:
    """Bytes the traced Python heap grew by over ``more`` calls of ``step`` after ``warm``."""
    for _ in range(warm):
        step()
    gc.collect()
    before = tracemalloc.get_traced_memory()[0]
    for _ in range(more):
        step()
    gc.collect()
    return tracemalloc.get_traced_memory()[0] - before


def test_a_recording_s_memory_does_not_grow_with_its_chunks(tmp_path: Path) -> None:
    # The gateway closes a chunk at least every 0.5 s (crash safety): 2-10 chunks a
    # second for hours. mcap's Writer kept every chunk's index in memory (about 370
    # bytes each: 220 KB over these 600 chunks) until the file was closed.
    path = tmp_path / "long.mcap"
    rec = Recorder(path, background_flush=False, message_index=False)
    rec.register("/a", {"type": "object"})
    i = 0

    def one_chunk() -> None:
        nonlocal i
        rec.write("/a", {"i": i}, log_time_ns=1_000 + i)
        rec.flush()
        i += 1

    tracemalloc.start()
    try:
        grown = _traced_growth(one_chunk, warm=100, more=600)
    finally:
        tracemalloc.stop()
    rec.close()
    assert grown < 48_000, f"{grown} bytes over 600 chunks"
    # the file still indexes every chunk, for the seeking reader (Foxglove, mcap info)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and len(summary.chunk_indexes) == i == 700
        starts = [c.message_start_time for c in summary.chunk_indexes]
        assert starts == [1_000 + k for k in range(i)]
        assert sum(1 for _ in reader.iter_messages()) == i
    assert [m.data["i"] for m in read_recording(path).topic("/a")] == list(range(i))
    # the index waited in a file without a name: nothing is left beside the recording
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.mcap"]

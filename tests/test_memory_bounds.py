"""Issue 11, defect 13: the gateway's memory grew with the length of a run (RSS +15.5 MB/h
in the soak) and the idle gateway used about 12 % CPU. Deterministic checks, not wall-clock
figures (those are the soak's, docs/benchmarks.md): the Python heap after many chunks or
sessions (traced bytes, or the allocator's block count), and wake-ups counted while idle."""

from __future__ import annotations

import gc
import sys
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


def _block_growth(step, warm: int, more: int) -> int:
    """Memory blocks the Python allocator holds more of after ``more`` calls of ``step``
    after ``warm`` (cheaper than tracing: no overhead on the calls)."""
    for _ in range(warm):
        step()
    gc.collect()
    before = sys.getallocatedblocks()
    for _ in range(more):
        step()
    gc.collect()
    return sys.getallocatedblocks() - before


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


def test_the_gateway_s_books_do_not_grow_with_sessions_and_cycles(tmp_path: Path) -> None:
    # Everything after a reply (accounting, deadline, watchdog, recording with the
    # Foxglove cell) for many short ALTER sessions, a chunk closed every 3 cycles (the
    # soak closed 4-6 a second at 28 ms): the Python heap's blocks settle.
    from gateway.bookkeeping import Bookkeeping
    from gateway.config import build_config
    from gateway.correction import Measurement
    from gateway.recorder import GatewayRecorder
    from gateway.records import CycleRecord
    from gateway.safety import SampleGate
    from valter.protocol import AlterData, AlterMode, AlterStart, CycleRequest, Status
    from valter.stall import StallMonitor

    config = build_config({"record": str(tmp_path / "books.mcap"), "correct": False})
    recorder = GatewayRecorder(config.record, config.to_dict())
    books = Bookkeeping(config, StallMonitor(), SampleGate.from_config(config), recorder)
    start = AlterStart(AlterMode.CUMULATIVE | AlterMode.WORLD, first_cycle=1)
    cycles_per_session, session, t_ns = 30, 0, 10**12

    def one_session() -> None:
        nonlocal session, t_ns
        session += 1
        books.begin_session()
        for cycle in range(1, cycles_per_session + 1):
            status = Status.REPLY_MISSED if cycle % 17 == 0 else Status(0)
            m = Measurement("valter/puma/sensor/ultrasound/ultrasound0", t_ns, cycle,
                            20.0 + (cycle % 7) * 0.01, None, t_ns)  # fmt: skip
            record = CycleRecord(
                CycleRequest(cycle, status), t_ns, t_ns + 600_000 + cycle * 1_000, 400_000,
                m, [0.0, -90.0, 90.0, 0.0, 45.0, float(cycle % 90)], AlterData(cycle & 0xFF),
                None, (), start, 0.0135, session,
            )  # fmt: skip
            books.stats.controller.on_request(record.request)
            books.consume(record, watch=True)
            if cycle % 3 == 0:
                recorder.recorder.flush()
            t_ns += 28_000_000
        books.end_session()

    grown = _block_growth(one_session, warm=3, more=20)
    books.close(books.summary())
    assert books.stats.cycles == 23 * cycles_per_session
    # 600 cycles, 200 chunks: 1822 blocks before the chunk index went to disk, 21 after
    assert grown < 250, (
        f"{grown} more memory blocks after 20 sessions of {cycles_per_session} cycles"
    )


def test_an_idle_gateway_sleeps(tmp_path: Path) -> None:
    # Defect 13's second half: the idle gateway used about 12 % CPU (its stall monitor
    # woke every 0.5 ms and its sample poll every 5 ms with no ALTER running). Counted,
    # not timed: the event loop's wake-ups and the monitor's, on a gateway whose port
    # (its own pty) no controller opens; a loaded host can only lower both.
    import asyncio
    import time

    from gateway.config import build_config
    from gateway.loop import Gateway
    from valter.bus import free_port

    config = build_config(
        {
            "port": f"pty://{tmp_path / 'idle.pty'}",
            "listen": [f"tcp/127.0.0.1:{free_port()}"],
            "duration_s": 1.2,
            "correct": False,
        }
    )
    gateway = Gateway(config)
    marks: list[tuple[float, int, int]] = []

    async def run() -> int:
        loop = asyncio.get_running_loop()
        selector = loop._selector  # type: ignore[attr-defined]
        select, selects = selector.select, [0]

        def counted(timeout=None):
            selects[0] += 1
            return select(timeout)

        selector.select = counted

        def mark() -> None:
            marks.append((time.monotonic(), selects[0], gateway.stall.wakes))

        loop.call_later(0.3, mark)  # once run() has started its timers (after warm-up)
        loop.call_later(1.1, mark)  # before duration_s stops it
        return await gateway.run()

    assert asyncio.run(run()) == 0
    (t0, s0, w0), (t1, s1, w1) = marks
    per_s = (s1 - s0) / (t1 - t0)
    # the 50 ms idle sample poll and the slack work it queues (about 40 a second; with
    # the 5 ms poll of ALTER, 400)
    assert per_s < 100, f"{per_s:.0f} event-loop wake-ups a second while idle"
    assert w1 - w0 <= 2, f"the stall monitor woke {w1 - w0} times while idle"

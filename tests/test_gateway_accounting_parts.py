"""docs/gateway.md, "Bounded after-reply work": a cycle's accounting and each of its
outputs (the telemetry, the recording's three parts) are slack items of their own, so a
request that comes meanwhile waits for one part at most; nothing of the cycle is lost or
reordered by the split."""

from __future__ import annotations

from pathlib import Path

from gateway.bookkeeping import Bookkeeping
from gateway.config import build_config
from gateway.correction import Measurement
from gateway.loop import Gateway
from gateway.recorder import GatewayRecorder
from gateway.records import CycleRecord
from gateway.safety import SampleGate
from valter.protocol import AlterData, AlterMode, AlterStart, CycleRequest
from valter.recording import read_recording
from valter.stall import StallMonitor

START = AlterStart(AlterMode.CUMULATIVE | AlterMode.WORLD, first_cycle=1)
CYCLE_TOPICS = ("/alter/request", "/alter/reply", "/gateway/cycle", "/gateway/correction")


def _record(cycle: int, t_ns: int) -> CycleRecord:
    m = Measurement("valter/puma/sensor/ultrasound/ultrasound0", t_ns, cycle, 20.0, None, t_ns)
    return CycleRecord(
        CycleRequest(cycle), t_ns, t_ns + 600_000, 400_000, m,
        [0.0, -90.0, 90.0, 0.0, 45.0, 10.0], AlterData(cycle & 0xFF), None, (), START,
        0.0135, 1,
    )  # fmt: skip


def _topics(path: Path) -> list[str]:
    recording = read_recording(path)
    return [t for t in CYCLE_TOPICS for _ in recording.topic(t)]


def test_accounting_is_done_at_once_and_its_outputs_returned_to_run_later(tmp_path: Path):
    config = build_config({"record": str(tmp_path / "parts.mcap")})
    recorder = GatewayRecorder(config.record, config.to_dict())
    books = Bookkeeping(config, StallMonitor(), SampleGate.from_config(config), recorder)
    books.begin_session()
    lost, outputs = books.account(_record(1, 10**12), watch=True)
    assert not lost and len(outputs) == 3  # no telemetry here: the recording's three parts
    assert books.stats.cycles == 1  # accounted at once
    for output in outputs:
        output()
    books.consume(_record(2, 10**12 + 28_000_000), watch=True)  # all at once
    books.close(books.summary())
    assert _topics(tmp_path / "parts.mcap") == [t for t in CYCLE_TOPICS for _ in range(2)]
    cycles = [m.data["cycle"] for m in read_recording(tmp_path / "parts.mcap").topic(
        "/gateway/cycle")]  # fmt: skip
    assert cycles == [1, 2]


def test_the_loop_accounts_one_part_per_slack_turn(tmp_path: Path):
    gw = Gateway(build_config({"port": "mem", "record": str(tmp_path / "loop.mcap")}))
    try:
        gw.books.begin_session()
        for cycle in (1, 2):
            gw.answered.records.append(_record(cycle, 10**12 + cycle * 28_000_000))
        turns = 0
        while True:
            turns += 1
            if not gw._account():
                break
        assert turns == 2 * (1 + 3)  # per record: its accounting, then three outputs
        assert gw.books.stats.cycles == 2
    finally:
        gw.books.close(gw.summary())
    assert _topics(tmp_path / "loop.mcap") == [t for t in CYCLE_TOPICS for _ in range(2)]

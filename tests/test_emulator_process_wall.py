"""The wall clock: 28 ms cycles, bytes paced at the baud rate on the pty, lateness in the
summary, and SIGTERM ending ALTER cleanly with exit code 0."""

from __future__ import annotations

import signal
import time

from tests.test_emulator_process_startup import Emulator, Host, write_program
from valter.protocol import (
    AlterData,
    AlterEnd,
    CycleRequest,
    EndReason,
    LocationQuery,
    LocationReport,
)


def query_time(host: Host) -> float:
    """Seconds from sending LOCATION_QUERY to the decoded LOCATION_REPORT."""
    count = len(host.of(LocationReport))
    start = time.monotonic()
    host.send(LocationQuery())
    host.run_until(lambda: len(host.of(LocationReport)) > count, 5)
    return time.monotonic() - start


def wait_link(host: Host) -> None:
    host.run_until(lambda: host.link.running)


def test_pty_bytes_take_their_wire_time_unless_pacing_is_off():
    for args, low, high in (([], 0.0323, 0.5), (["--no-pacing"], 0.0, 0.02)):
        emulator = Emulator("--no-truth", "--baud", "19200", *args)
        try:
            host = Host(emulator.info["serial"])
            wait_link(host)
            # 62 bytes of LOCATION_REPORT frame at 19200 baud: 32.3 ms on the wire
            best = min(query_time(host) for _ in range(3))
            assert low <= best <= high, (args, best)
            host.close()
        finally:
            emulator.stop()


def test_wall_cycles_are_28_ms_apart_and_sigterm_ends_alter_with_abort(tmp_path):
    program = write_program(tmp_path, speed=10)
    emulator = Emulator(
        "--no-truth", "--baud", "38400", "--program", str(program), "--execute", "t"
    )
    try:
        arrivals: list[float] = []

        def reply(request: CycleRequest):
            arrivals.append(time.monotonic())

            return AlterData(request.cycle & 0xFF)

        host = Host(emulator.info["serial"], baud=38400, reply=reply)
        host.run_until(lambda: len(arrivals) >= 40)
        emulator.proc.send_signal(signal.SIGTERM)
        host.run_until(lambda: emulator.proc.poll() is not None)
        for _ in range(5):
            host.pump(0.01)
        assert emulator.wait() == 0
    finally:
        emulator.stop()
    period = (arrivals[-1] - arrivals[0]) / (len(arrivals) - 1)
    assert 0.024 < period < 0.036, period  # absolute deadlines: pauses are caught up
    end = host.of(AlterEnd)[-1]
    assert end.reason is EndReason.ABORT
    assert isinstance(host.messages[-1], LocationReport)
    assert emulator.named("shutdown")[0]["signal"] == "SIGTERM"
    assert emulator.named("program_end")[0]["reason"] == "aborted"
    lateness = emulator.named("summary")[0]["lateness"]
    assert lateness["cycles"] >= 40 and lateness["max_ms"] >= lateness["p99_ms"] >= 0

"""``--no-correct`` answers every cycle with zero for as long as ALTER runs, sensor or no
sensor (docs/gateway.md, Safety): the hold watchdog, which ends ALTER after
``hold_limit_ms`` without valid data, guards corrections, and there are none. Outsider
finding 3: without a sensor the gateway sent ALTER_END one second into every session of
the conformance run that docs/conformance.md gives. In-process, on the lockstep session
clock (cycles answered times the period), so no timing is involved."""

from __future__ import annotations

import logging

import pytest

from gateway.bookkeeping import Bookkeeping
from gateway.config import build_config
from gateway.records import CycleRecord
from gateway.safety import SampleGate
from valter.protocol import AlterData, AlterMode, AlterStart, CycleRequest
from valter.stall import StallMonitor

HOLD_LIMIT_MS = 100.0  # under four 28 ms cycles
CYCLES = 60  # 1.7 s of session: far past the hold limit


def _sessions(correct: bool, sessions: int = 2) -> tuple[list[int], Bookkeeping]:
    """Answer ``sessions`` ALTER sessions of :data:`CYCLES` cycles with no sample at all;
    the cycles at which the watchdog asked to end ALTER."""
    config = build_config({"correct": correct, "clock": "lockstep", "hold_limit_ms": HOLD_LIMIT_MS})
    books = Bookkeeping(config, StallMonitor(), SampleGate.from_config(config), None)
    start = AlterStart(AlterMode.CUMULATIVE | AlterMode.WORLD, first_cycle=1)
    ends, t_ns = [], 10**12
    for session in range(1, sessions + 1):
        books.begin_session()
        books.watchdog.begin(0.0)  # at the session's LOCATION_REPORT (gateway.dispatch)
        for cycle in range(1, CYCLES + 1):
            record = CycleRecord(
                CycleRequest(cycle), t_ns, t_ns + 500_000, 300_000, None, [0.0] * 6,
                AlterData(cycle & 0xFF), None, ("hold",), start, 0.0135, session,
            )  # fmt: skip
            books.stats.controller.on_request(record.request)
            if books.consume(record, watch=True):
                ends.append(cycle)
            t_ns += start.cycle_us * 1000
        books.end_session()
    return ends, books


def test_without_a_sensor_no_correct_never_ends_alter(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="gateway")
    ends, books = _sessions(correct=False)
    assert ends == []
    assert books.stats.cycles == 2 * CYCLES
    # the missing sensor is said once per session, as information, not as data loss
    noted = [r for r in caplog.records if r.getMessage().startswith("no_sensor_data:")]
    assert len(noted) == 2 and all(r.levelno == logging.INFO for r in noted)
    assert "ALTER goes on" in noted[0].getMessage()
    assert not any(r.levelno >= logging.WARNING for r in caplog.records)


def test_a_correcting_gateway_still_ends_alter_past_the_hold_limit() -> None:
    ends, _books = _sessions(correct=True, sessions=1)
    first = ends[0]  # the first cycle answered more than the hold limit after the report
    assert first * 28.0 > HOLD_LIMIT_MS >= (first - 1) * 28.0

"""emulator.request_timing, from its definition (docs/emulator.md, "Wall"): a cycle's
output is late by the time its first byte reached the port less max(line free, deadline +
a delay fault's hold) + one byte time. Times are invented seconds; the serial side
(faults, pacing) is the emulator's own, on a port that takes every byte."""

from __future__ import annotations

import pytest

from emulator.faults import FaultSchedule, LineFaultRates, LineFaults
from emulator.request_timing import RequestTiming
from emulator.serial_side import SerialSide
from valter.line.base import Line
from valter.line.pacing import OutputLine

BAUD = 19200
BYTE_S = 10 / BAUD


class Sink(Line):
    """A port that takes every byte."""

    url = path = "sink"

    def __init__(self) -> None:
        self.data = b""

    def fileno(self) -> None:
        return None

    def read(self, size: int = 0) -> bytes:
        return b""

    def write(self, data: bytes) -> int:
        self.data += data
        return len(data)

    def reopen(self) -> str:
        return self.path

    def close(self) -> None:
        pass


class Run:
    """A serial side and its request timing on an invented clock."""

    def __init__(self, rates: LineFaultRates | None = None) -> None:
        self.port = Sink()
        self.serial = SerialSide(
            self.port,
            OutputLine(BAUD, paced=True),
            LineFaults(rates or LineFaultRates(), seed=0),
            FaultSchedule(),
            lambda name: None,
        )
        self.t = 0.0
        self.timing = RequestTiming(self.serial, 0.028, clock=lambda: self.t)

    def at(self, t: float, data: bytes = b"", deadline: float | None = None) -> None:
        """At ``t``: queue ``data`` (the output of the cycle due at ``deadline``, if given)
        and hand over what is due."""
        self.t = t
        self.timing.send(data, t, deadline)


def test_slow_work_after_a_punctual_start_counts_and_a_busy_line_does_not() -> None:
    run = Run()
    # cycle 1, due at 0: its work took 4 ms, then the wake-up for the first byte was 1 ms
    # late: 5 ms in all
    run.at(0.004, b"R" * 20, deadline=0.0)
    run.at(0.004 + BYTE_S + 0.001)
    assert run.timing.lateness.cycles == 1
    assert run.timing.lateness.max_s == pytest.approx(0.005, abs=1e-9)
    # cycle 2, due at 0.028, queued behind 100 bytes of a link timer's (52 ms of line):
    # handed over as soon as the line is free, so not late
    run.at(0.027, b"L" * 100)
    run.at(0.028, b"R" * 20, deadline=0.028)
    free = 0.027 + 100 * BYTE_S
    for t in (0.040, 0.060, free):
        run.at(t)
    assert run.timing.lateness.cycles == 1  # its first byte is not out yet
    run.at(free + BYTE_S)
    assert run.timing.lateness.cycles == 2
    assert run.timing.lateness.max_s == pytest.approx(0.005, abs=1e-9)  # cycle 2 added ~0
    assert run.port.data == b"R" * 20 + b"L" * 100 + b"R"


def test_a_delay_fault_holds_the_request_by_design() -> None:
    run = Run(LineFaultRates(delay=1.0, delay_s=0.0095))
    # 0.5 ms of work, then held 9.5 ms by the fault, then a wake-up 0.2 ms late
    run.at(0.0005, b"R" * 10, deadline=0.0)
    run.at(0.010 + BYTE_S + 0.0002)
    assert run.timing.lateness.max_s == pytest.approx(0.0007, abs=1e-9)


def test_a_hold_that_ends_while_the_line_is_busy_adds_nothing() -> None:
    # 100 bytes on the line until 52 ms; the cycle due at 28 ms queues at 29 ms, held 10 ms
    # (to 39 ms): it can start only at 52 ms, and it is handed over 0.3 ms after that
    run = Run(LineFaultRates(delay=1.0, delay_s=0.010))
    run.serial.output.put(b"L" * 100, 0.0)
    run.at(0.029, b"R" * 10, deadline=0.028)
    free = 100 * BYTE_S
    run.at(free + BYTE_S + 0.0003)
    assert run.timing.lateness.max_s == pytest.approx(0.0003, abs=1e-9)


def test_nothing_queued_is_not_a_cycle_and_a_dropped_queue_is_forgotten() -> None:
    run = Run()
    run.at(0.001, b"", deadline=0.0)  # a cycle with no output
    run.at(0.028, b"R" * 10, deadline=0.028)
    run.serial.reopen()  # the port reopened: the queue is dropped
    run.timing.forget()
    run.at(0.056, b"R" * 10, deadline=0.056)
    run.at(0.056 + BYTE_S)
    assert run.timing.lateness.cycles == 1 and run.timing.lateness.max_s == pytest.approx(0.0)

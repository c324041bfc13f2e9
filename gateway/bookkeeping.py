"""Everything the gateway does with a :class:`gateway.records.CycleRecord` once the reply is
written, and the run's counters, events, status and summary.

:meth:`Bookkeeping.consume` takes one record: accounting
(:class:`gateway.accounting.RunStats`: deadline, flags, standoff error), the hold
watchdog (:class:`gateway.safety.DataWatchdog`, on the session's clock: wall, or cycles
answered times the period in lockstep), the cycle telemetry and the recording; the loop's
slack takes it in parts (:meth:`Bookkeeping.account`).

With ``correct = false`` (``--no-correct``) every reply is zero whatever the sensor says,
so there is nothing for the watchdog to protect: a lack of data never ends ALTER (the
session runs to the program's end, as a controller tested with zeros expects); it is
logged once per session (``no_sensor_data``) so a missing sensor is still seen.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from functools import partial
from typing import Any

from gateway.accounting import RunStats
from gateway.config import GatewayConfig
from gateway.deadline import DeadlineTracker
from gateway.recorder import GatewayRecorder
from gateway.records import CycleRecord
from gateway.safety import DataWatchdog, SampleGate
from valter.bus import CycleState, GatewayStatus
from valter.stall import StallMonitor, StallSummary

log = logging.getLogger("gateway")


class Bookkeeping:
    """Counters, events, accounting, watchdog, telemetry and recording of one run."""

    def __init__(
        self,
        config: GatewayConfig,
        stall: StallMonitor,
        gate: SampleGate,
        recorder: GatewayRecorder | None,
    ) -> None:
        self.config = config
        self.gate = gate
        self.recorder = recorder
        self.telemetry = None
        self.stall = stall
        self.deadline = DeadlineTracker(stall, wall_clock=config.clock == "wall")
        self.stats = RunStats(config.standoff_mm, self.deadline)
        self.watchdog = DataWatchdog(config.hold_limit_ms / 1000.0)
        self.counters: dict[str, int] = {}
        self.session_counters: dict[str, int] = {}
        self.state = "starting"
        self._session_cycles = 0
        self._zero = (0.0,) * 6
        self._data_loss_noted = False

    # --- events and counters ---------------------------------------------------------
    def count(self, name: str) -> None:
        self.counters[name] = self.counters.get(name, 0) + 1

    def event(self, kind: str, text: str, level: int = logging.INFO) -> None:
        log.log(level, "%s: %s", kind, text)
        if self.recorder is not None:
            self.recorder.write_event(kind, text)

    def message(self, topic: str, message: Any) -> None:
        """Record a protocol message from or to the controller."""
        if self.recorder is not None:
            self.recorder.write_message(topic, message)

    # --- sessions and cycles ---------------------------------------------------------
    def begin_session(self) -> None:
        if self.config.clock == "wall":
            # watched only while ALTER runs on the wall clock: idle it would cost CPU, and
            # in lockstep no deadline applies (gateway.deadline), so there is nothing to class
            self.stall.resume()
        self._session_cycles = 0
        self._data_loss_noted = False
        self.deadline.begin()
        self.stats.controller.begin()

    def end_session(self) -> None:
        self.stall.pause()

    def session_time(self, now_ns: int, cycle_us: int | None) -> float:
        """Seconds on the session's clock: wall, or cycles answered times the period."""
        if self.config.clock == "lockstep" and cycle_us is not None:
            return self._session_cycles * cycle_us / 1e6
        return now_ns / 1e9

    def consume(self, record: CycleRecord, watch: bool) -> bool:
        """Account, telemetry and record one answered cycle; with ``watch`` (the record is
        of the live session and it has a corrector) also the hold watchdog: True when no
        valid data was used for longer than the hold limit and the gateway corrects (with
        ``--no-correct`` that is only logged, once per session)."""
        lost, outputs = self.account(record, watch)
        for output in outputs:
            output()
        return lost

    def account(self, record: CycleRecord, watch: bool) -> tuple[bool, list[Callable[[], None]]]:
        """:meth:`consume` less its outputs, which it returns to be run in order: the
        cycle telemetry and the recording's parts (the loop runs each in its own slack
        turn, so that a request waits for one part at most)."""
        outcome = self.stats.consume(record)
        timing, flags = outcome.timing, outcome.flags
        self._session_cycles += 1
        if timing.miss:
            self.event(
                "miss",
                f"cycle {record.request.cycle}: {timing.miss}, {timing.latency_ms:.3f} ms (CPU "
                f"{record.cpu_ns / 1e6:.3f} ms; flags {' '.join(flags) or 'none'})",
            )
        lost = False
        if watch:
            now_s = self.session_time(record.read_ns, record.start.cycle_us)
            lost = self.watchdog.update(now_s, record.sample is not None)
            if lost and not self.config.correct:
                lost = False
                if not self._data_loss_noted:
                    self._data_loss_noted = True
                    self.event(
                        "no_sensor_data",
                        f"no valid sensor data for more than {self.config.hold_limit_ms:g} ms"
                        f" at cycle {record.request.cycle}; ALTER goes on (--no-correct: "
                        "every reply is zero)",
                    )
        c, m = record.correction, record.sample
        state = CycleState(
            robot=self.config.robot,
            cycle=record.request.cycle,
            stamp_ns=time.time_ns(),
            latency_ms=max(0.0, timing.latency_ms),
            margin_ms=timing.margin_ms,
            frame="WORLD" if record.start.world else "TOOL",
            cumulative=record.start.cumulative,
            error=c.error if c is not None else None,
            correction=record.reply.vector,
            total=c.total if c is not None else self._zero,
            sensor_seq=m.seq if m is not None else None,
            flags=flags,
            miss=timing.miss,
        )
        outputs: list[Callable[[], None]] = []
        if self.telemetry is not None:
            outputs.append(partial(self.telemetry.publish, state))
        if self.recorder is not None:
            outputs += self.recorder.cycle_writes(record, state, self.config.standoff_mm)
        return lost, outputs

    # --- status and summary ----------------------------------------------------------
    def status(self) -> GatewayStatus:
        counters = {**self.counters, **self.session_counters}
        counters.update({f"rejected_{k}": v for k, v in self.gate.rejected.items()})
        counters.update({f"miss_{k}": v for k, v in self.deadline.misses.items()})
        counters["controller_misses"] = self.stats.controller.misses
        return GatewayStatus(
            robot=self.config.robot,
            stamp_ns=time.time_ns(),
            state=self.state,
            uptime_s=0.0,  # stamped when a query is answered (gateway.telemetry)
            cycles=self.stats.cycles,
            counters=counters,
            message=f"port {self.config.port}"[:500],
        )

    def close(self, summary: dict[str, Any]) -> None:
        """The run is over: its summary into the log and the recording, which is closed."""
        if self.recorder is not None:
            self.event("summary", repr(summary))
            self.recorder.write_summary(summary)
            self.recorder.close()

    def summary(self, **extra: Any) -> dict[str, Any]:
        gate = self.gate
        return {
            **self.stats.summary(),
            "samples_accepted": gate.accepted,
            "samples_rejected": dict(gate.rejected),
            "samples_rejected_by_source": gate.log.by_source(),
            **_stall_figures(self.stall.summary()),
            "status_queries": dict(self.telemetry.queries) if self.telemetry else {},
            "zenoh_refused": self.telemetry.refusals() if self.telemetry else {},
            **extra,
        }


class AnsweredCycles:
    """The answered cycles waiting for ``books``, taken one part per :meth:`step`: a
    record's accounting and hold watchdog (:meth:`Bookkeeping.account`; ``watch``: whether
    a record's watchdog is kept), then each of its outputs (the telemetry, the recording's
    parts), oldest record first."""

    def __init__(self, books: Bookkeeping, watch: Callable[[CycleRecord], bool]) -> None:
        self.books, self.watch = books, watch
        self.records: deque[CycleRecord] = deque()
        self._outputs: deque[Callable[[], None]] = deque()  # of the record taken last

    def step(self) -> tuple[bool, CycleRecord | None]:
        """One part; returns whether more is left, and the record whose accounting found
        the data lost (else None)."""
        lost = None
        if self._outputs:
            self._outputs.popleft()()
        elif self.records:
            record = self.records.popleft()
            gone, outputs = self.books.account(record, self.watch(record))
            self._outputs.extend(outputs)
            lost = record if gone else None
        return bool(self._outputs or self.records), lost


def _stall_figures(stalls: StallSummary) -> dict[str, Any]:
    """The host stalls the gateway's own monitor saw: how many, the worst and the total
    stalled time (ms). A test or a bench that judges the gateway's timing reads them to
    tell a loaded machine from a slow gateway."""
    return {
        "host_stalls": stalls.count,
        "host_stall_worst_ms": round(1e3 * stalls.worst_s, 3),
        "host_stall_total_ms": round(1e3 * stalls.total_s, 3),
    }

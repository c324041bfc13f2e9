"""``--role controller``: what the suite records of each ALTER session the controller under
test runs: its ALTER_START and report, every request with its line times, the suite's
replies, the end. Times: ``time.monotonic`` s, on the line."""

from __future__ import annotations

from dataclasses import dataclass, field

from valter.conformance.line import Tx
from valter.protocol.messages import AlterEnd, AlterStart, CycleRequest, Error, LocationReport


@dataclass
class Session:
    """One ALTER session as the suite saw it."""

    index: int
    plan: str
    start: AlterStart
    t_start: float  # last byte of ALTER_START
    report: LocationReport | None = None  # the one after ALTER_START
    t_report: float = 0.0  # its last byte at the host (Q of TIM-6)
    requests: list[tuple[CycleRequest, float, float]] = field(default_factory=list)
    #: (read, chain) of each request (Received.read, .chain); (first, read, chain) of the
    #: report
    reads: list[tuple[float, float]] = field(default_factory=list)
    report_times: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reply_end: dict[int, Tx] = field(default_factory=dict)  # request index -> reply
    end: AlterEnd | None = None
    t_end: float = 0.0
    final_report: bool = False
    errors: list[tuple[Error, float]] = field(default_factory=list)
    raw_errors: list[bytes] = field(default_factory=list)  # every ERROR payload
    host_end_sent: int | None = None  # request index at which we sent ALTER_END
    #: why a time-out that ended this session was this machine's doing ("": it was not)
    spoiled: str = ""
    #: why a time-out with misses the controller caused (CYC-3) ended this session ("": none)
    stopped: str = ""
    #: the cause and text of such a time-out's last miss, which no request carries
    final_miss: tuple[str, str] | None = None

    @property
    def cycle_s(self) -> float:
        return self.start.cycle_us / 1e6

    @property
    def done(self) -> bool:
        return self.end is not None and self.final_report

    def boundary(self, index: int, byte_s: float) -> float | None:
        """Estimated line time of the cycle boundary of request ``index`` (the earliest
        anchored grid: a request queued behind another frame starts late, never early)."""
        if not self.requests:
            return None
        t = self.cycle_s
        grid0 = min(first - byte_s - i * t for i, (_, first, _) in enumerate(self.requests))
        return grid0 + index * t

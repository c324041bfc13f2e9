"""``--role host``: what the suite records of each session it runs as the controller:
every request (its boundary and when its last byte was on the line) and the replies to it
(each with the line times of its first and last byte). Times: ``time.monotonic`` s."""

from __future__ import annotations

from dataclasses import dataclass, field

from valter.conformance.line import Tx
from valter.protocol.messages import AlterData, AlterStart


@dataclass
class Cycle:
    """One request and what came back for it."""

    cycle: int
    boundary: float
    req: Tx | None = None  # the request as sent
    replies: list[tuple[AlterData, float, float]] = field(default_factory=list)
    probe: bool = False

    @property
    def req_last(self) -> float:
        """When the request's last byte was on the line."""
        assert self.req is not None
        return self.req.last

    def request_late_s(self, request_wire_s: float) -> float:
        """How much later (s) the request's last byte was on the line than planned: at the
        boundary plus the request's wire time ``request_wire_s``."""
        return self.req_last - (self.boundary + request_wire_s)


@dataclass
class Session:
    index: int
    start: AlterStart
    cycles: list[Cycle] = field(default_factory=list)
    t_end: float = 0.0
    probe: bool = False
    #: the host's ALTER_END (its cycle, the line time of its last byte): the suite ends
    #: the session at the next boundary (SES-5)
    host_end: tuple[int, float] | None = None

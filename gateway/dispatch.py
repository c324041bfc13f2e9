"""The gateway's one contact with the host protocol session (:mod:`gateway.session`).

:class:`Dispatch` holds the :class:`gateway.session.HostSession` and turns its events
into calls: a request goes to :meth:`Dispatch.on_request` (the loop's reply path), ALTER
start, the first LOCATION_REPORT and the end of a session go to the
:class:`gateway.reply.ReplyPath` and the bookkeeping, link news to the counters. It also
ends ALTER on data loss (ALTER_END or ERROR HOST_FAULT). Every call into the session
module is in this file.
"""

from __future__ import annotations

import logging
import time

from gateway.bookkeeping import Bookkeeping
from gateway.config import GatewayConfig
from gateway.reply import ReplyPath
from gateway.session import HostSession, LinkNotice, NoticeKind, Started
from valter.protocol import AlterEnd, CycleRequest, Error, Link, LocationReport
from valter.protocol.timing import budget


class Dispatch:
    """Session events -> reply path and bookkeeping; subclasses implement
    :meth:`on_request`, :meth:`on_session_started`, :meth:`on_session_dropped` and
    :meth:`request_stop`."""

    books: Bookkeeping
    path: ReplyPath

    def __init__(self, config: GatewayConfig) -> None:
        self.config = config
        b = budget(config.baud)
        link = Link(rep_timeout=b.rep_timeout_s, ack_delay=b.ack_delay_s, baud=config.baud)
        self.session = HostSession(config.baud, link)
        #: ALTER is being ended by the gateway (data loss): no second request
        self.ending = False
        self._in_session = False

    def on_request(self, request: CycleRequest, read_ns: int) -> None:
        raise NotImplementedError

    def on_session_started(self) -> None:
        raise NotImplementedError

    def on_session_dropped(self) -> None:
        raise NotImplementedError

    def request_stop(self, reason: str = "stop requested") -> None:
        raise NotImplementedError

    def handle(self, events: list, read_ns: int) -> None:
        """Each event in turn; one that raises is counted and logged (the first, then at
        each power of two) and the others are still handled: the link has accepted their
        frames, so they would not come again."""
        books = self.books
        for ev in events:
            try:
                self._handle_one(ev, read_ns)
            except Exception as exc:  # isolation: no input may stop the bookkeeping
                n = books.counters.get("event_errors", 0) + 1
                books.count("event_errors")
                if n & (n - 1) == 0:
                    books.event(
                        "event_error",
                        f"{type(ev).__name__} failed ({n} so far): {type(exc).__name__}: "
                        f"{str(exc)[:200]}",
                        logging.ERROR,
                    )
        books.session_counters = self.session.counters

    def _handle_one(self, ev: object, read_ns: int) -> None:
        books = self.books
        if isinstance(ev, CycleRequest):
            self.on_request(ev, read_ns)
        elif isinstance(ev, Started):
            self._on_started(ev)
        elif isinstance(ev, LocationReport):
            self._on_location(ev)
        elif isinstance(ev, AlterEnd):
            books.message("/alter/end", ev)
            self.drop_session(f"controller ended ALTER ({ev.reason.name})")
        elif isinstance(ev, Error):
            books.message("/alter/error", ev)
            books.stats.controller.on_error(ev.code, ev.arg)
            books.event(
                "controller_error",
                f"{ev.code.name} arg {ev.arg} at cycle {ev.cycle}",
                logging.WARNING,
            )
        elif isinstance(ev, LinkNotice):
            books.count(f"link_{ev.kind}")
            if ev.kind == "up":
                books.state = "idle"
            elif ev.kind == "restarted":
                self.drop_session("controller restarted the link")
            elif ev.kind is NoticeKind.VERSION:  # VER-3: that session is over for us
                self.drop_session("ALTER_START of another protocol version refused")
            level = logging.ERROR if ev.kind is NoticeKind.VERSION else logging.INFO
            books.event(f"link_{ev.kind}", ev.detail or ev.kind, level)  # VER-3: reported

    def _on_started(self, ev: Started) -> None:
        books = self.books
        if self._in_session:  # SES-3: a new ALTER_START ends the old session
            self.drop_session("replaced by a new ALTER_START")
        books.message("/alter/start", ev.start)
        self._in_session = True
        self.ending = False
        self.path.on_start(ev.start, ev.deadline_s)
        books.begin_session()
        books.state = "altering"
        self.on_session_started()
        books.event(
            "alter_start",
            f"mode {ev.start.mode!r} cycle {ev.start.cycle_us} us lead {ev.start.reply_lead}"
            f" deadline {ev.deadline_s * 1e3:.2f} ms",
        )
        if ev.unreachable:  # LIM-4, LIM-5: say so rather than cap silently
            books.event(
                "limit_unreachable",
                f"{', '.join(ev.unreachable)} beyond what non-cumulative ALTER_DATA can carry"
                " (20.47 mm, 2.047 deg): offsets are capped at that range",
                logging.WARNING,
            )

    def _on_location(self, report: LocationReport) -> None:
        self.books.message("/alter/location", report)
        corrector = self.path.on_location(report)
        if corrector is not None:
            cycle_us = self.path.start.cycle_us if self.path.start else None
            self.books.watchdog.begin(self.books.session_time(time.monotonic_ns(), cycle_us))
            self.books.event("corrector", f"limits {corrector.limits}")

    def drop_session(self, reason: str) -> None:
        books = self.books
        if self._in_session:
            self._in_session = False
            books.stats.sessions += 1
            books.event("alter_ended", reason)
            if self.config.sessions and books.stats.sessions >= self.config.sessions:
                self.request_stop(f"{books.stats.sessions} ALTER sessions done")
        # Not session.alter: the session cleared it itself (ALTER_END, a link restart), and
        # an ALTER_START later in the same read has set the next session's already.
        self.path.on_end()
        books.end_session()
        self.on_session_dropped()
        books.state = "idle" if self.session.link.running else "linking"

    def data_lost(self, cycle: int) -> None:
        """No valid data for longer than the hold limit: end ALTER as configured."""
        self.ending = True
        self.books.count("data_loss_stops")
        self.books.event(
            "data_loss",
            f"no valid sensor data for more than {self.config.hold_limit_ms:g} ms at cycle "
            f"{cycle}; ending ALTER with {self.config.on_data_loss}",
            logging.WARNING,
        )
        now = time.monotonic()
        if self.config.on_data_loss == "host_fault":
            self.session.fault(1, now)
        else:
            self.session.request_end(now)
        self.books.state = "ending"

"""The gateway's loop: I/O only (the port, timers, signals, the sample inbox).

Per CYCLE_REQUEST, nothing else before the write: the request's last byte is read
(``read_ns``) -> the session decodes it -> the sample is chosen (wall: the latest one
checked before the request, never waiting; lockstep: the one tagged with the request's
cycle, waiting at most ``lockstep_wait_ms``) -> :meth:`gateway.reply.ReplyPath.on_request`
-> the reply is written (``written_ns``) -> its :class:`gateway.records.CycleRecord` is
handed on. A read of two or more requests (a backlog, after a stall) is first followed by
the reads of what else is waiting, so the replies that can only be misses are left out
(CYC-9, :mod:`gateway.backlog`). Once every request of the read is answered (and, under
SCHED_FIFO, after a 0.2 ms pause that leaves the CPU to the kernel's work carrying the
replies: gateway.timing_log),
:class:`gateway.slack.Slack` runs the rest one item per loop turn, each isolated: the
next cycle's preparation, the bookkeeping (:class:`gateway.bookkeeping.Bookkeeping`), the
samples (polled and checked), a garbage collection, the status queries and the recording's
chunk check.

Samples are polled and checked only between requests, and when is
:class:`gateway.sample_feed.SampleFeed`'s rule. After the last check before a request (the
cut-off) its reply is computed ahead (:meth:`gateway.reply.ReplyPath.propose`), so the
request finds it ready unless a sample or the corrector changed since.

A lost port closes the transport and reopens the same path with exponential backoff
(gateway.port), then restarts the link; a link restart or ALTER_END from the controller drops the
session. SIGINT/SIGTERM end ALTER (ALTER_END, waiting up to 1 s for the controller's
answer), flush the recording and return 0.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import signal
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from gateway.backlog import RequestReads
from gateway.bookkeeping import AnsweredCycles, Bookkeeping
from gateway.config import GatewayConfig
from gateway.correction import Measurement
from gateway.dispatch import Dispatch
from gateway.feedback import JointFeedback
from gateway.intake import LockstepWait, SampleIntake, Verifier
from gateway.next_request import NextRequest
from gateway.port import PortKeeper
from gateway.recorder import GatewayRecorder
from gateway.reply import ReplyPath
from gateway.safety import SampleGate
from gateway.sample_feed import SampleFeed
from gateway.slack import GarbageCollection, Slack
from gateway.timing_log import LoopTimes
from valter import realtime
from valter.allocator import PeriodicTrim
from valter.protocol import CycleRequest
from valter.stall_spans import overlap

if TYPE_CHECKING:
    from valter.stall import StallMonitor

#: how long the loop keeps running after a stop, so the controller's last messages are
#: acknowledged (DDCMP ack_delay is 20 ms; a LOCATION_REPORT takes 32 ms at 19200 baud)
LINGER_S = 0.25
#: the stall monitor's sleep between wake-ups, and the GIL switch interval (s)
STALL_PERIOD_S = 0.0005
SWITCH_INTERVAL_S = 0.0005
#: how often samples are polled between requests, without ALTER, and while a lockstep
#: request waits (s; a sample that comes then wakes the loop at once: _from_any_thread)
SAMPLE_POLL_S = 0.005
SAMPLE_POLL_IDLE_S = 0.05
SAMPLE_WAIT_POLL_S = 0.005
#: while replies were written this recently (ns), the periodic slack work (status queries,
#: the recording's chunk check) follows each reply instead of the sample tick: at the
#: tick's own phase it could be running when a request's last byte came (the timing log
#: showed paced requests waiting for the chunk check, bench.bench_controller_view)
REPLYING_NS = 100_000_000


class Gateway(Dispatch):
    """One gateway run with ``config`` (see :mod:`gateway.config`); ``verifier`` checks
    each sample's authenticity (:mod:`gateway.intake`)."""

    def __init__(self, config: GatewayConfig, verifier: Verifier | None = None) -> None:
        super().__init__(config)
        self.stall = _stall_monitor(config)
        gate = SampleGate.from_config(config)
        self.recorder = GatewayRecorder(config.record, config.to_dict()) if config.record else None
        self.books = Bookkeeping(config, self.stall, gate, self.recorder)
        self.intake = SampleIntake(
            gate, verifier, self.recorder.write_sample if self.recorder else None
        )
        self.path = ReplyPath(config, JointFeedback())
        self._zenoh = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.slack = Slack(lambda f: self._loop.call_soon(self.times.run, self.slack, f))
        self.times = LoopTimes.of(config.timing_log, config.realtime_priority, self.slack)
        self.port = PortKeeper(
            config, self.books, self.times.reader(self._on_data), self._port_opened,
            self._port_lost, lambda: self._stop is None or self._stop.is_set(), self.request_stop,
        )  # fmt: skip
        self.reads = RequestReads(self.session.feed_ns, lambda: self.port.transport,
                                  config.clock != "lockstep", self.books.count)  # fmt: skip
        self._stop: asyncio.Event | None = None
        self._alter_ended: asyncio.Event | None = None
        self._timer: asyncio.TimerHandle | None = None
        self._timer_due = 0.0  # when it fires (time.monotonic)
        self.next_request = NextRequest(wall_clock=config.clock != "lockstep")
        self.samples = SampleFeed(
            self.intake, lambda: self.books.telemetry, self.slack, self.next_request,
            lambda s, name, f: self._loop.call_later(s, self.times.timed, name, f),
            lambda: self.session.alter is not None, self.path.propose,
        )  # fmt: skip
        self.wait = LockstepWait(
            self.intake, self.samples.poll, lambda s, f: self._loop.call_later(s, f),
            self._answer_now, config.lockstep_wait_ms / 1000.0, SAMPLE_WAIT_POLL_S,
        )  # fmt: skip
        path = self.path  # a record of the live session, which corrects, is watched
        self.answered = AnsweredCycles(
            self.books, lambda r: r.session == path.session and path.corrector is not None
        )
        self._gc = GarbageCollection()
        self._started_mono = time.monotonic()
        self._max_age_ns = int(config.max_age_ms * 1e6)
        self._chunk_check = (self.recorder.flush_if_due,) if self.recorder else ()
        self._trim = PeriodicTrim()
        # status queries (once Zenoh is up), the chunk check, giving free memory back
        self._periodic: tuple = ()

    # --- life cycle ------------------------------------------------------------------
    async def run(self) -> int:
        """Run until a signal, ``sessions`` or ``duration_s``; 0 on a clean stop, 1 when
        the port was refused for good (gateway.port)."""
        from gateway.telemetry import Telemetry
        from valter.bus import open_session

        cfg = self.config
        self._loop = loop = asyncio.get_running_loop()
        self._stop, self._alter_ended = asyncio.Event(), asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self.request_stop, f"signal {sig.name}")
        try:
            self._zenoh = open_session(zenoh_config(cfg))
            # after Zenoh (its threads stay normal), before the stall monitor (it inherits)
            self.books.event("scheduling", realtime.apply(cfg.realtime_priority, cfg.cpus))
            self.stall.start()
            self.stall.pause()  # until ALTER starts (gateway.bookkeeping)
            self.path.warm_up()  # the first session's corrector is then built warm
            _freeze_startup_objects()
            status = self.books.status
            self.books.telemetry = Telemetry(
                self._zenoh, cfg.robot, cfg.sources, status, self._started_mono,
                self.intake.count_foreign,
                _from_any_thread(loop, self.wait.poke) if cfg.clock == "lockstep" else None,
            )  # fmt: skip
            self._periodic = (self.books.telemetry.serve, *self._chunk_check, self._trim)
            self._sample_tick()
            if cfg.duration_s:
                loop.call_later(cfg.duration_s, self.request_stop, "duration reached")
            self.port.open(loop)
            await self._stop.wait()
            self.port.cancel()
            await self._end_alter_on_exit()
            await asyncio.sleep(LINGER_S)  # acknowledge the controller's last messages
            self.slack.run_all()
        finally:
            gc.enable()
            self._close()
        return 1 if self.port.failure else 0

    async def _end_alter_on_exit(self) -> None:
        session = self.session
        if session.alter is None or self.port.transport is None or not session.link.running:
            return
        self._alter_ended.clear()
        self.session.request_end(time.monotonic())
        self._flush()
        self.books.event("alter_end", "ALTER_END sent at shutdown")
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._alter_ended.wait(), 1.0)

    def _close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        self.port.close()
        if self.books.telemetry is not None:
            self.books.telemetry.close()
        if self._zenoh is not None:
            self._zenoh.close()
        self.stall.stop()
        self.times.close()
        self.books.close(self.summary())

    # --- the port (gateway.port) ------------------------------------------------------
    def _port_opened(self) -> None:
        self.books.state = "linking"
        self.session.start(time.monotonic())
        self._flush()

    def _port_lost(self, reason: str) -> None:
        self.session.link.halt()
        self.session.alter = None  # lost with the line
        self.drop_session("port lost")

    def _flush(self) -> None:
        wire = self.session.data_to_send()
        if wire and self.port.transport is not None:
            self.port.transport.write(wire)
        due = self.session.next_deadline()
        if self._timer is not None:
            # an earlier timer is kept: it fires, finds nothing due and arms for ``due``
            # (each reply moves the REP timer later: no timer made and cancelled per reply)
            if due is not None and self._timer_due <= due:
                return
            self._timer.cancel()
            self._timer = None
        if due is not None and self._loop is not None:
            self._timer_due = due
            wait_s = max(0.0, due - time.monotonic())
            self._timer = self._loop.call_later(wait_s, self.times.timed, "link_timer", self._tick)

    def _tick(self) -> None:
        self._timer = None
        try:
            self.handle(self.session.tick(time.monotonic()), time.monotonic_ns())
        finally:
            self._flush()  # the link's ACK/NAK and its timers, whatever happened

    def _on_data(self, data: bytes, read_ns: int) -> None:
        try:
            for events, at_ns in self.reads.of(data, read_ns):  # a backlog: gateway.backlog
                self.handle(events, at_ns)
        finally:
            self._flush()

    # --- the reply path --------------------------------------------------------------
    def on_request(self, request: CycleRequest, read_ns: int) -> None:
        self.books.stats.controller.on_request(request)
        if self.session.alter is None:
            return  # the controller ended ALTER later in the same read
        if self.config.clock == "lockstep":
            self.samples.poll()
            self.intake.drain()
            self.wait.offer(request, read_ns)  # answered now unless it has to wait
            return
        m = self.intake.latest_valid(read_ns, self._max_age_ns)
        self._answer(request, read_ns, m, ())

    def _answer(
        self, request: CycleRequest, read_ns: int, m: Measurement | None, extra: tuple[str, ...]
    ) -> None:
        cpu_ns = time.thread_time_ns()
        refused = self.session.refusal(request)
        if refused is not None:  # not computed: the corrector's total is what was sent
            self.books.count(f"reply_not_sent_{refused}")
            return
        answered = self.path.on_request(request, read_ns, m, extra)
        if answered is None:
            return
        reply, record = answered
        # timed from now, when it goes on the line (LNK-14's REP timer, the lateness
        # prediction), not from when the request was read
        self.session.reply(reply, time.monotonic())
        wire = self.session.data_to_send()
        if self.port.transport is not None:
            self.port.transport.write(wire)
        record.written_ns = time.monotonic_ns()
        record.cpu_ns = time.thread_time_ns() - cpu_ns
        self.next_request.replied(read_ns, record.start.cycle_us)
        self.answered.records.append(record)
        self.slack.add_urgent(self.path.prepare_step)
        self.slack.add(
            self._account, self.samples.drain, self.samples.arm_cutoff, self._gc.collect,
            *self._periodic,
        )  # fmt: skip
        self.times.replied(request.cycle, read_ns, record.written_ns)

    def _answer_now(
        self, request: CycleRequest, read_ns: int, m: Measurement | None, extra: tuple[str, ...]
    ) -> None:
        """Answer a request that waited (lockstep) and send what the session queued."""
        self._answer(request, read_ns, m, extra)
        self._flush()

    # --- work in the slack -----------------------------------------------------------
    def _account(self) -> bool:
        """One part of the answered cycles' bookkeeping; True while more is left."""
        more, lost = self.answered.step()
        if lost is not None and not self.ending:
            self.data_lost(lost.request.cycle)
            self._flush()  # the ALTER_END goes out now, not with the next reply
        return more

    # --- samples, timers -------------------------------------------------------------
    def _sample_tick(self) -> None:
        """Every :data:`SAMPLE_POLL_S`: poll samples and check them (while ALTER runs, as
        gateway.sample_feed says); queue the bus's work and the chunk check in the slack,
        unless replies flow (they then follow each reply)."""
        self.samples.tick(time.monotonic_ns(), self.wait.pending or self.session.alter is None)
        self.wait.check()
        if time.monotonic_ns() - self.times.last_reply_ns > REPLYING_NS:
            self.slack.add(*self._periodic)  # else after each reply
        if not self._stop.is_set():
            wait_s = SAMPLE_POLL_IDLE_S if self.session.alter is None else SAMPLE_POLL_S
            self.samples.next_tick(wait_s, self._sample_tick)

    def on_session_started(self) -> None:
        self.samples.session_started(SAMPLE_POLL_S)

    def on_session_dropped(self) -> None:
        self.wait.cancel()
        self.next_request.reset()
        if self._alter_ended is not None:
            self._alter_ended.set()

    def request_stop(self, reason: str = "stop requested") -> None:
        if self._stop is not None and not self._stop.is_set():
            self.books.event("stop", reason)
            self._stop.set()

    def summary(self) -> dict:
        return self.books.summary(
            **self.path.summary(),
            **self.intake.summary(),
            **with_stalled_ms(self.stall, self.slack.summary()),
            **self._trim.summary(),
            loop_yields=self.times.yields,
        )


def _from_any_thread(
    loop: asyncio.AbstractEventLoop, work: Callable[[], None]
) -> Callable[[], None]:
    """A call that runs ``work`` on ``loop`` and may be made from any thread: Zenoh's, at
    each lockstep sample, so that a request waiting for its sample is checked now, not at
    its next poll (nothing after the loop has closed)."""

    def call() -> None:
        with contextlib.suppress(RuntimeError):  # the loop has closed
            loop.call_soon_threadsafe(work)

    return call


def with_stalled_ms(monitor: StallMonitor, slack: dict[str, Any]) -> dict[str, Any]:
    """The slack's summary with, for each of its ``loop_long_slices``, ``stalled_ms``: how
    much of the item ``monitor`` saw stalled (ms). A hypervisor that charges a pause to the
    running thread makes a paused item look like one that worked; its stalled time tells
    them apart."""
    for item in slack["loop_long_slices"]:
        t0, t1 = item["start_mono_ns"], item["start_mono_ns"] + int(item["ms"] * 1e6)
        spans = [(s.start_ns / 1e6, s.end_ns / 1e6) for s in monitor.stalls_between(t0, t1)]
        item["stalled_ms"] = round(overlap(spans, t0 / 1e6, t1 / 1e6), 3)
    return slack


def _stall_monitor(config: GatewayConfig):
    """The host-stall monitor of ``config`` (valter.stall). The loop and the monitor hand
    the GIL to each other within :data:`SWITCH_INTERVAL_S`, so neither delays the other
    longer (Python's default is 5 ms). Under SCHED_FIFO the monitor runs one priority above
    the loop: at the loop's own priority on the loop's one CPU it could not wake while the
    loop worked (FIFO does not share a CPU between equals), and counted the loop's own long
    work as host stalls, excusing the gateway's late replies."""
    from valter.stall import StallMonitor

    sys.setswitchinterval(SWITCH_INTERVAL_S)
    p = config.realtime_priority  # at most 98 (gateway.options), so p + 1 is allowed
    return StallMonitor(
        threshold_s=config.stall_threshold_ms / 1000.0,
        period_s=STALL_PERIOD_S,
        priority=p + 1 if p else 0,
    )


def _freeze_startup_objects() -> None:
    """No collection may interrupt a reply: start-up objects go to the permanent generation
    and the collector is off; the loop collects in the slack after each reply instead."""
    gc.collect()
    gc.freeze()
    gc.disable()


def zenoh_config(config: GatewayConfig):
    """The Zenoh session config of ``config`` (file, listen, connect; valter.bus rules)."""
    from valter.bus import session_config

    return session_config(config.zenoh_config, config.listen, config.connect)

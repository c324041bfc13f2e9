"""The gateway's sample intake: every sensor sample enters here, and only here.

:meth:`SampleIntake.check` is the one check a sample passes before it may drive a
correction, cheapest first: its size (:data:`gateway.safety.MAX_SAMPLE_BYTES`, counted
``oversized`` without reading the payload), its authenticity (when a key store is
configured: the :class:`Verifier`'s verdict over the key, the payload bytes and Zenoh's
attachment, before any parsing; refusals counted by the verifier's reason, e.g.
``unsigned`` or ``bad_signature``), then :class:`gateway.safety.SampleGate` (schema,
range, time stamp).

Samples are queued as they are polled from Zenoh. The loop polls, checks and records them
between requests (:meth:`SampleIntake.drain`, in the slack), never on the reply path: in
wall-clock mode a request only tests the freshness of the latest valid sample
(:meth:`SampleIntake.latest_valid`), so every sample taken from Zenoh is checked, counted
and recorded once (a loop a whole Zenoh queue behind loses the oldest there, unseen:
gateway.telemetry), and no sample, however many arrive, makes a reply wait. Samples on keys
the gateway does not accept never reach this queue (the subscription names the configured
sources); :meth:`SampleIntake.count_foreign` counts what a watching subscription saw of
them, per source, in the slack.

While a backlog waits (more queued, or still in Zenoh's queue, than a slice checks), the
newest sample of each source is checked ahead of it (:meth:`SampleIntake.ahead`), so the
requests are served fresh samples however long the backlog takes to clear; when the queue
reaches such a sample it is neither checked nor recorded again (at most
:data:`AHEAD_KEPT` are remembered, more than Zenoh's queues and this one can hold).

Recording: every accepted sample (the replay needs them), and a bounded sample of the
rejected ones (:data:`REJECTED_RECORD_RATE` per second, :data:`REJECTED_RECORD_BURST` at
once); the counts cover all it took. A sample checked ahead is recorded then, before the
older ones of the backlog.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Protocol

from gateway.correction import Measurement
from gateway.recent import RecentSet
from gateway.safety import MAX_SAMPLE_BYTES, SampleGate
from gateway.telemetry import POLL_LIMIT, SAMPLE_QUEUE, SensorMessage, identity
from gateway.throttle import TokenBucket
from valter.protocol import CycleRequest

#: rejected samples recorded at most per second on average, and at once
REJECTED_RECORD_RATE = 20.0
REJECTED_RECORD_BURST = 100.0
#: samples checked ahead whose copy in the queue is still to come, remembered per source
#: (a copy waits in Zenoh's queue or this one, which hold fewer than this)
AHEAD_KEPT = SAMPLE_QUEUE + 4 * POLL_LIMIT


class Verdict(Protocol):
    ok: bool
    reason: str


class Verifier(Protocol):
    """The authenticity check (``valter.security.verify.SampleVerifier``): ``now_ns`` is
    the wall clock (``time.time_ns``)."""

    def verify(
        self, key_expr: str, payload: bytes, attachment: bytes | None, now_ns: int
    ) -> Verdict: ...


#: records one sample: the message and the verdict (``accepted`` or the reason)
SampleSink = Callable[[SensorMessage, str], None]


class SampleIntake:
    """Queue, check and record the samples of one gateway."""

    def __init__(
        self, gate: SampleGate, verifier: Verifier | None = None, record: SampleSink | None = None
    ) -> None:
        self.gate = gate
        self.verifier = verifier
        self.record = record
        self.inbox: deque[SensorMessage] = deque()
        self._rejected_records = TokenBucket(REJECTED_RECORD_RATE, REJECTED_RECORD_BURST)
        #: rejected samples not recorded (the bounded sample left them out)
        self.unrecorded = 0
        #: identities of the samples checked ahead whose queued copy has not come yet
        self._ahead = RecentSet(AHEAD_KEPT * max(1, len(gate.sources)))
        #: samples checked before older ones that were queued here or in Zenoh's queue
        self.checked_ahead = 0

    def __len__(self) -> int:
        return len(self.inbox)

    def summary(self) -> dict[str, int]:
        """The gateway summary's counts of the intake's own (docs/gateway.md)."""
        return {
            "samples_rejected_unrecorded": self.unrecorded,
            "samples_checked_ahead": self.checked_ahead,
        }

    def take(self, messages: Iterable[SensorMessage]) -> None:
        self.inbox.extend(messages)

    def check(self, message: SensorMessage) -> Measurement | None:
        """The one check of a sample (see the module docstring); the measurement or None
        (the gate's ``last_reason`` says why)."""
        gate = self.gate
        if message.size > MAX_SAMPLE_BYTES:
            gate.reject(
                gate.source_of(message.key),
                "oversized",
                f"{message.size} bytes; allowed {MAX_SAMPLE_BYTES}",
            )
            return None
        if self.verifier is not None:
            verdict = self.verifier.verify(
                message.key, message.data, message.attachment, time.time_ns()
            )
            if not verdict.ok:
                reason = verdict.reason or "bad_signature"
                detail = getattr(verdict, "detail", "") or "authenticity check failed"
                gate.reject(gate.source_of(message.key), reason, detail)
                return None
        return gate.offer(message)

    def latest_valid(self, now_ns: int, max_age_ns: int) -> Measurement | None:
        """Wall clock: the latest sample that passed the check, if still fresh at ``now_ns``
        (monotonic); nothing queued is checked here."""
        gate = self.gate
        return gate.fresh(gate.latest, now_ns=now_ns, max_age_ns=max_age_ns)

    def latest(self) -> Measurement | None:
        """The latest sample that passed the check, fresh or not; nothing is counted (the
        request's :meth:`latest_valid` decides whether it is used)."""
        return self.gate.latest

    def drain(self, budget_ns: int | None = None) -> bool:
        """Check and record the queued samples, oldest first, for at most ``budget_ns``
        (None: all), skipping those already checked ahead. True if samples remain."""
        end = None if budget_ns is None else time.monotonic_ns() + budget_ns
        inbox, ahead = self.inbox, self._ahead
        while inbox:
            message = inbox.popleft()
            if ahead and ahead.discard(identity(message)):
                continue
            self._check_and_record(message)
            if end is not None and time.monotonic_ns() > end:
                break
        return bool(inbox)

    def ahead(self, newest: Iterable[SensorMessage]) -> None:
        """Check and record now, ahead of the backlog, the newest sample of each source:
        those of ``newest`` (still in Zenoh's queue: :meth:`gateway.telemetry.Telemetry.
        newest`), else the source's last one queued; each once."""
        # an oversized one cannot serve: it waits for its turn, and the one before it serves
        latest = {m.key: m for m in self.inbox if m.size <= MAX_SAMPLE_BYTES}
        latest.update((m.key, m) for m in newest if m.size <= MAX_SAMPLE_BYTES)
        ahead = self._ahead
        for message in latest.values():
            ident = identity(message)
            if ident in ahead:
                continue
            self._check_and_record(message)
            self.checked_ahead += 1
            ahead.add(ident)

    def _check_and_record(self, message: SensorMessage) -> None:
        verdict = self.gate.verdict(self.check(message))
        if self.record is not None:
            if verdict == "accepted" or self._rejected_records.allow():
                self.record(message, verdict)
            else:
                self.unrecorded += 1

    def count_foreign(self, seen: Iterable[tuple[str, int]]) -> None:
        """Count samples seen on sensor keys the gateway does not accept (key, size)."""
        gate = self.gate
        for key, size in seen:
            source, known = gate.classify(key)
            if not known:
                gate.reject(source, "unknown_source", f"key {key!r} ({size} bytes) not accepted")


#: answers a request: the request, its read time (monotonic ns), the sample, extra flags
Answer = Callable[[CycleRequest, int, Measurement | None, tuple[str, ...]], None]


@dataclass(slots=True)
class _Waiting:
    """A request waiting for its sample, with its time-out handle."""

    request: CycleRequest
    read_ns: int
    timeout: Any = None


class LockstepWait:
    """Lockstep: requests whose tagged sample has not arrived wait for it, in the order
    they came (CYC-9: replies in the order of the requests), each at most ``wait_s``; the
    samples are polled when one comes (:meth:`poke`) and every ``poll_s``. A request
    that comes while others wait queues behind them even if its own sample is there. One
    whose sample came and was refused (no echo, out of range) is answered holding at once
    (flag ``sample_<reason>``); one whose time is up is answered holding (flag
    ``lockstep_timeout``, counted ``stale``). ``poll`` collects new samples into the
    intake; ``call_later(delay_s, f)`` is the loop's timer (returns a handle with
    ``cancel``)."""

    def __init__(
        self,
        intake: SampleIntake,
        poll: Callable[[], None],
        call_later: Callable[[float, Callable[[], None]], Any],
        answer: Answer,
        wait_s: float,
        poll_s: float,
    ) -> None:
        self._intake, self._poll, self._later, self._answer = intake, poll, call_later, answer
        self._wait_s, self._poll_s = wait_s, poll_s
        self._queue: deque[_Waiting] = deque()  # oldest first
        self._ticking = False

    @property
    def pending(self) -> int:
        """How many requests wait."""
        return len(self._queue)

    def offer(self, request: CycleRequest, read_ns: int) -> None:
        """Answer ``request`` now if nothing waits and its sample is there, else queue it."""
        entry = _Waiting(request, read_ns)
        entry.timeout = self._later(self._wait_s, lambda: self._expire(entry))
        self._queue.append(entry)
        self.check()
        if self._queue and not self._ticking:
            self._ticking = True
            self._later(self._poll_s, self._tick)

    def cancel(self) -> None:
        """Forget every waiting request (the session ended)."""
        for entry in self._queue:
            entry.timeout.cancel()
        self._queue.clear()

    def check(self) -> None:
        """Answer the waiting requests, oldest first, as long as their samples are there."""
        queue, gate = self._queue, self._intake.gate
        while queue:
            cycle = queue[0].request.cycle
            m = gate.for_cycle(cycle)
            refused = None if m is not None else gate.refused_for(cycle)
            if m is None and refused is None:
                return
            entry = queue.popleft()
            entry.timeout.cancel()
            # a refused sample (no echo, out of range): held at once, not after the wait
            self._answer(entry.request, entry.read_ns, m, () if m else (f"sample_{refused}",))

    def poke(self) -> None:
        """A sample came (the bus's wake, :class:`gateway.telemetry.Telemetry`): poll and
        answer what it lets through now, not at the next poll."""
        if self._queue:
            self._poll()
            self._intake.drain()
            self.check()

    def _tick(self) -> None:
        self._ticking = False
        self.poke()
        if self._queue:
            self._ticking = True
            self._later(self._poll_s, self._tick)

    def _expire(self, entry: _Waiting) -> None:
        """``entry``'s time is up: it and any request before it (none: the waits are
        equal and in order) are answered holding."""
        if not any(e is entry for e in self._queue):
            return
        while self._queue:
            done = self._queue.popleft()
            done.timeout.cancel()
            cycle = done.request.cycle
            self._intake.gate.reject("lockstep", "stale", f"no sample for cycle {cycle}")
            self._answer(done.request, done.read_ns, None, ("lockstep_timeout",))
            if done is entry:
                break
        self.check()

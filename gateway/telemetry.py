"""Zenoh side of the gateway (protocols/zenoh.md): sensor subscriptions, per-cycle state,
status queryable. No Python runs on Zenoh's threads: every entity hands over through a
Zenoh channel that the loop drains, so they never take the GIL from the loop.

- **Samples**: one subscription per configured source, on its exact key
  (``valter/<robot>/sensor/<kind>/<id>``), into a ring channel of :data:`SAMPLE_QUEUE`:
  samples on other keys, a flood under a made-up id included, are dropped by Zenoh and
  cost the loop nothing. A ring, not a FIFO: a full FIFO holds Zenoh's thread, which then
  updates no subscription of the session (the ring of one below kept a sample seconds
  old, every request found it stale, and the hold limit ended ALTER) and back-pressures
  the probe's publisher; a ring overwrites its oldest sample, unchecked and unrecorded
  (the gap shows in the recording's ``seq``), only when the loop is
  :data:`SAMPLE_QUEUE` samples behind. :meth:`Telemetry.poll` drains it (about 1.5 us a
  sample) between requests (gateway.sample_feed says when); a payload over
  :data:`MAX_PAYLOAD_BYTES` is not copied (its size is kept, the intake counts it
  ``oversized``).
- **Newest sample**: beside each queue, a subscription on the same key into a ring of one,
  so that while a backlog waits in the queue the newest sample can serve the requests
  (:meth:`Telemetry.newest`; its queued copy comes later, and the intake neither checks
  nor records it twice).
- **Foreign samples**: a second subscription on ``valter/<robot>/sensor/*/*`` into a ring
  channel (:data:`FOREIGN_QUEUE`, oldest dropped) that the loop drains in its slack
  (:meth:`Telemetry.foreign`, keys and sizes only) so that samples on keys it does not
  accept are still counted per source (a lower bound under a flood).
- **Cycle state**: a :class:`valter.bus.CycleState` on ``valter/<robot>/gateway/cycle``
  once per cycle, after the reply is written (congestion control DROP).
- **Status**: ``valter/<robot>/gateway/status`` answers a query for exactly that key, with
  no payload and no parameters, with a :class:`valter.bus.GatewayStatus` stamped when it
  is answered (``stamp_ns``, ``uptime_s``); a query for a wildcard that merely includes
  the key gets nothing, one with a payload or parameters an error reply. Queries wait in
  a ring channel (:data:`QUERY_QUEUE`) and are answered from the loop's slack (within
  :data:`gateway.loop.SAMPLE_POLL_S`, with the loop's current counters), at most
  :data:`STATUS_RATE` per second (:data:`STATUS_BURST` at once): a query flood cannot take
  the loop's time.
- **Zenoh's own refusals**: the sessions Zenoh's authentication refused and the messages
  its access control dropped never reach Python; ``valter-gateway`` counts them from
  Zenoh's log (:mod:`valter.bus.refusal_tap`) and :meth:`Telemetry.refusals` gives them
  to the status counters (``zenoh_refused_<reason>``) and the summary.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass

from gateway.recent import RecentSet
from gateway.safety import MAX_SAMPLE_BYTES
from gateway.throttle import TokenBucket
from valter.bus import (
    BusMessage,
    CycleState,
    GatewayStatus,
    cycle_key,
    declare_stream_publisher,
    query_json,
    refusal_tap,
    sensor_key,
    sensor_samples_selector,
    status_key,
)

#: samples a source's queue holds before the oldest is overwritten (4 s of a 1 kHz sensor)
SAMPLE_QUEUE = 4096
#: samples taken from one source per poll (a 1 kHz probe brings 28 in a 28 ms cycle)
POLL_LIMIT = 64
#: identities of the samples polled, kept per source so that Telemetry.newest never gives
#: one again (four polls' worth: the ring of one lags the queue by microseconds)
TAKEN_KEPT = 4 * POLL_LIMIT
#: foreign samples kept between two drains (the rest are dropped, oldest first)
FOREIGN_QUEUE = 4096
#: payloads larger than this are not copied out of Zenoh (bytes)
MAX_PAYLOAD_BYTES = MAX_SAMPLE_BYTES
#: status queries waiting for the loop (oldest dropped) and answered per second / at once
QUERY_QUEUE = 64
STATUS_RATE = 50.0
STATUS_BURST = 10.0
#: why a gateway counts no Zenoh refusals (valter-gateway taps them when its Zenoh config
#: authenticates or has access control)
NOT_TAPPED = "the session has neither authentication nor access control"
#: how long the gateway waits at its end for the routers' refusal counts (s)
ROUTER_QUERY_S = 1.0
#: how often the slack's bus work takes the refusal tap's latest counts (s): it notices a
#: reader that ended within this, and the counts are never older
TAP_POLL_S = 1.0


@dataclass(frozen=True)
class SensorMessage(BusMessage):
    """A received sample with Zenoh's attachment (the authenticity check's, or None) and
    the payload's size in bytes (``data`` is empty when it was over the limit)."""

    attachment: bytes | None = None
    size: int = 0


#: what tells two received samples apart (:func:`identity`)
Identity = tuple[str, bytes, bytes | None, int]


def identity(message: SensorMessage) -> Identity:
    """The key, payload, attachment and size of ``message``: the two copies of one sample
    (its queue's and its ring's) are equal in all four; a copy with a forged attachment, or
    an empty payload beside an oversized one (not copied), is another sample."""
    return (message.key, message.data, message.attachment, message.size)


class Telemetry:
    """Zenoh entities of one gateway on an open ``session``; ``sources`` are the accepted
    ``kind/id`` names; ``status`` makes the status snapshot (on the loop, only when a
    query is answered); ``started_mono`` (``time.monotonic``) is when the gateway started;
    ``count_foreign`` takes the keys and sizes of samples on keys not subscribed to;
    ``wake`` (lockstep), if given, is called on Zenoh's thread at each sample of a source
    and must only hand over to the loop (``call_soon_threadsafe``)."""

    def __init__(
        self,
        session,
        robot: str,
        sources: tuple[str, ...],
        status: Callable[[], GatewayStatus],
        started_mono: float,
        count_foreign: Callable[[list[tuple[str, int]]], None],
        wake: Callable[[], None] | None = None,
    ) -> None:
        import zenoh

        self.robot = robot
        self._session = session
        self._routers: list[dict] = []
        self._tap_due = 0.0
        self._status = status
        self._status_key = status_key(robot)
        self._started_mono = started_mono
        self._count_foreign = count_foreign
        self._subscribers = [
            session.declare_subscriber(
                sensor_key(robot, *source.split("/", 1)), zenoh.handlers.RingChannel(SAMPLE_QUEUE)
            )
            for source in sources
        ]
        self._accepted = {str(s.key_expr) for s in self._subscribers}
        self._rings = [
            session.declare_subscriber(s.key_expr, zenoh.handlers.RingChannel(1))
            for s in self._subscribers
        ]
        self._wakers = [
            session.declare_subscriber(s.key_expr, lambda _sample: wake())
            for s in (self._subscribers if wake is not None else ())
        ]
        #: per source, the identities (:func:`identity`) of the last :data:`TAKEN_KEPT`
        #: samples polls took, oldest first
        self._taken = [RecentSet(TAKEN_KEPT) for _ in self._subscribers]
        self._watcher = session.declare_subscriber(
            sensor_samples_selector(robot), zenoh.handlers.RingChannel(FOREIGN_QUEUE)
        )
        self._publisher = declare_stream_publisher(session, cycle_key(robot), must_not_drop=False)
        self._queryable = session.declare_queryable(
            self._status_key, zenoh.handlers.RingChannel(QUERY_QUEUE)
        )
        self._answers = TokenBucket(STATUS_RATE, STATUS_BURST)
        #: status queries by outcome
        self.queries = {"answered": 0, "refused": 0, "wildcard": 0, "rate_limited": 0}

    def poll(self, limit: int = POLL_LIMIT) -> list[SensorMessage]:
        """The samples received since the last call, oldest first, undecoded (each stamped
        with the receive times of when it was taken), at most ``limit`` per source: with the
        caller polling only while its queue is short (gateway.sample_feed), a flood stays
        in Zenoh's bounded ring (the oldest overwritten) instead of costing the loop
        milliseconds of copying."""
        out: list[SensorMessage] = []
        for subscriber, taken in zip(self._subscribers, self._taken, strict=True):
            count = 0
            while count < limit and (sample := subscriber.try_recv()) is not None:
                count += 1
                message = _message(sample)
                out.append(message)
                taken.add(identity(message))
        return out

    def newest(self) -> list[SensorMessage]:
        """Per source, the newest sample received, if :meth:`poll` has not taken it yet
        (its copy then still waits in the queue), else nothing; stamped when taken. Zenoh
        hands each sample to the queue and to the ring one after the other on its own
        thread, so the ring may lag what polls took: a sample among the last
        :data:`TAKEN_KEPT` taken is not given again."""
        out: list[SensorMessage] = []
        for ring, taken in zip(self._rings, self._taken, strict=True):
            sample = ring.try_recv()
            if sample is not None:
                message = _message(sample)
                if identity(message) not in taken:
                    out.append(message)
        return out

    def foreign(self, limit: int = 1024) -> list[tuple[str, int]]:
        """Keys and sizes of samples seen on sensor keys not subscribed to (at most
        ``limit`` per call)."""
        out: list[tuple[str, int]] = []
        accepted = self._accepted
        while len(out) < limit and (sample := self._watcher.try_recv()) is not None:
            key = str(sample.key_expr)
            if key not in accepted:
                out.append((key, len(sample.payload)))
        return out

    def serve(self) -> None:
        """The slack's bus work: answer the status queries, hand on the foreign samples,
        take the refusal tap's latest counts every :data:`TAP_POLL_S`."""
        self.answer_queries()
        self._count_foreign(self.foreign())
        now = time.monotonic()
        if now >= self._tap_due and (tap := refusal_tap.current()) is not None:
            self._tap_due = now + TAP_POLL_S
            tap.poll()

    def publish(self, state: CycleState) -> None:
        self._publisher.put(state.encode())

    def answer_queries(self) -> None:
        """Answer the waiting status queries (see the module docstring)."""
        while (query := self._queryable.try_recv()) is not None:
            try:
                self._answer(query)
            finally:
                query.drop()

    def _answer(self, query) -> None:
        if str(query.key_expr) != self._status_key:
            self.queries["wildcard"] += 1
            return
        if not self._answers.allow():
            self.queries["rate_limited"] += 1
            return
        if query.payload is not None or str(query.parameters):
            self.queries["refused"] += 1
            query.reply_err(
                json.dumps({"error": f"{self._status_key} takes no payload and no parameters"})
            )
            return
        self.queries["answered"] += 1
        status = self._status()
        refused = self.refusals()["refused"]
        now = dataclasses.replace(
            status,
            stamp_ns=time.time_ns(),
            uptime_s=time.monotonic() - self._started_mono,
            counters={**status.counters, **{f"zenoh_refused_{k}": v for k, v in refused.items()}},
        )
        query.reply(self._status_key, now.encode())

    def refusals(self) -> dict:
        """Zenoh's own refusals in this process (:mod:`valter.bus.refusal_tap`): the
        sessions its authentication turned away and the messages its access control
        dropped, by reason (``refused``) and by who and key (``detail``), and ``where``
        they were counted; after :meth:`close`, ``routers`` holds what the Zenoh routers
        in reach (``valter router``) refused, one entry per router, when any answered."""
        tap = refusal_tap.current()
        if tap is None:
            out = {"refused": {}, "detail": {}, "where": "not counted: " + NOT_TAPPED}
        else:
            out = tap.summary()
        if self._routers:
            out["routers"] = self._routers
        return out

    def close(self) -> None:
        # the routers' counts while their links are up (nothing answers without a router),
        # then this process's final counts
        self._routers = query_json(self._session, refusal_tap.ROUTER_KEY, ROUTER_QUERY_S)
        if (tap := refusal_tap.current()) is not None:
            tap.close()
        for subscriber in (*self._wakers, *self._subscribers, *self._rings):
            subscriber.undeclare()
        self._watcher.undeclare()
        self._queryable.undeclare()
        self._publisher.undeclare()


def _message(sample) -> SensorMessage:
    """A Zenoh sample as the intake takes it (a payload over the limit not copied), with
    the receive times of now: a stamp taken once before a poll's loop is older than a
    sample that came during it, and a vCPU taken away for 6.4 ms there made the sample
    of one lockstep cycle look that far ahead of the receiver, refused as ``future``."""
    mono_ns, wall_ns = time.monotonic_ns(), time.time_ns()
    payload = sample.payload
    size = len(payload)
    data = payload.to_bytes() if size <= MAX_PAYLOAD_BYTES else b""
    att = sample.attachment
    attachment = att.to_bytes() if att is not None else None
    return SensorMessage(str(sample.key_expr), data, mono_ns, wall_ns, None, None, attachment, size)

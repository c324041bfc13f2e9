"""Sensor-data safety: which samples may drive a correction, and what to do without them.

:class:`SampleGate` checks each received sample (on the loop, when it arrives) and keeps
the latest valid one per source. Rejected and counted per source and reason
(:class:`gateway.throttle.RejectionLog`: at most one WARNING per source and reason every
10 s, with the count): ``oversized`` (more than :data:`MAX_SAMPLE_BYTES`, dropped before
any parsing), ``malformed`` (not the schema: bad JSON, nested too deep, missing or extra
fields, wrong types), ``nan`` / ``infinite`` (a non-finite number, which the schema
refuses too), ``unknown_source`` (a key not in ``sources``), ``out_of_range`` (standoff or
tilt outside the configured plausible range), ``no_echo`` (the probe saw no surface),
``future`` (its ``mono_ns`` more than :data:`FUTURE_TOLERANCE_NS` ahead of the receiver's
clock when it arrived or when it is used: such a sample would look fresh for ever and
hide the sensor's death from the watchdog), and the authenticity check's reasons
(``unsigned``, ``bad_signature``, ...; :mod:`gateway.intake`, with a key store). When a
sample is used it must be younger than ``max_age_ms`` (wall clock: its ``mono_ns``
against the request's arrival, CLOCK_MONOTONIC being shared by the host's processes;
lockstep: the cycles between its ``cycle`` tag and the request, times the period), else
``stale``.

:class:`DataWatchdog` turns the absence of valid data into actions, after KUKA RSI and
ABB EGM: hold at once (no further correction), end ALTER once nothing valid was used
for ``hold_limit_ms``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gateway.correction import Measurement
from gateway.throttle import RejectionLog
from valter.bus.codec import SchemaError, decode
from valter.bus.keys import parse_sensor_key
from valter.bus.payloads import UltrasoundEcho, UltrasoundSample
from valter.bus.session import BusMessage

REASONS = (
    "oversized",
    "malformed",
    "nan",
    "infinite",
    "unknown_source",
    "out_of_range",
    "no_echo",
    "stale",
    "future",
)

#: a sample payload larger than this (bytes) is dropped unparsed (an ultrasound sample is
#: about 350 bytes)
MAX_SAMPLE_BYTES = 4096
#: how far a sample's ``mono_ns`` may be ahead of the receiver's CLOCK_MONOTONIC (ns):
#: a measurement is taken before it is sent, so only clock granularity is tolerated
FUTURE_TOLERANCE_NS = 5_000_000

#: sample keys whose parse :class:`SampleGate` keeps (a bound against key floods)
KEYS_REMEMBERED = 1024


def _non_finite(value: object) -> str | None:
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "infinite"
    if isinstance(value, list | tuple):
        for v in value:
            found = _non_finite(v)
            if found:
                return found
    return None


@dataclass
class SampleGate:
    """Validate samples; keep the latest valid one per source and, for lockstep, by cycle."""

    robot: str
    sources: tuple[str, ...]
    min_standoff_mm: float
    max_standoff_mm: float
    max_tilt_deg: float
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))
    accepted: int = 0
    latest: Measurement | None = None
    _by_cycle: dict[int, Measurement] = field(default_factory=dict)
    #: lockstep: cycles whose sample came from the source and was refused (the reason)
    _refused_by_cycle: dict[int, str] = field(default_factory=dict)
    log: RejectionLog = field(default_factory=RejectionLog)
    _keys: dict[str, tuple[str, bool]] = field(default_factory=dict)
    last_reason: str = ""

    @classmethod
    def from_config(cls, config) -> SampleGate:
        """The gate of a :class:`gateway.config.GatewayConfig`."""
        return cls(
            config.robot,
            config.sources,
            config.min_standoff_mm,
            config.max_standoff_mm,
            config.max_tilt_deg,
        )

    def verdict(self, m: Measurement | None) -> str:
        """``accepted``, or the reason of the rejection :meth:`offer` just made."""
        return "accepted" if m is not None else self.last_reason

    def reject(self, source: str, reason: str, detail: str) -> None:
        """Count a rejection under ``reason`` (a new reason, e.g. the authenticity
        check's, is added); logged rate-limited per source and reason."""
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.last_reason = reason
        self.log.reject(source, reason, detail)

    def offer(self, message: BusMessage) -> Measurement | None:
        """Check one received sample; the measurement when valid, else None (counted)."""
        source, known = self.classify(message.key)
        if not known:
            self.reject(source, "unknown_source", f"key {message.key!r} not in {self.sources}")
            return None
        if len(message.data) > MAX_SAMPLE_BYTES:
            size = len(message.data)
            self.reject(source, "oversized", f"{size} bytes; allowed {MAX_SAMPLE_BYTES}")
            return None
        sample = message.payload
        error = message.error
        if sample is None and error is None:
            try:
                sample = decode(message.data)
            except SchemaError as exc:
                error = exc
            except RecursionError:
                self.reject(source, "malformed", "JSON nested too deep")
                return None
        if error is not None:
            reason = _non_finite(error.value) or "malformed"
            self.reject(source, reason, str(error))
            return None
        if not isinstance(sample, UltrasoundEcho | UltrasoundSample):
            schema = getattr(sample, "SCHEMA", type(sample).__name__)
            allowed = f"{UltrasoundEcho.SCHEMA} or {UltrasoundSample.SCHEMA}"
            self.reject(source, "malformed", f"schema {schema}; allowed {allowed}")
            return None
        if sample.robot != self.robot or f"ultrasound/{sample.id}" != source:
            self.reject(
                source, "unknown_source",
                f"payload names robot {sample.robot!r}, id {sample.id!r} on key "
                f"{message.key!r}; allowed: robot {self.robot!r}, kind 'ultrasound', the id "
                "of its key",
            )  # fmt: skip
            return None
        if not sample.echo:
            return self._refuse(source, sample, "no_echo", "no surface echo")
        assert sample.standoff_mm is not None
        tilt = getattr(sample, "tilt_deg", None)  # measured only by a slope-measuring probe
        if not self.min_standoff_mm <= sample.standoff_mm <= self.max_standoff_mm:
            return self._refuse(
                source, sample, "out_of_range",
                f"standoff {sample.standoff_mm} mm; allowed [{self.min_standoff_mm}, "
                f"{self.max_standoff_mm}]",
            )  # fmt: skip
        if tilt is not None and max(abs(t) for t in tilt) > self.max_tilt_deg:
            detail = f"tilt {tilt} deg; allowed +-{self.max_tilt_deg}"
            return self._refuse(source, sample, "out_of_range", detail)
        ahead_ns = sample.mono_ns - message.received_mono_ns
        if ahead_ns > FUTURE_TOLERANCE_NS:
            self.reject(source, "future", f"mono_ns {ahead_ns / 1e6:.1f} ms ahead of the receiver")
            return None
        m = measurement_of(message.key, sample)
        self.accepted += 1
        if self.latest is None or m.mono_ns >= self.latest.mono_ns:
            self.latest = m
        if m.cycle is not None:
            self._by_cycle[m.cycle & 0xFFFF] = m
            if len(self._by_cycle) > 256:
                del self._by_cycle[next(iter(self._by_cycle))]
        return m

    def source_of(self, key: str) -> str:
        """The source name (``kind/id``) of a sample key (the key itself if it is not one)."""
        return self.classify(key)[0]

    def classify(self, key: str) -> tuple[str, bool]:
        """The source name (``kind/id``) of a sample key and whether it may drive the
        correction; remembered for up to :data:`KEYS_REMEMBERED` keys (parsing costs more
        than the rest of the check)."""
        found = self._keys.get(key)
        if found is None:
            parsed = parse_sensor_key(key)
            source = f"{parsed.kind}/{parsed.sensor_id}" if parsed else key
            known = (
                parsed is not None
                and not parsed.health
                and parsed.robot == self.robot
                and source in self.sources
            )
            found = (source, known)
            if len(self._keys) < KEYS_REMEMBERED:
                self._keys[key] = found
        return found

    def for_cycle(self, cycle: int) -> Measurement | None:
        """The valid sample tagged with request ``cycle`` (modulo 65536), if it arrived."""
        return self._by_cycle.get(cycle & 0xFFFF)

    def refused_for(self, cycle: int) -> str | None:
        """Why the source's sample tagged with ``cycle`` was refused (``no_echo``,
        ``out_of_range``), if one came and was: in lockstep there is then nothing to wait
        for, the probe has spoken for that cycle."""
        return self._refused_by_cycle.get(cycle & 0xFFFF)

    def _refuse(
        self, source: str, sample: UltrasoundEcho | UltrasoundSample, reason: str, detail: str
    ) -> None:
        """:meth:`reject` a well-formed sample the probe sent for its cycle, remembering
        the cycle's refusal (:meth:`refused_for`); None, the sample's verdict."""
        self.reject(source, reason, detail)
        if sample.cycle is not None:
            self._refused_by_cycle[sample.cycle & 0xFFFF] = reason
            if len(self._refused_by_cycle) > 256:
                del self._refused_by_cycle[next(iter(self._refused_by_cycle))]

    def fresh(self, m: Measurement | None, *, now_ns: int, max_age_ns: int) -> Measurement | None:
        """``m`` if it is younger than ``max_age_ns`` at ``now_ns`` (monotonic) and not
        from the future, else None (counted as stale or future)."""
        if m is None:
            return None
        age_ns = now_ns - m.mono_ns
        if age_ns > max_age_ns:
            self.reject(self.source_of(m.key), "stale", f"{age_ns / 1e6:.1f} ms old")
            return None
        if age_ns < -FUTURE_TOLERANCE_NS:
            self.reject(
                self.source_of(m.key),
                "future",
                f"mono_ns {-age_ns / 1e6:.1f} ms ahead of the receiver",
            )
            if self.latest is m:
                self.latest = None
            return None
        return m


@dataclass
class DataWatchdog:
    """Hold while no valid data is used; ask to end ALTER after ``hold_limit_s`` of it.

    Times in seconds of the session's clock (wall, or cycles times the period in lockstep).
    """

    hold_limit_s: float
    last_valid_s: float | None = None

    def begin(self, now_s: float) -> None:
        """ALTER started: the hold limit counts from here."""
        self.last_valid_s = now_s

    def update(self, now_s: float, valid: bool) -> bool:
        """Record one cycle; True when the hold has lasted past the limit."""
        if valid:
            self.last_valid_s = now_s
            return False
        if self.last_valid_s is None:
            self.last_valid_s = now_s
        return now_s - self.last_valid_s > self.hold_limit_s


def measurement_of(key: str, sample: UltrasoundEcho | UltrasoundSample) -> Measurement:
    """The :class:`Measurement` a valid ``sample`` received on ``key`` gives (the gate and
    the replay both build it here); the tilt only from a probe that measures it."""
    assert sample.standoff_mm is not None
    tilt = getattr(sample, "tilt_deg", None)
    return Measurement(
        key,
        sample.seq,
        sample.cycle,
        sample.standoff_mm,
        None if tilt is None else (tilt[0], tilt[1]),
        sample.mono_ns,
        sample.amplitude,
    )

"""Deterministic fault injection on the serial line and in the controller's schedule.

Line faults act on the DDCMP frames the emulator writes (emulator -> host), one random
draw per fault kind and frame from ``random.Random(seed)``, in the order the frames are
written, so a seed gives the same faults on the same traffic:

- drop: the frame never reaches the line;
- corrupt: one bit of one byte of the frame is flipped (the host sees a CRC or format
  error and NAKs it, protocols/val2-alter.md section 2.3);
- duplicate: the frame is written twice (the host discards the copy as a duplicate);
- delay: the frame, and everything written after it, is held ``delay_s`` longer (a serial
  line is first in, first out).

Schedule faults happen at the start of a given cycle: mute (for N cycle periods the
controller sends nothing and discards every received byte), E-stop, and closing and
reopening the serial port.

Rule-breaking faults (:class:`RuleFaults`) make the emulator break one rule of
protocols/val2-alter.md on purpose, so that ``valter conformance --role controller`` can
be shown to catch it (protocols/conformance.md): a wrong cycle number in one
CYCLE_REQUEST (CYC-1), no separate ACK ever (LNK-15, LNK-11), the first request of each
session held back (TIM-6, SES-12), every ALTER_START in the 17-byte form of version 1 (a
val2-alter/1 controller, for a host's VER-3). They rewrite the frames as they are written,
so the controller's own state is untouched.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from valter.protocol.ddcmp import ENQ, SOH, ControlType, DataFrame
from valter.protocol.messages import MsgType
from valter.schema import Float, Record, spec

CONTROL_LENGTH = 8
HEADER_LENGTH = 8
CRC_LENGTH = 2


def split_frames(data: bytes) -> list[bytes]:
    """Cut a stream of well-formed DDCMP frames (as a :class:`Link` writes it) into frames."""
    frames = []
    i, n = 0, len(data)
    while i < n:
        if data[i] == SOH and i + HEADER_LENGTH <= n:
            count = data[i + 1] | (data[i + 2] & 0x3F) << 8
            length = HEADER_LENGTH + count + CRC_LENGTH
        elif data[i] == ENQ:
            length = CONTROL_LENGTH
        else:  # not a frame start: keep the rest as one piece
            length = n - i
        frames.append(data[i : i + length])
        i += length
    return frames


_RATE = Float(0.0, 1.0)


@dataclass(frozen=True)
class LineFaultRates(Record):
    """Probabilities (0..1) per written frame, and the delay of a delayed frame (s)."""

    SCHEMA = "line fault rates"

    drop: float = spec(_RATE, "probability that a written frame is dropped", default=0.0)
    corrupt: float = spec(_RATE, "probability that a written frame is corrupted", default=0.0)
    duplicate: float = spec(_RATE, "probability that a written frame is duplicated", default=0.0)
    delay: float = spec(_RATE, "probability that a written frame is delayed", default=0.0)
    delay_s: float = spec(Float(0.0, 60.0, "s"), "how long a delayed frame is held", default=0.05)

    @property
    def any(self) -> bool:
        return bool(self.drop or self.corrupt or self.duplicate or self.delay)


@dataclass(slots=True)
class FaultCounts:
    frames: int = 0
    dropped: int = 0
    corrupted: int = 0
    duplicated: int = 0
    delayed: int = 0
    rules_broken: int = 0


@dataclass(frozen=True, slots=True)
class RuleFaults:
    """Rule-breaking faults (see the module docstring); None or False: off.

    ``wrong_cycle_at``: the n-th CYCLE_REQUEST written (1 = the first of the run) carries
    cycle + 1; ``drop_acks``: no separate ACK frame ever reaches the line;
    ``late_first_request_s``: the first CYCLE_REQUEST of every session, and everything
    after it, is held this long (s); ``version_1``: every ALTER_START loses its version
    byte (offset 17), as a version-1 controller sends it."""

    wrong_cycle_at: int | None = None
    drop_acks: bool = False
    late_first_request_s: float | None = None
    version_1: bool = False

    def __post_init__(self) -> None:
        if self.wrong_cycle_at is not None and self.wrong_cycle_at < 1:
            raise ValueError(f"wrong_cycle_at = {self.wrong_cycle_at}; allowed >= 1")
        if self.late_first_request_s is not None and not self.late_first_request_s > 0:
            raise ValueError(f"late first request {self.late_first_request_s!r} s; must be > 0")

    @property
    def any(self) -> bool:
        return bool(
            self.wrong_cycle_at is not None
            or self.drop_acks
            or self.late_first_request_s
            or self.version_1
        )


class LineFaults:
    """Applies :class:`LineFaultRates` and :class:`RuleFaults` to written bytes; returns
    (release time, bytes)."""

    def __init__(self, rates: LineFaultRates, seed: int, rules: RuleFaults | None = None) -> None:
        self.rates = rates
        self.rules = rules or RuleFaults()
        self.counts = FaultCounts()
        self._rng = random.Random(seed)
        self._hold_until = 0.0
        self._requests = 0
        self._session_started = False

    def _break_rules(self, frame: bytes, now: float) -> bytes | None:
        """``frame`` as the rule faults rewrite it (None: dropped); may hold the line."""
        rules = self.rules
        if frame[0] == ENQ:
            if rules.drop_acks and len(frame) > 1 and frame[1] == ControlType.ACK:
                self.counts.rules_broken += 1
                return None
            return frame
        if frame[0] != SOH or len(frame) < 11:
            return frame
        payload = frame[8:-2]
        if payload[0] == MsgType.ALTER_START:
            self._session_started = True
            if rules.version_1:
                self.counts.rules_broken += 1
                return DataFrame(num=frame[4], resp=frame[3], data=payload[:17]).encode()
        elif payload[0] == MsgType.CYCLE_REQUEST:
            self._requests += 1
            if self._session_started and rules.late_first_request_s:
                self._session_started = False
                self._hold_until = max(self._hold_until, now + rules.late_first_request_s)
                self.counts.rules_broken += 1
            if self._requests == rules.wrong_cycle_at:
                cycle = (int.from_bytes(payload[1:3], "little") + 1) & 0xFFFF
                payload = payload[:1] + cycle.to_bytes(2, "little") + payload[3:]
                self.counts.rules_broken += 1
                return DataFrame(num=frame[4], resp=frame[3], data=payload).encode()
        return frame

    def apply(self, data: bytes, now: float) -> list[tuple[float, bytes]]:
        """The pieces to put on the line for ``data`` written at ``now``."""
        rates, rng, counts = self.rates, self._rng, self.counts
        if self.rules.any:
            pieces = [self._break_rules(f, now) for f in split_frames(data)]
            data = b"".join(p for p in pieces if p is not None)
        release = max(now, self._hold_until)
        if not rates.any:
            return [(release, data)] if data else []
        out: list[tuple[float, bytes]] = []
        for frame in split_frames(data):
            counts.frames += 1
            drop = rng.random() < rates.drop
            corrupt = rng.random() < rates.corrupt
            duplicate = rng.random() < rates.duplicate
            delay = rng.random() < rates.delay
            position = rng.randrange(len(frame))
            bit = rng.randrange(8)
            if drop:
                counts.dropped += 1
                continue
            if corrupt:
                counts.corrupted += 1
                mutable = bytearray(frame)
                mutable[position] ^= 1 << bit
                frame = bytes(mutable)
            if delay:
                counts.delayed += 1
                release = max(release, now + rates.delay_s)
                self._hold_until = release
            out.append((release, frame))
            if duplicate:
                counts.duplicated += 1
                out.append((release, frame))
        return out


@dataclass(frozen=True, slots=True)
class FaultSchedule:
    """Cycle-triggered faults; None where not scheduled. Cycles are controller cycles."""

    mute_at: int | None = None
    mute_cycles: int = 10
    estop_at: int | None = None
    reopen_at: int | None = None

    @property
    def end_of_mute(self) -> int:
        """The first cycle after the mute (only meaningful with ``mute_at``)."""
        return (self.mute_at or 0) + self.mute_cycles

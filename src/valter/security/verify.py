"""Sample authenticity: an HMAC-SHA256 per sample, bound to its publisher's key.

A sensor signs each sample it publishes with its own key from the deployment's key store
(:class:`SampleSigner`) and sends the tag in the Zenoh attachment; the gateway checks it
before it parses the payload (:class:`SampleVerifier`). Zenoh's access control decides
which authenticated session may put on a key; the HMAC makes each sample prove it came
from the holder of that sensor's key, and unchanged, and not earlier than the last one.

Attachment (59 bytes, integers big-endian)::

    b"VS1" | epoch (8) | seq (8) | stamp_ns (8) | tag (32)
    tag = HMAC-SHA256(key, b"valter.sample/1\\0" + key_expr + b"\\0"
                            + epoch + seq + stamp_ns + payload)

``epoch`` is random per signer (one per publisher start), ``seq`` counts from 0 within
it, ``stamp_ns`` is the signer's wall clock (``time.time_ns``). A sample is accepted when
its tag is right, its stamp is at most ``max_age_s`` old and at most ``max_future_s``
ahead of the verifier's wall clock, and its ``seq`` was not accepted before in its epoch
on that key: so a recorded sample replayed later is refused (``expired``), and so is one
replayed at once (``replayed``). Seen sequence numbers are kept in a sliding window of
:data:`REPLAY_WINDOW` below the highest (the anti-replay window of RFC 4303, 3.4.3), so
samples may be verified out of order (a consumer that checks the newest first) and a
sample older than the window is refused as ``replayed``. Heartbeats (``<key>/health``)
are signed with their sensor's key.
"""

from __future__ import annotations

import hmac
import secrets
import struct
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

from valter.security.keystore import KeystoreError, load_sample_keys

MAGIC = b"VS1"
DOMAIN = b"valter.sample/1\0"
_HEADER = struct.Struct(">3sQQQ")
ATTACHMENT_BYTES = _HEADER.size + 32
#: verdict reasons, in the order the checks run
REASONS = ("unsigned", "unknown_signer", "bad_signature", "expired", "future", "replayed")
#: default acceptance window of the stamp against the verifier's wall clock (s)
MAX_AGE_S = 2.0
MAX_FUTURE_S = 0.5
#: epochs remembered per key (publisher restarts within the age window)
EPOCHS_REMEMBERED = 8
#: sequence numbers below the highest accepted one that are still told apart
REPLAY_WINDOW = 8192
_HEALTH = "/health"


@dataclass(frozen=True, slots=True)
class Verdict:
    """``ok`` and, when not, the ``reason`` (one of :data:`REASONS`) and a ``detail``."""

    ok: bool
    reason: str = ""
    detail: str = ""


ACCEPTED = Verdict(True)


def _tag(key: bytes, key_expr: str, header: bytes, payload: bytes) -> bytes:
    return hmac.digest(key, DOMAIN + key_expr.encode() + b"\0" + header[3:] + payload, "sha256")


class SampleSigner:
    """Signs the samples of one sensor published on ``key_expr`` with ``key``."""

    def __init__(self, key_expr: str, key: bytes, *, epoch: int | None = None) -> None:
        self.key_expr, self._key = key_expr, key
        self.epoch = secrets.randbits(64) if epoch is None else epoch
        self.seq = 0

    @classmethod
    def from_keystore(cls, path: str | Path, key_expr: str) -> SampleSigner:
        """The signer of ``key_expr`` with its key from a ``sample-keys.json`` (or a role
        folder holding one); :class:`KeystoreError` if it has no key for ``key_expr``."""
        keys = load_sample_keys(path)
        if key_expr not in keys:
            raise KeystoreError(f"sample keys {path}: no key for {key_expr}; has {sorted(keys)}")
        return cls(key_expr, keys[key_expr])

    def attachment(self, payload: bytes, stamp_ns: int, key_expr: str | None = None) -> bytes:
        """The attachment of the next sample ``payload`` signed at ``stamp_ns`` (wall clock,
        ns); ``key_expr`` may be the heartbeat key ``<key_expr>/health``."""
        key_expr = key_expr or self.key_expr
        if key_expr not in (self.key_expr, self.key_expr + _HEALTH):
            raise ValueError(f"key {key_expr!r}; allowed: {self.key_expr} and its /health")
        header = _HEADER.pack(MAGIC, self.epoch, self.seq, stamp_ns)
        self.seq += 1
        return header + _tag(self._key, key_expr, header, payload)


_WINDOW_MASK = (1 << REPLAY_WINDOW) - 1


@dataclass
class _Replay:
    """Per recent epoch of one key: the highest accepted seq and a bit mask of the
    accepted ones below it (bit i: seq ``highest - i``)."""

    epochs: OrderedDict[int, tuple[int, int]] = field(default_factory=OrderedDict)

    def fresh(self, epoch: int, seq: int) -> bool:
        state = self.epochs.get(epoch)
        if state is None:
            return True
        highest, seen = state
        if seq > highest:
            return True
        behind = highest - seq
        return behind < REPLAY_WINDOW and not (seen >> behind) & 1

    def accept(self, epoch: int, seq: int) -> None:
        state = self.epochs.get(epoch)
        if state is None:
            self.epochs[epoch] = (seq, 1)
        else:
            highest, seen = state
            if seq > highest:
                # a jump past the window forgets it: shifting by a signer-chosen 64-bit
                # jump would first build an integer that many bits long
                jump = seq - highest
                seen = 1 if jump >= REPLAY_WINDOW else ((seen << jump) | 1) & _WINDOW_MASK
                highest = seq
            else:
                seen |= 1 << (highest - seq)
            self.epochs[epoch] = (highest, seen)
        self.epochs.move_to_end(epoch)
        while len(self.epochs) > EPOCHS_REMEMBERED:
            self.epochs.popitem(last=False)


class SampleVerifier:
    """Checks the attachment of each received sample against the deployment's keys.

    ``keys`` maps a sensor's sample key to its HMAC key. :meth:`verify` never raises; it
    counts each refusal in :attr:`rejected` by reason. Not thread-safe: call it from the
    one thread that consumes the samples (in any order within :data:`REPLAY_WINDOW`).
    """

    def __init__(
        self,
        keys: dict[str, bytes],
        *,
        max_age_s: float = MAX_AGE_S,
        max_future_s: float = MAX_FUTURE_S,
    ) -> None:
        if not keys:
            raise KeystoreError("no sample keys")
        for name, value in (("max_age_s", max_age_s), ("max_future_s", max_future_s)):
            if not 0.0 < value <= 3600.0:
                raise ValueError(f"{name} {value!r}; allowed: 0 < s <= 3600")
        self._keys = dict(keys)
        self._max_age_ns, self._max_future_ns = int(max_age_s * 1e9), int(max_future_s * 1e9)
        self._replay: dict[str, _Replay] = {}
        self.rejected: dict[str, int] = dict.fromkeys(REASONS, 0)
        self.accepted = 0

    @classmethod
    def from_keystore(cls, path: str | Path, **window: float) -> SampleVerifier:
        """A verifier with the keys of a key store folder (its gateway's), a role folder
        or a ``sample-keys.json``; ``window``: ``max_age_s``, ``max_future_s``."""
        return cls(load_sample_keys(path), **window)

    @property
    def key_exprs(self) -> tuple[str, ...]:
        """The sample keys this verifier has a key for."""
        return tuple(self._keys)

    def verify(
        self, key_expr: str, payload: bytes, attachment: bytes | None, now_ns: int
    ) -> Verdict:
        """Check one sample received on ``key_expr`` at ``now_ns`` (wall clock,
        ``time.time_ns``); the replay state advances only when it is accepted."""
        if attachment is None or len(attachment) != ATTACHMENT_BYTES:
            return self._refuse("unsigned", "no valter signature in the attachment")
        magic, epoch, seq, stamp_ns = _HEADER.unpack_from(attachment)
        if magic != MAGIC:
            return self._refuse("unsigned", "attachment is not a valter signature")
        sensor = key_expr[: -len(_HEALTH)] if key_expr.endswith(_HEALTH) else key_expr
        key = self._keys.get(sensor)
        if key is None:
            return self._refuse("unknown_signer", f"no key for {sensor!r}")
        expected = _tag(key, key_expr, attachment[: _HEADER.size], payload)
        if not hmac.compare_digest(expected, attachment[_HEADER.size :]):
            return self._refuse("bad_signature", f"tag does not match the key of {sensor!r}")
        age_ns = now_ns - stamp_ns
        if age_ns > self._max_age_ns:
            return self._refuse("expired", f"signed {age_ns / 1e9:.3f} s ago")
        if -age_ns > self._max_future_ns:
            return self._refuse("future", f"signed {-age_ns / 1e9:.3f} s ahead")
        replay = self._replay.setdefault(key_expr, _Replay())
        if not replay.fresh(epoch, seq):
            return self._refuse("replayed", f"seq {seq} of epoch {epoch:016x} already seen")
        replay.accept(epoch, seq)
        self.accepted += 1
        return ACCEPTED

    def _refuse(self, reason: str, detail: str) -> Verdict:
        self.rejected[reason] += 1
        return Verdict(False, reason, detail)

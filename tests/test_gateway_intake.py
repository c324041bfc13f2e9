"""The sample intake (gateway/intake.py): the one check every sample passes, cheapest
first: size, authenticity (with a key store), then the gate."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass

from gateway.config import build_config
from gateway.intake import SampleIntake
from gateway.safety import FUTURE_TOLERANCE_NS, MAX_SAMPLE_BYTES, SampleGate
from gateway.telemetry import SensorMessage
from valter.bus import sensor_key
from valter.bus.payloads import UltrasoundSample

KEY = sensor_key("puma", "ultrasound", "ultrasound0")


def _sample(seq: int, mono_ns: int | None = None) -> bytes:
    return UltrasoundSample(
        robot="puma", id="ultrasound0", seq=seq, stamp_ns=time.time_ns(),
        mono_ns=time.monotonic_ns() if mono_ns is None else mono_ns, cycle=None, echo=True,
        standoff_mm=21.0, tof_us=28.0, amplitude=1.0, tilt_deg=(0.0, 0.0), incidence_deg=0.0,
        sound_speed_m_s=1480.0,
    ).encode()  # fmt: skip


def _message(data: bytes, attachment: bytes | None = None, size: int | None = None):
    now = time.monotonic_ns()
    size = len(data) if size is None else size
    return SensorMessage(KEY, data, now, time.time_ns(), None, None, attachment, size)


@dataclass
class Verdict:
    ok: bool
    reason: str = ""


class TagVerifier:
    """Accepts a sample whose attachment is b"ok"; the reasons are the verifier's."""

    def __init__(self) -> None:
        self.seen: list[bytes] = []

    def verify(self, key_expr, payload, attachment, now_ns) -> Verdict:
        self.seen.append(payload)
        if attachment is None:
            return Verdict(False, "unsigned")
        return Verdict(attachment == b"ok", "" if attachment == b"ok" else "bad_signature")


def _intake(verifier=None) -> SampleIntake:
    return SampleIntake(SampleGate.from_config(build_config({})), verifier)


def test_unsigned_and_mis_signed_samples_are_refused_before_parsing_and_counted():
    verifier = TagVerifier()
    intake = _intake(verifier)
    assert intake.check(_message(_sample(1))) is None
    assert intake.check(_message(_sample(2), b"forged")) is None
    assert intake.check(_message(b"{not json", b"forged")) is None  # never parsed
    m = intake.check(_message(_sample(3), b"ok"))
    assert m is not None and m.seq == 3
    gate = intake.gate
    assert gate.rejected["unsigned"] == 1 and gate.rejected["bad_signature"] == 2
    assert gate.rejected["malformed"] == 0 and gate.accepted == 1
    assert gate.log.by_source()["ultrasound/ultrasound0"] == {"unsigned": 1, "bad_signature": 2}


def test_an_oversized_payload_is_counted_without_reading_it():
    verifier = TagVerifier()
    intake = _intake(verifier)
    assert intake.check(_message(b"", b"ok", size=5 * 2**20)) is None  # data not copied
    assert intake.gate.rejected["oversized"] == 1 and verifier.seen == []
    assert intake.check(_message(b" " * (MAX_SAMPLE_BYTES + 1))) is None
    assert intake.gate.rejected["oversized"] == 2


def test_a_sample_from_the_future_is_refused_and_never_becomes_the_latest():
    intake = _intake()
    good = intake.check(_message(_sample(1)))
    ahead = time.monotonic_ns() + 3600 * 10**9
    assert intake.check(_message(_sample(2, mono_ns=ahead))) is None
    assert intake.gate.rejected["future"] == 1 and intake.gate.latest is good
    slightly = time.monotonic_ns() + FUTURE_TOLERANCE_NS // 2  # clock granularity
    assert intake.check(_message(_sample(3, mono_ns=slightly))) is not None


def test_the_wall_clock_choice_checks_nothing_and_the_drain_checks_and_records_all():
    recorded: list[tuple[int, str]] = []
    intake = _intake()
    intake.record = lambda message, verdict: recorded.append((len(message.data), verdict))
    intake.take([_message(_sample(i)) for i in range(1, 11)] + [_message(b"junk")])
    assert intake.latest_valid(time.monotonic_ns(), max_age_ns=10**9) is None  # none checked yet
    assert intake.gate.accepted == 0
    intake.drain()
    assert intake.gate.accepted == 10 and len(recorded) == 11 and len(intake) == 0
    m = intake.latest_valid(time.monotonic_ns(), max_age_ns=10**9)
    assert m is not None and m.seq == 10
    assert intake.latest_valid(time.monotonic_ns() + 2 * 10**9, max_age_ns=10**9) is None  # stale


def test_a_keystore_that_cannot_be_used_is_a_usage_error(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "gateway.cli", "--port", "/dev/null",
         "--keystore", str(tmp_path / "absent")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 2
    assert "keystore" in run.stderr and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


def test_a_stale_latest_sample_is_counted_under_its_source_name_not_its_key():
    intake = _intake()
    intake.take([_message(_sample(1))])
    intake.drain()
    later = time.monotonic_ns() + 2 * 10**9
    assert intake.latest_valid(later, max_age_ns=10**9) is None
    assert intake.gate.log.by_source() == {"ultrasound/ultrasound0": {"stale": 1}}

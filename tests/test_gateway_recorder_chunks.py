"""gateway/recorder.py: the gateway's chunks are closed only by the loop's chunk check
(``GatewayRecorder.flush_if_due``), never inside a write, so a sample's write in the
check at the quiet window's cut-off cannot take a chunk's close with it."""

from __future__ import annotations

import time

from gateway.config import build_config
from gateway.recorder import CHUNK_BYTES, GatewayRecorder
from gateway.telemetry import SensorMessage
from valter.bus.payloads import UltrasoundSample
from valter.recording import read_recording

KEY = "valter/puma/sensor/ultrasound/ultrasound0"


def sample(seq: int) -> SensorMessage:
    data = UltrasoundSample(
        robot="puma", id="ultrasound0", seq=seq, stamp_ns=time.time_ns(),
        mono_ns=time.monotonic_ns(), cycle=None, echo=True, standoff_mm=20.5, tof_us=27.7,
        amplitude=1.0, tilt_deg=(0.1, -0.1), incidence_deg=0.14, sound_speed_m_s=1480.0,
    ).encode()  # fmt: skip
    return SensorMessage(
        KEY, data, time.monotonic_ns(), time.time_ns(), None, None, None, len(data)
    )


def test_sample_writes_past_a_chunk_and_past_half_a_second_close_nothing(tmp_path) -> None:
    path = tmp_path / "run.mcap"
    config = build_config({"port": "mem", "record": str(path)})
    recorder = GatewayRecorder(str(path), config.to_dict())
    before = path.stat().st_size
    n = 0
    while n * 300 < 2 * CHUNK_BYTES:  # each recorded sample is over 300 bytes
        recorder.write_sample(sample(n), "accepted")
        n += 1
    time.sleep(0.55)  # older than the flush interval (0.5 s)
    recorder.write_sample(sample(n), "accepted")
    assert path.stat().st_size == before
    assert recorder.flush_if_due()
    assert path.stat().st_size > before + CHUNK_BYTES // 8  # compressed, but there
    recorder.close()
    seqs = [m.data["payload"]["seq"] for m in read_recording(path).messages if m.topic == "/sensor"]
    assert seqs == list(range(n + 1))

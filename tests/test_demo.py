"""``valter demo`` end to end: three real processes, a real pty and Zenoh on loopback."""

from __future__ import annotations

import json

KEYS = {
    "cycles",
    "misses",
    "latency_p50_ms",
    "latency_p99_ms",
    "standoff_rms_mm_with_alter",
    "standoff_max_mm_with_alter",
    "standoff_rms_mm_without_alter",
    "standoff_max_mm_without_alter",
}


def test_demo_writes_summary_plots_program_and_recordings(demo_run) -> None:
    out = demo_run
    rc = int((out.parent / "demo.rc").read_text())
    assert rc == 0, (out.parent / "demo.stderr").read_text()[-3000:]
    assert "standoff error RMS with ALTER" in (out.parent / "demo.stdout").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary.keys() >= KEYS
    assert summary["cycles"] > 100 and summary["misses"] == 0
    # the ALTER corrections remove most of the 3 mm misplacement the uncorrected scan follows
    assert summary["standoff_rms_mm_without_alter"] > 2.0
    assert summary["standoff_rms_mm_with_alter"] < 0.5 * summary["standoff_rms_mm_without_alter"]
    for name in ("rings.v2", "with-alter.mcap", "without-alter.mcap"):
        assert (out / name).stat().st_size > 0, name
    assert list((out / "plots-with-alter").glob("*.png"))

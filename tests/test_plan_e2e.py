"""``valter plan e2e`` end to end, written from docs/planning.md ("End to end with the
real gateway"): a shipped part 5 mm and 3 degrees off its model, scanned in lockstep with
the emulator, the simulated probe and the real gateway; registration brings the true
standoff and incidence within the aims, ALTER on top keeps them there; the C-scan of the
corrected run finds the planted flaws (docs/sensing.md 1.4 and 4)."""

from __future__ import annotations

import json

import numpy as np

from tests.test_register_cli import valter


def test_the_panel_with_neither_registration_only_and_both(panel_e2e) -> None:
    root, result = panel_e2e  # tests/conftest.py: valter plan e2e DIR/parts/panel.stl ...
    out, tmp_path = root / "e2e", root
    assert result.returncode == 0, result.stderr[-3000:]
    table = json.loads((out / "e2e.json").read_text())
    assert "registration" in result.stdout and "both" in result.stdout
    neither, registration, both = table["neither"], table["registration"], table["both"]
    assert min(r["cycles_scored"] for r in (neither, registration, both)) > 100
    assert neither["true_standoff_rms_mm"] > 1.0 and neither["true_incidence_rms_deg"] > 1.0
    for run in (registration, both):  # the aims: 0.1 mm and 0.5 degree RMS
        assert run["true_standoff_rms_mm"] <= 0.1 and run["true_incidence_rms_deg"] <= 0.5
    assert len(table["fit"]["unobservable"]) == 2
    # the panel's planted flaws (panel.flaws.json, docs/sensing.md 1.4), in the real part
    # only: the corrected run's C-scan over the raster finds each, on the real part, over
    # the planted disc (a single pass crosses it: the indication lies on that pass, within
    # the disc's radius of its centre), at its depth (within 0.5 mm), and nothing else
    planted = json.loads((tmp_path / "parts" / "panel.flaws.json").read_text())["flaws"]
    scan = table["cscan"]
    assert (scan["planted"], scan["found"], scan["false"]) == (len(planted), len(planted), 0)
    assert table["flaws_planted"] == planted and len(table["flaws_found"]) == len(planted)
    for row in scan["flaws"]:
        got, want = row["found"], row["planted"]
        gap = np.linalg.norm(np.subtract(got["point_mm"], want["point_mm"]))
        assert gap <= want["diameter_mm"] / 2, row
        assert abs(got["depth_mm"] - want["depth_mm"]) <= 0.5, row
    assert f"{len(planted)} of {len(planted)} planted flaws found" in result.stdout
    assert (out / "cscan" / "cscan_amplitude.png").stat().st_size > 0


def test_bad_input_is_refused(tmp_path) -> None:
    missing = valter("plan", "e2e", str(tmp_path / "none.stl"), "--out", str(tmp_path / "o"))
    assert missing.returncode == 1 and "no such model file" in missing.stderr
    noise = valter("plan", "e2e", "x.stl", "--noise-mm", "-1", "--out", str(tmp_path / "o"))
    assert noise.returncode == 2 and "--noise-mm" in noise.stderr
    for bad in ("0", "-16", "nan", "0.5", "1001"):  # allowed: [1, 1000] mm
        index = valter("plan", "e2e", "x.stl", "--probe-index", bad, "--out", str(tmp_path / "o"))
        assert index.returncode == 2 and "--probe-index" in index.stderr, index.stderr
        assert f"'{bad}'" in index.stderr and "allowed" in index.stderr, index.stderr


def arc_mm(a_deg: float, b_deg: float, radius_mm: float = 40.0) -> float:
    """Distance along the ring between two angles about the rod's axis."""
    return float(np.radians(abs((a_deg - b_deg + 180.0) % 360.0 - 180.0)) * radius_mm)


def test_the_flawed_rod_with_registration_and_its_c_scan(tmp_path) -> None:
    """The demo's rod 5 mm and 3 degrees off: registration and ALTER meet both aims, and
    the C-scan of the corrected run finds every planted flaw where it was planted."""
    out = tmp_path / "rod"
    result = valter("plan", "e2e", "cylinder", "--out", str(out))
    assert result.returncode == 0, result.stderr[-3000:]
    table = json.loads((out / "e2e.json").read_text())
    assert table["neither"]["true_standoff_rms_mm"] > 2.0
    both = table["both"]
    assert both["true_standoff_rms_mm"] <= 0.1 and both["true_incidence_rms_deg"] <= 0.5
    assert any("roll" in d for d in table["fit"]["unobservable"])
    planted, found = table["flaws_planted"], table["flaws_found"]
    assert len(found) == len(planted) == 3
    for flaw in planted:
        height = np.mean(flaw["height_mm"])
        angle = np.mean(flaw["angle_deg"])
        # the bar: the position within 2 mm (along the axis and along the ring of
        # the 40 mm rod), the depth within 0.5 mm
        near = [f for f in found if abs(f["height_mm"] - height) <= 2.0
                and arc_mm(f["angle_deg"], angle) <= 2.0]  # fmt: skip
        assert len(near) == 1, (flaw, found)
        assert abs(near[0]["depth_mm"] - flaw["depth_mm"]) <= 0.5
    assert list((out / "cscan").glob("*.png"))

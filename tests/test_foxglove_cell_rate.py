"""The gateway's recorded cell (docs/foxglove/README.md): ``/tf`` and ``/scene`` at most 50
a second, so every cycle at 28 ms and every 5th (the first of each five) at 4 ms, while
``/plot/standoff`` and ``/plot/latency`` keep one message per cycle."""

from __future__ import annotations

from collections import Counter

import pytest

from valter.foxglove.cell import RecordedCell


def topics_per_cycle(period_us: int, cycles: int) -> list[set[str]]:
    cell = RecordedCell({"standoff_mm": 60.0})
    out = []
    for k in range(cycles):
        messages = cell.cycle(k * period_us * 1000, [0, -90, 90, 0, 0, 0], 60.5, 0.4, 5.0,
                              period_us)  # fmt: skip
        out.append({topic for topic, _ in messages})
    return out


@pytest.mark.parametrize(("period_us", "stride"), [(28_000, 1), (20_000, 1), (16_000, 2),
                                                   (4_000, 5)])  # fmt: skip
def test_tf_and_scene_at_most_50_hz_plots_every_cycle(period_us: int, stride: int) -> None:
    per_cycle = topics_per_cycle(period_us, 20)
    counts = Counter(t for topics in per_cycle for t in topics)
    assert counts["/plot/standoff"] == counts["/plot/latency"] == 20
    with_scene = [k for k, topics in enumerate(per_cycle) if "/tf" in topics]
    assert with_scene == list(range(0, 20, stride))
    assert all(("/scene" in topics) == ("/tf" in topics) for topics in per_cycle)


def test_each_session_starts_with_tf_and_scene() -> None:
    """The first of each n counts from each ALTER session's first cycle (the recorder tells
    the cell at every ALTER_START)."""
    cell = RecordedCell({"standoff_mm": 60.0})
    tf_at = []
    for session in range(2):
        cell.new_session()
        for k in range(7):
            topics = {t for t, _ in cell.cycle(0, [0, -90, 90, 0, 0, 0], 60.5, 0.4, 5.0, 4000)}
            if "/tf" in topics:
                tf_at.append((session, k))
    assert tf_at == [(0, 0), (0, 5), (1, 0), (1, 5)]

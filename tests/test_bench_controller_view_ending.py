"""bench controller_view says why the gateway ended a session before the controller did:
its recording's data_loss and stop events (the 9600 baud ten-minute run ended after
12,556 cycles and the table could not say why)."""

from __future__ import annotations

from pathlib import Path

from bench.bench_controller_view import ending_events
from gateway.config import build_config
from gateway.loop import Gateway


def test_the_gateways_data_loss_is_what_the_bench_reports(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    gw = Gateway(build_config({"port": "mem", "record": str(path)}))
    gw.books.event("miss", "cycle 7: late")  # not a reason to end
    gw.data_lost(12556)
    gw.books.close(gw.summary())
    (why,) = ending_events(path)
    assert why.startswith("data_loss: ") and "cycle 12556" in why, why

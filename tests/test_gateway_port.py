"""gateway.port from docs/gateway.md ("One host per port", "Loss and reopen"), in this
process on a real asyncio loop and real ptys: a raw /dev/pts/N that hangs up ends the run
(its number goes to the next pty), unless the gateway is already stopping (the controller
closing after a clean stop is no failure, and is not announced as a reopen); a link path
is reopened on the pty it moves to."""

from __future__ import annotations

import asyncio
import logging

from gateway.bookkeeping import Bookkeeping
from gateway.config import build_config
from gateway.port import PortKeeper
from gateway.safety import SampleGate
from valter.line import PtyLine
from valter.stall import StallMonitor


class _Run:
    """A PortKeeper on ``port`` and what it told the gateway."""

    def __init__(self, port: str, stopping: bool = False) -> None:
        config = build_config({"port": port, "reopen_initial_s": 0.01, "reopen_max_s": 0.05})
        books = Bookkeeping(config, StallMonitor(), SampleGate.from_config(config), None)
        self.opened = 0
        self.lost: list[str] = []
        self.stops: list[str] = []
        self.stopping = stopping
        self.keeper = PortKeeper(
            config, books, lambda _data, _ns: None, self._opened, self.lost.append,
            lambda: self.stopping, self.stops.append,
        )  # fmt: skip

    def _opened(self) -> None:
        self.opened += 1


async def _until(check, seconds: float = 5.0) -> None:
    for _ in range(int(seconds / 0.01)):
        if check():
            return
        await asyncio.sleep(0.01)
    raise AssertionError("not within the time allowed")


def test_a_raw_pty_hangup_ends_the_run_unless_it_is_stopping(caplog) -> None:
    async def scenario(stopping: bool) -> _Run:
        pty = PtyLine()
        run = _Run(pty.path)
        run.keeper.open(asyncio.get_running_loop())
        await _until(lambda: run.opened == 1)
        run.stopping = stopping
        pty.close()
        await _until(lambda: run.lost)
        await asyncio.sleep(0.2)  # a reopen would have come by now
        run.keeper.cancel()
        run.keeper.close()
        return run

    with caplog.at_level(logging.INFO):
        run = asyncio.run(scenario(stopping=False))
    assert run.opened == 1 and len(run.stops) == 1 and run.keeper.failure == run.stops[0]
    assert "pty number is reused" in run.stops[0] and "--pty-link" in run.stops[0]
    caplog.clear()
    with caplog.at_level(logging.INFO):
        run = asyncio.run(scenario(stopping=True))
    assert run.opened == 1 and not run.stops and run.keeper.failure is None
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING], caplog.text


def test_a_link_path_is_reopened_on_the_pty_it_moves_to(tmp_path) -> None:
    link = tmp_path / "arm.pty"

    async def scenario() -> _Run:
        pty = PtyLine(link)
        run = _Run(str(link))
        run.keeper.open(asyncio.get_running_loop())
        await _until(lambda: run.opened == 1)
        pty.reopen()  # the emulator's --reopen-at: the old pty hangs up, the link moves
        await _until(lambda: run.opened == 2)
        run.stopping = True
        run.keeper.close()
        pty.close()
        return run

    run = asyncio.run(scenario())
    assert len(run.lost) == 1 and not run.stops and run.keeper.failure is None

"""docs/gateway.md, the summary's ``loop_long_slices``: each long item after the replies
carries ``stalled_ms``, the part of it the stall monitor saw stalled, because a thread's CPU
clock can run on while its vCPU is taken away. Here a real stall: an item that holds the GIL
in one C call (a sort) keeps the monitor thread from running; an item that sleeps does not."""

from __future__ import annotations

import asyncio
import random
import time

from gateway.config import build_config
from gateway.loop import Gateway


def test_a_long_item_says_how_much_of_it_was_stalled() -> None:
    gw = Gateway(build_config({"port": "mem"}))
    gw._loop = asyncio.new_event_loop()
    data = [random.random() for _ in range(1_500_000)]
    gw.stall.start()
    gw.stall.resume()
    try:
        time.sleep(0.05)  # the monitor is running

        def holds_the_gil() -> None:
            sorted(data)  # one C call: the monitor cannot wake meanwhile

        def sleeps() -> None:
            time.sleep(0.003)

        gw.slack.add(holds_the_gil, sleeps)
        gw.slack.run_all()
        time.sleep(0.05)  # the stall ends when the monitor next wakes
    finally:
        gw.stall.stop()
        gw._loop.close()
    items = {s["work"]: s for s in gw.summary()["loop_long_slices"]}
    held, slept = items["holds_the_gil"], items["sleeps"]
    assert held["ms"] > 20, held  # long enough to be a stall over the 2.5 ms threshold
    assert 0.5 * held["ms"] <= held["stalled_ms"] <= held["ms"] + 0.01, held
    # the monitor ran through the sleep (a host stall may still land in it, never one as
    # long as the sort's)
    assert slept["stalled_ms"] < held["stalled_ms"] and slept["cpu_ms"] < 1.0, slept

"""A sensor plugin whose ``measure`` never returns, as a driver blocked on its hardware
would: ``python -m tests.stuck_sensor`` (tests/test_sensors_shutdown.py)."""

from __future__ import annotations

import sys
import threading
from typing import ClassVar

from tests.test_sensors_plugin_base import CounterSample
from valter.bus.payloads import Truth
from valter.sensors import Reading, SensorPlugin


class StuckSensor(SensorPlugin):
    kind: ClassVar[str] = "stuck"
    sample_type = CounterSample
    description: ClassVar[str] = "a sensor blocked in its first measurement"
    needs_truth: ClassVar[bool] = False
    default_trigger: ClassVar[str] = "rate"

    def measure(self, truth: Truth | None) -> Reading | None:
        print("measuring", file=sys.stderr, flush=True)
        threading.Event().wait()  # forever
        return None


if __name__ == "__main__":
    sys.exit(StuckSensor.main())

"""The scheduling flag the process tests give the processes whose punctuality is judged."""

from __future__ import annotations

import os
import resource


def realtime(priority: int) -> list[str]:
    """``--realtime-priority`` when this user may set SCHED_FIFO (root, or an rtprio limit):
    on this shared 2-core machine a process on the normal scheduler can wait behind others'
    work for tens of ms, which the device under test would then be judged for."""
    allowed = os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= priority
    return ["--realtime-priority", str(priority)] if allowed else []

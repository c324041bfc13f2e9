"""glibc malloc settings for a long-running process (issue 11, defect 13: the gateway's
memory over an hour).

The gateway's Python heap is flat over a soak (tests/test_memory_bounds.py), but glibc
keeps memory freed by the native threads (Zenoh's Rust threads allocate per message) in
per-thread arenas: in a 24-minute soak its in-use bytes stayed at 22 MB while the free
bytes it kept rose by about 12 MB/h. Two remedies, both no-ops where the C library is not
glibc:

- :func:`limit_arenas` caps the number of malloc arenas (``M_ARENA_MAX``), so threads
  share arenas and free space is reused instead of stranded; it must run before the
  process starts its threads.
- :func:`trim` returns the free memory at the top of the heap and the free pages inside
  every arena to the kernel (``malloc_trim(0)``); :class:`PeriodicTrim` does it at most
  once a period, as an after-reply work item, and keeps its count and its longest run.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time
from functools import cache

#: mallopt's parameter for the arena cap (glibc malloc.h)
M_ARENA_MAX = -8
#: the gateway's arena cap: its loop thread and Zenoh's threads share two arenas
GATEWAY_ARENAS = 2
#: how often the gateway trims (s)
TRIM_PERIOD_S = 60.0


@cache
def _glibc():
    """glibc's handle, or None where malloc is not glibc's (musl, macOS)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.malloc_trim.argtypes = [ctypes.c_size_t]
        libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    except (OSError, AttributeError):
        return None
    return libc


def limit_arenas(arenas: int = GATEWAY_ARENAS) -> bool:
    """Cap glibc's malloc arenas at ``arenas`` (>= 1); True when glibc took the setting."""
    if arenas < 1:
        raise ValueError(f"arenas {arenas}; allowed: >= 1")
    libc = _glibc()
    return bool(libc is not None and libc.mallopt(M_ARENA_MAX, arenas))


def trim() -> bool:
    """Give free heap memory back to the kernel; True when glibc released any."""
    libc = _glibc()
    return bool(libc is not None and libc.malloc_trim(0))


class PeriodicTrim:
    """An after-reply work item (gateway.slack): :func:`trim` when ``period_s`` has passed
    since the last one; ``count`` trims so far, ``longest_ms`` the longest (ms)."""

    __name__ = "malloc_trim"  # the slack's figures name items by it

    def __init__(self, period_s: float = TRIM_PERIOD_S) -> None:
        self.period_s = period_s
        self.count = 0
        self.longest_ms = 0.0
        self._last = time.monotonic()

    def __call__(self) -> bool:
        now = time.monotonic()
        if now - self._last >= self.period_s:
            self._last = now
            trim()
            self.count += 1
            self.longest_ms = max(self.longest_ms, (time.monotonic() - now) * 1e3)
        return False  # one step: nothing left for a later turn

    def summary(self) -> dict[str, float]:
        return {"malloc_trims": self.count, "malloc_trim_longest_ms": round(self.longest_ms, 3)}

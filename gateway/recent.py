"""A set that remembers only its newest entries: the sample identities the gateway has
already handled once (:mod:`gateway.telemetry`'s polls, :mod:`gateway.intake`'s checks
ahead of the backlog), bounded so that no flood of samples grows it."""

from __future__ import annotations

from collections.abc import Hashable


class RecentSet:
    """At most ``capacity`` entries; adding one more forgets the oldest."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity {capacity}; allowed: >= 1")
        self.capacity = capacity
        self._entries: dict[Hashable, None] = {}  # insertion order: oldest first

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, entry: Hashable) -> bool:
        return entry in self._entries

    def add(self, entry: Hashable) -> None:
        """Remember ``entry`` as the newest (an entry already there keeps its age)."""
        entries = self._entries
        entries[entry] = None
        while len(entries) > self.capacity:
            del entries[next(iter(entries))]

    def discard(self, entry: Hashable) -> bool:
        """Forget ``entry``; True if it was there."""
        return self._entries.pop(entry, 0) is None

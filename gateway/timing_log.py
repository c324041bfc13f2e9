"""``--timing-log``: the loop's own times of every reply, one JSON line each.

For attributing the response time the controller sees (valter.response_attribution) the
gateway's side of each cycle is needed on the controller's clock: CLOCK_MONOTONIC, which
all processes of the host share. Each line is ``{"cycle": C, "idle_ns": I, "read_ns": R,
"written_ns": W, "idle_after": NAME}``: ``idle_ns`` when the loop thread last finished one
of its callbacks before the read (a request whose last byte came earlier waited for the
loop), ``idle_after`` which (``read``, ``link_timer``, ``sample_tick`` or the name of a
slack item, gateway.slack), ``read_ns``
when the read of the request's last byte returned, ``written_ns`` when the reply was
handed to the port. The reply path only appends a tuple; the lines are written in the
slack after the replies and at close.
"""

from __future__ import annotations

import json
from pathlib import Path


class TimingLog:
    """Appends to ``path`` (created or truncated when opened)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = self.path.open("w", encoding="utf-8")
        self._pending: list[tuple[int, int, int, int, str]] = []

    def add(self, cycle: int, idle_ns: int, read_ns: int, written_ns: int, after: str) -> None:
        """One reply's times (monotonic ns); cheap: the reply path calls it."""
        self._pending.append((cycle, idle_ns, read_ns, written_ns, after))

    def flush(self) -> None:
        """Write the pending lines (slack work)."""
        if not self._pending:
            return
        rows, self._pending = self._pending, []
        self._file.write(
            "".join(
                json.dumps(
                    {"cycle": c, "idle_ns": i, "read_ns": r, "written_ns": w, "idle_after": a}
                )
                + "\n"
                for c, i, r, w, a in rows
            )
        )
        self._file.flush()

    def close(self) -> None:
        self.flush()
        self._file.close()


def read_timing_log(path: str | Path) -> list[dict[str, int]]:
    """The lines of a timing log, in order (a truncated last line is skipped)."""
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out

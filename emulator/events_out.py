"""What the emulator process writes on stdout: the announcement, the JSON events and the
summary (docs/emulator.md, "Output").

The first line on stdout is one JSON object with the port paths and the pid. With
``--json-events`` one JSON line per notable event follows, and the summary is the last
line; without it the summary goes to stderr. If stdout cannot be written (the reader
closed its end, a full disk, a closed descriptor) the output stops, one line on stderr
says why and :attr:`EventOutput.failed` asks the loop for a clean stop (exit 1).
"""

from __future__ import annotations

import json
import os
import sys
from typing import TYPE_CHECKING, Any

from valter.entry import OutputError, park_stdout

if TYPE_CHECKING:
    from emulator.runner import Emulator


class EventOutput:
    """The stdout of one emulator run; ``json_events`` as the flag."""

    def __init__(self, json_events: bool) -> None:
        self.json_events = json_events
        self.failed = False

    def _write(self, lines: list[dict[str, Any]]) -> None:
        if self.failed or not lines:
            return
        try:
            sys.stdout.write("".join(json.dumps(line) + "\n" for line in lines))
            sys.stdout.flush()
        except OSError as exc:
            self.failed = True
            park_stdout()
            reason = exc.strerror if isinstance(exc, OutputError) else f"stdout: {exc.strerror}"
            print(f"valter-emulator: {reason}; stopping", file=sys.stderr)

    def announce(self, emulator: Emulator) -> None:
        """The first line: where the ports are, the pid and the line's parameters."""
        options = emulator.options
        truth = emulator.truth
        self._write(
            [
                {
                    "serial": emulator.serial.path,
                    "terminal": emulator.terminal.port.path,
                    "pid": os.getpid(),
                    "link": options.pty_link,
                    "baud": options.baud,
                    "clock": options.clock,
                    "reply_lead": emulator.session.reply_lead,
                    "robot": options.robot,
                    "truth_key": truth.key if truth else None,
                }
            ]
        )

    def events(self, events: list[dict[str, Any]]) -> None:
        """Write (with ``--json-events``) and clear the events collected so far."""
        if self.json_events:
            self._write(events)
        events.clear()

    def summary(self, emulator: Emulator) -> None:
        """The last line: counters of the session, the link, the faults and the clock."""
        session = emulator.session
        summary: dict[str, Any] = {
            "event": "summary",
            "cycle": emulator.controller.cycle,
            "clock": emulator.options.clock,
            "session": {n: getattr(session.counters, n) for n in session.counters.__slots__},
            "link": session.link_counters(),
            **emulator.serial.summary(),
            "truth_published": emulator.truth.published if emulator.truth else 0,
            "flushed": emulator.flushed,
        }
        if emulator.clock is None:
            summary["lateness"] = emulator.lateness.summary()
            summary["request_lateness"] = emulator.request_timing.lateness.summary()
        self.events(session.events)
        if self.json_events and not self.failed:
            self._write([summary])
        else:  # also when stdout failed: the counters are not lost
            print(json.dumps(summary), file=sys.stderr)

"""The ``--workpiece`` option of the tools that take a cylinder or a plane as JSON text
(``valter view``, ``valter ros2``): parsed by the shared bounded parser, checked by the
work piece's own rules. (Not in :mod:`valter.argv`: the work piece module reads flaw files
through it.)"""

from __future__ import annotations

import json
from typing import Any

from valter.argv import parse_text
from valter.workpiece import workpiece_from_dict


def workpiece_dict(text: str, flag: str = "--workpiece") -> dict[str, Any]:
    """The ``to_dict()`` of the cylinder or plane whose JSON ``text`` was given to ``flag``
    (:func:`valter.workpiece.workpiece_from_dict`); ValueError ``FLAG: ...`` saying what is
    wrong. (A sensor's ``--workpiece`` also takes ``@FILE`` and mesh parts:
    :func:`valter.sensors.probe_options.load_workpiece`.)"""
    data = parse_text(text, flag, json.loads, "JSON")
    try:
        return workpiece_from_dict(data).to_dict()
    except ValueError as exc:
        raise ValueError(f"{flag}: {exc}") from None

"""The pose a controller reports in the gateway's tests: a via point of the default
circles program (valter.paths), reached in the FLIP configuration."""

from __future__ import annotations

import numpy as np

from valter.kinematics import ArmConfig, Puma560
from valter.paths import Cylinder, circles_program
from valter.protocol import LocationReport

PROGRAM = circles_program(Cylinder())


def program_pose(index: int = 5) -> tuple[LocationReport, np.ndarray]:
    """The LOCATION_REPORT (cycle 0) of the tool at ``PROGRAM.points[index]`` (mm and
    degrees in WORLD, O A T wrapped into [-180, 180]) and its joints (degrees, FLIP)."""
    loc = PROGRAM.points[index]
    q = Puma560(tool=PROGRAM.tool, wrist_limits=False).ik(loc, ArmConfig.parse("FLIP"))
    w = loc.wrapped()
    return LocationReport(0, w.x, w.y, w.z, w.o, w.a, w.t, q), q

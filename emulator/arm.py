"""The arm side of one controller cycle: from a nominal set-point (and the ALTER offset) to
a checked joint set-point, and the servo that follows it.

Steps 4-6 of :mod:`emulator.controller`'s cycle: inverse kinematics in the current
configuration, nearest the current set-point; joint limits and joint speeds checked (a
violation raises, the controller stops the arm: never clipped silently); the servo model
gives the actual joints. Units: joints in degrees, locations in mm and degrees in WORLD.
"""

from __future__ import annotations

from emulator.events import ControllerError
from emulator.motion import Space
from emulator.offset import PathOffset
from emulator.servo import ServoModel
from valter.kinematics import ArmConfig, Location, Puma560
from valter.kinematics.errors import JointLimitError, KinematicsError, SingularityError
from valter.protocol.messages import ErrorCode

Joints = tuple[float, ...]
SINGULARITY_ARG = {"shoulder": 1, "elbow": 2, "wrist": 3}


class Arm:
    """The joint set-point and actual joints (deg) of the arm, cycle ``cycle_s`` s."""

    def __init__(self, robot: Puma560, cycle_s: float, servo: ServoModel, joints: Joints) -> None:
        robot.check_limits(joints)
        self.cycle_s = cycle_s
        self.servo = servo
        self.setpoint: Joints = joints
        self.actual: Joints = joints
        self._gain = servo.gain(cycle_s)
        self._max_step = tuple(r * cycle_s * (1 + 1e-9) for r in servo.rate_limits_deg_s)
        self._limits = tuple((float(lo), float(hi)) for lo, hi in robot.limits_deg)

    def target(
        self,
        robot: Puma560,
        space: Space,
        nominal: Joints,
        config: ArmConfig,
        offset: PathOffset | None,
    ) -> Joints:
        """The joint set-point of ``nominal`` (joints in JOINT space, a location in
        LOCATION space) with ``offset`` applied; raises KinematicsError."""
        altered = offset is not None and offset.active_offset
        if space is Space.JOINT:
            if not altered:
                return nominal
            pose = robot.fk(nominal).rigid()
        else:
            loc = Location(*nominal)
            if not altered:
                return tuple(robot.ik(loc, config, self.setpoint).tolist())
            pose = loc.rigid()
        assert offset is not None
        target = Location.from_rigid(offset.apply(pose))
        return tuple(robot.ik(target, config, self.setpoint).tolist())

    def check(self, q: Joints) -> None:
        """Raise JointLimitError or a too-fast error if ``q`` cannot follow the set-point."""
        prev = self.setpoint
        for i in range(6):
            lo, hi = self._limits[i]
            value = q[i]
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise JointLimitError(i + 1, value, (lo, hi))
            if abs(value - prev[i]) > self._max_step[i]:
                rate = abs(value - prev[i]) / self.cycle_s
                limit = self.servo.rate_limits_deg_s[i]
                raise TooFast(i + 1, rate, limit)

    def command(self, q: Joints) -> None:
        """Make ``q`` the set-point; the servo moves the actual joints one cycle towards it."""
        self.setpoint = q
        if q != self.actual:
            self.actual = self.servo.follow(self.actual, q, self.cycle_s, self._gain)


class TooFast(KinematicsError):
    """A joint's set-point moves faster than its servo rate limit."""

    def __init__(self, joint: int, rate: float, limit: float) -> None:
        self.joint = joint
        super().__init__(
            f"*Joint {joint} too fast*: set-point {rate:.1f} deg/s above its limit {limit:g} deg/s"
        )


def arm_error(exc: KinematicsError) -> ControllerError:
    """The VAL-II style error for a kinematics failure."""
    if isinstance(exc, TooFast):
        return ControllerError(ErrorCode.JOINT_SPEED, str(exc), exc.joint, arg=exc.joint)
    if isinstance(exc, JointLimitError):
        return ControllerError(ErrorCode.JOINT_LIMIT, str(exc), exc.joint, arg=exc.joint)
    if isinstance(exc, SingularityError):
        message = f"*Location too close to singularity*: {exc}"
        return ControllerError(
            ErrorCode.SINGULARITY, message, None, exc.kind, SINGULARITY_ARG[exc.kind]
        )
    # UnreachableError, and any other location without a joint solution
    return ControllerError(ErrorCode.OUT_OF_RANGE, f"*Location out of range*: {exc}")

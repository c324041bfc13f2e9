"""The reply path: from a CYCLE_REQUEST and the sample chosen for it to ALTER_DATA.

:class:`ReplyPath` owns the correction of the ALTER session and the order of its steps,
written once here: the corrector is built at the session's first LOCATION_REPORT
(:meth:`ReplyPath.on_location`: the TOOL transform, the redundancy term and the
linearisation for the first cycle); each request is answered with the linearisation
prepared for it (:meth:`ReplyPath.on_request`, which returns the reply and its
:class:`gateway.records.CycleRecord`); after the reply, in the loop's slack,
:meth:`ReplyPath.prepare_step` computes the redundancy term at the reply's joints and, as
a second item, the linearisation for the next cycle at the joints predicted for it. When
one read holds several requests, each is answered before any preparation, except the one
the next request needs, so the order stays: step k, prepare k + 1, step k + 1.

The joints a reply is computed at and those the next cycle is prepared at are both taken
when the request is answered (:class:`Joints`), so neither depends on when the slack ran
or on how many requests one read held: the same requests give the same replies, which the
lockstep demo and ``--replay`` rely on.

The live loop (:mod:`gateway.loop`) and ``--replay`` (:mod:`gateway.replay`) drive the
same object with the same calls; they differ only in the :class:`Joints` (the controller's
feedback carried forward, :class:`gateway.feedback.JointFeedback`, or the recording's
joints), so the replay cannot drift from the live path.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

from gateway.config import GatewayConfig
from gateway.correction import Corrector, Measurement
from gateway.linearize import tool_from_location
from gateway.records import CycleRecord
from valter.protocol import AlterData, AlterMode, AlterStart, CycleRequest, LocationReport


class Joints(Protocol):
    """Where the joint angles (deg) come from: fed with the session's LOCATION_REPORT and
    each request in reply order; ``at`` a request's cycle (mod 2**16), asked right after
    the request is observed, and ``predict`` the cycle after it, asked after the reply and
    before the next request is observed (so from the same observations)."""

    def reset(self, report: LocationReport) -> None: ...
    def observe(self, request: CycleRequest) -> None: ...
    def at(self, cycle: int) -> list[float]: ...
    def predict(self, cycle: int) -> list[float]: ...


class ReplyPath:
    """The reply path of one gateway, its joints from ``joints``."""

    def __init__(self, config: GatewayConfig, joints: Joints) -> None:
        self.config = config
        self.joints = joints
        self.corrector: Corrector | None = None
        self.start: AlterStart | None = None
        self.deadline_s = 0.0
        #: ALTER sessions started, the number of the current one
        self.session = 0
        #: replies produced in this run (every one the loop wrote)
        self.replies = 0
        #: per reply not yet prepared after (one at most: each request first prepares
        #: after the one before): the next cycle and the reply's joints (the redundancy
        #: term's); the joints predicted for the next cycle (its linearisation's) are
        #: asked when it is prepared, before the next request is observed
        self._unprepared: deque[tuple[int, list[float]]] = deque()
        #: the first of them has its redundancy term (:meth:`prepare_step`)
        self._rolled = False
        self._ahead_ended = 0  # replies computed ahead by the sessions that ended

    def on_start(self, start: AlterStart, deadline_s: float) -> None:
        """ALTER_START: a new session (the host deadline ``deadline_s`` in s from a
        request's last byte); the corrector waits for the LOCATION_REPORT."""
        self.start, self.deadline_s = start, deadline_s
        self.session += 1
        self._drop_corrector()
        self._unprepared.clear()
        self._rolled = False

    def on_end(self) -> None:
        """The session ended: no replies until the next ALTER_START."""
        self.start = None
        self._drop_corrector()
        self._unprepared.clear()
        self._rolled = False

    def on_location(self, report: LocationReport) -> Corrector | None:
        """The session's first LOCATION_REPORT builds its corrector (returned; None when
        there is no session or it already has one)."""
        if self.start is None or self.corrector is not None:
            return None
        self.joints.reset(report)
        corrector = Corrector(self.config, self.start, tool_from_location(report, report.joints))
        corrector.prepare_roll(report.joints)
        first = self.start.first_cycle
        corrector.linearize(self.joints.predict(first), first)
        self.corrector = corrector
        return corrector

    def warm_up(self) -> None:
        """Build and prepare a throw-away corrector at the READY pose, so the imports, the
        kinematic models and the estimator are loaded before the first session: built cold
        on the first LOCATION_REPORT it took 38-72 ms, most of the time between that report
        and the first request at 19200 baud (TIM-6), on the loop thread."""
        from valter.kinematics import Puma560
        from valter.kinematics.dh import READY_JOINTS_DEG

        joints = READY_JOINTS_DEG
        loc = Puma560(wrist_limits=False).fk(joints)
        report = LocationReport(0, loc.x, loc.y, loc.z, loc.o, loc.a, loc.t, joints)
        start = AlterStart(AlterMode.CUMULATIVE | AlterMode.WORLD, first_cycle=1)
        corrector = Corrector(self.config, start, tool_from_location(report, joints))
        corrector.prepare_roll(joints)
        corrector.linearize(joints, 1)

    def on_request(
        self, request: CycleRequest, read_ns: int, m: Measurement | None, extra: tuple[str, ...]
    ) -> tuple[AlterData, CycleRecord] | None:
        """The reply to ``request`` (last byte read at ``read_ns``, monotonic) with sample
        ``m`` (None: hold), and its record (``written_ns``, ``cpu_ns`` for the caller to
        fill); None outside an ALTER session."""
        start, corrector = self.start, self.corrector
        if start is None:
            return None
        self.prepare_next()  # only when an earlier request of this read is not prepared
        self.joints.observe(request)
        joints = self.joints.at(request.cycle)
        following = (request.cycle + 1) & 0xFFFF
        if corrector is None:
            correction = None
            reply = AlterData(request.cycle & 0xFF)
        else:
            correction = corrector.step(joints, m, request.cycle)
            reply = correction.reply
        self._unprepared.append((following, joints))
        self.replies += 1
        record = CycleRecord(
            request, read_ns, 0, 0, m, joints, reply, correction, extra,
            start, self.deadline_s, self.session,
        )  # fmt: skip
        return reply, record

    def propose(self, m: Measurement | None) -> None:
        """Compute the next request's reply ahead with sample ``m``, when the preparation
        for it is done (:meth:`gateway.correction.Corrector.propose`; :meth:`on_request`
        sends it if still valid)."""
        if self.corrector is not None and m is not None and not self._unprepared:
            self.corrector.propose(m)

    def summary(self) -> dict[str, int]:
        """The replies of this run, and of them those sent as :meth:`propose` computed
        them (the summary's ``replies_written``, ``replies_computed_ahead``)."""
        ahead = self._ahead_ended + (self.corrector.ahead_used if self.corrector else 0)
        return {"replies_written": self.replies, "replies_computed_ahead": ahead}

    def _drop_corrector(self) -> None:
        if self.corrector is not None:
            self._ahead_ended += self.corrector.ahead_used
        self.corrector = None

    def prepare_next(self) -> None:
        """The redundancy term and the linearisation for the cycle after each reply not
        yet prepared for, in reply order."""
        while self.prepare_step():
            pass

    def prepare_step(self) -> bool:
        """One half of :meth:`prepare_next` (the redundancy term, or the linearisation
        after it), so the loop's slack can read a request between the two (each is a few
        hundred microseconds, together the longest slack item at 4 ms cycles,
        bench.bench_controller_view); True while more is left. A request answered in
        between first finishes the preparation (:meth:`on_request`), so the order stays
        step k, prepare k + 1, step k + 1."""
        if not self._unprepared:
            return False
        corrector = self.corrector
        following, joints = self._unprepared[0]
        if corrector is None:
            self._unprepared.popleft()
        elif not self._rolled:
            corrector.prepare_roll(joints)
            self._rolled = True
        else:
            self._unprepared.popleft()
            self._rolled = False
            corrector.linearize(self.joints.predict(following), following)
        return bool(self._unprepared)

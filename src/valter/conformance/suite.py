"""What both roles share: the line, the station, the stall monitor, messages in and out,
and recording a check's verdict (a host stall during the exchange makes it ``stalled``)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

from valter.conformance.line import Line, Rx, Tx
from valter.conformance.peer import Delivered, Peer
from valter.conformance.report import CheckResult, Report, Verdict
from valter.conformance.rules import area, checks_of, informational, rule, title
from valter.conformance.stall_queries import StallQueries
from valter.protocol.ddcmp import ControlFrame, ControlType
from valter.protocol.messages import Message, MessageError, decode
from valter.stall import StallMonitor

AREAS = ("link", "session", "timing")
#: the rates a device might be set to by mistake (PHY-2 allows 9600, 19200, 38400)
COMMON_RATES = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200)


@dataclass(frozen=True, slots=True)
class Received:
    """An application message from the device under test, with its line times (s)."""

    message: Message | None  # None: it did not decode (``error`` says why)
    payload: bytes
    num: int
    first: float
    last: float
    error: str = ""
    read: float = 0.0  # when its first byte was read, and the start of its run of stamps
    chain: float = 0.0  # (valter.conformance.line.Rx.read and .chain)


class Suite(StallQueries):
    """Base of the two roles (``areas``: those whose checks run and count); a role writes
    :meth:`_run`, what follows the link's start-up."""

    role = ""
    #: how long the device under test has to start the link (s)
    startup_s = 5.0

    def __init__(
        self,
        line: Line,
        report: Report,
        *,
        areas: tuple[str, ...] = AREAS,
        stall_threshold_s: float = 0.003,
        verbose: bool = False,
    ) -> None:
        self.line = line
        self.report = report
        self.areas = areas
        self.verbose = verbose
        sys.setswitchinterval(0.0005)  # the monitor's GIL waits stay below its threshold
        self.stalls = StallMonitor(threshold_s=stall_threshold_s, period_s=0.0005)
        self.peer = Peer(line)
        self.inbox: list[Received] = []  # every message, in order
        self.controls: list[Rx] = []  # every control frame and framing error, in order
        self.on_message: Callable[[Received], None] | None = None
        self.dups_before_probes = 0  # out-of-sequence messages seen before any probe
        self.not_reached = "the run never reached it"  # the reason of each NOT-RUN check
        self.not_applicable: tuple[str, ...] = ()  # checks left out by design, not NOT-RUN

    # --- the run -------------------------------------------------------------------------

    def run(self) -> None:
        """Start the link and run :meth:`_run` under the stall monitor; however it ends,
        judge the line's rate and list each check not reached as NOT-RUN."""
        with self.stalls:
            try:
                if self.startup(self.startup_s):
                    self._run()
                else:
                    self.not_reached = "the link never started (LNK-3)" + self.rate_hint()
            finally:
                self.check_rate()
                self.fill_not_run(self.not_reached, self.not_applicable)

    def _run(self) -> None:
        raise NotImplementedError

    # --- checks --------------------------------------------------------------------------

    def wants(self, area: str) -> bool:
        return area in self.areas

    def check(
        self,
        name: str,
        area: str,
        ok: bool | None,
        detail: str = "",
        *,
        window: tuple[float, float] | None = None,
        required: bool = True,
        **figures,
    ) -> CheckResult | None:
        """Record check ``name`` (a key of :data:`~valter.conformance.rules.RULES`).
        ``ok`` None: not run. A failure whose ``window`` (monotonic s) overlaps a host
        stall is ``stalled``, not failed."""
        if not self.wants(area):
            return None
        if ok is None:
            verdict = Verdict.NOT_RUN
        elif ok:
            verdict = Verdict.PASS
        elif window is not None and self.stalled(*window):
            verdict = Verdict.STALLED
            detail = f"host stalled during the exchange; {detail}"
        else:
            verdict = Verdict.FAIL
        result = CheckResult(
            name, area, rule(name), title(name), verdict, detail, required, dict(figures)
        )
        if self.verbose:
            print(f"{verdict.value:8} {result.rule:7} {result.title}: {detail}", file=sys.stderr)
        return self.report.add(result)

    def fill_not_run(self, reason: str, skip: tuple[str, ...] = ()) -> None:
        """Record every check of this role the run did not reach as NOT-RUN with ``reason``,
        so that each report lists the same checks (``skip``: those that do not apply to
        this run's options)."""
        done = {r.check for r in self.report.results}
        for name in checks_of(self.role):
            if name not in done and name not in skip:
                required = not informational(name, self.role)
                self.check(name, area(name), None, reason, required=required)

    def check_rate(self) -> None:
        """PHY-2: the device at the suite's rate, judged on what came (:func:`rate_note`);
        informational when it cannot be measured (an unpaced writer: its frames come
        whole; or ``--no-pacing``)."""
        line = self.line
        note = rate_note(self.line)
        baud = line.device_baud()
        if note:
            self.check("line_rate", "link", False, note)
        elif baud is None or not line.byte_s:
            why = "unpaced line" if not line.byte_s else "the device's frames came whole"
            self.check("line_rate", "link", None, f"not measurable: {why}", required=False)
        else:
            self.check(
                "line_rate", "link", True, f"frames arrive at about {baud:.0f} baud ({line.baud})"
            )

    def notes(self) -> list[str]:
        """What may explain the verdicts, for the end of the report: a device on this
        machine (a pty) failing timing checks, whose own lateness on a loaded machine the
        suite cannot see (protocols/conformance.md section 1: give it real-time priority)."""
        out = []
        timing = [r.rule for r in self.report.failures() if r.area == "timing"]
        if timing and str(self.line.path).startswith("/dev/pts/"):
            stalls = self.stalls.summary()
            out.append(
                f"{', '.join(sorted(set(timing)))} failed against a device on this machine (a "
                f"pty): a process on the normal scheduler of a loaded machine starts its cycles "
                f"late, which the suite cannot tell from a slow device (its own stall monitor "
                f"saw {stalls.count} pauses, worst {1e3 * stalls.worst_s:.1f} ms); run the "
                "device with real-time priority too (--realtime-priority of valter-emulator or "
                "valter-gateway) or on a quiet machine"
            )
        return out

    def rate_hint(self) -> str:
        """:func:`rate_note` as a clause to append to a detail ("" when there is none)."""
        note = rate_note(self.line)
        return f"; {note}" if note else ""

    # --- traffic -------------------------------------------------------------------------

    def send(self, message: Message, **kw) -> Tx:
        """Send ``message``; returns its :class:`~valter.conformance.line.Tx`."""
        return self.peer.send(message.encode(), **kw)

    def pump(self, timeout: float) -> list[Received]:
        """Run the line for up to ``timeout`` s (returns early when something arrives)."""
        got: list[Received] = []
        for item in self.peer.poll(timeout):
            if isinstance(item, Delivered):
                try:
                    message, error = decode(item.payload), ""
                except MessageError as exc:
                    message, error = None, str(exc)
                rec = Received(
                    message,
                    item.payload,
                    item.num,
                    item.first,
                    item.last,
                    error,
                    item.read,
                    item.chain,
                )
                self.inbox.append(rec)
                got.append(rec)
                if self.on_message is not None:
                    self.on_message(rec)
            elif isinstance(item.item, ControlFrame) or not hasattr(item.item, "num"):
                self.controls.append(item)
        return got

    def run_for(self, seconds: float) -> None:
        end = self.line.now() + seconds
        while (left := end - self.line.now()) > 0:
            self.pump(left)

    def wait(self, done: Callable[[], bool], timeout: float) -> bool:
        end = self.line.now() + timeout
        while not done():
            left = end - self.line.now()
            if left <= 0:
                return False
            self.pump(left)
        return True

    def controls_since(self, index: int, kind: ControlType) -> list[ControlFrame]:
        return [
            rx.item
            for rx in self.controls[index:]
            if isinstance(rx.item, ControlFrame) and rx.item.type is kind
        ]

    def await_controls(self, index: int, kind: ControlType, timeout: float) -> list[ControlFrame]:
        """:meth:`controls_since`, after waiting up to ``timeout`` s (line time) for one."""
        self.wait(lambda: bool(self.controls_since(index, kind)), timeout)
        return self.controls_since(index, kind)

    def check_rep_answer(self, timeout: float) -> None:
        """A REP naming our last message, nothing lost: the peer must ACK it (RESP = it)."""
        peer = self.peer
        mark = len(self.controls)
        peer.control(ControlFrame(ControlType.REP, num=peer.n))
        acks = self.await_controls(mark, ControlType.ACK, timeout)
        self.check(
            "rep_answer",
            "link",
            bool(acks) and acks[0].resp == peer.n,
            f"answer: {acks[0] if acks else f'no ACK within {timeout:g} s'}",
        )

    # --- link start-up, shared -----------------------------------------------------------

    def startup(self, timeout: float) -> bool:
        """Start the link (we send STRT); check LNK start-up."""
        t0 = self.line.now()
        mark = len(self.controls)
        self.peer.start()
        up = self.wait(lambda: self.peer.running, timeout)
        stack = self.controls_since(mark, ControlType.STACK)
        strt = self.controls_since(mark, ControlType.STRT)
        detail = (
            f"link up after {1e3 * (self.line.now() - t0):.0f} ms"
            if up
            else f"no start-up within {timeout:g} s: {len(strt)} STRT, {len(stack)} STACK seen"
        )
        self.check("startup", "link", up and bool(stack or strt), detail)
        return up


def rate_note(line: Line) -> str:
    """A sentence naming the likely cause when the device's frames on ``line`` arrive at
    another rate than ``--baud`` (measured on frames read in pieces) or when nothing it sent
    framed (what a rate mismatch on a real UART gives); "" when neither."""
    if not line.byte_s:
        return ""
    if line.received_bytes >= 64 and line.frames == 0:
        return (
            f"{line.received_bytes} bytes received but no valid frame ({line.frame_errors} "
            f"framing errors): is the device set to --baud {line.baud} as well (PHY-2)?"
        )
    baud = line.device_baud()
    if baud is None:
        return ""
    near = min(COMMON_RATES, key=lambda r: abs(r - baud) / r)
    if near == line.baud or abs(baud - near) / near > 0.25:
        return ""
    return (
        f"the device's frames arrive at about {baud:.0f} baud ({near}?) but the suite runs "
        f"at {line.baud}: set the same rate on both ends (PHY-2); the timing checks judge "
        "the device at the suite's rate"
    )

"""The timing model of protocols/val2-alter.md section 8 (rules TIM-1..TIM-11), sans-I/O.

RS-232 asynchronous 8N1 carries 10 bits per byte, so a byte takes ``tb = 10 / baud``
seconds. :class:`LineModel` is one direction of the line (TIM-1): frames leave in the order
queued, one byte every ``tb``; both roles use it (the link for its REP timer, LNK-14; the
controller for first_cycle, TIM-6; the arrival of what it reads, TIM-10, is
:mod:`valter.protocol.arrivals`). :func:`budget` gives the per-rate figures (wire times,
reply lead, host deadline, timers, default time-out tolerance);
:mod:`valter.protocol.timing_tables` renders the spec's tables from them. All times are
in seconds unless a name ends in ``_ms``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: the names the package :mod:`valter.protocol` re-exports
__all__ = ["BAUD_RATES", "CYCLE_S", "DEFAULT_BAUD", "Budget", "LineModel", "budget"]

BAUD_RATES = (9600, 19200, 38400)
DEFAULT_BAUD = 19200
BITS_PER_BYTE = 10
CYCLE_S = 0.028
DDCMP_OVERHEAD = 10  # data message: 8 header bytes + 2 CRC bytes around the payload
CONTROL_BYTES = 8  # ACK, NAK, REP, STRT, STACK
CONTROLLER_GUARD_S = 0.001  # g: a reply's last byte must arrive this long before its boundary
#: m: the host deadline D is this much inside the controller's judgement (TIM-4), for the
#: controller's own lag in sending the request and reading the reply
HOST_MARGIN_S = 0.001
MIN_HOST_S = 0.005  # the host deadline D the reply lead must leave at least (TIM-4)
MAX_OCCUPANCY = 0.8  # TIM-5: request and reply each at most 80 % of a cycle
ACK_DELAY_S = 0.020  # TIM-7
REP_ALLOWANCE_S = 0.005  # TIM-8: processing allowance in the REP timer
MIN_TIMEOUT_CYCLES = 3  # TIM-9
MAX_REPLY_LEAD = 4

#: payload bytes of each application message (MSG-2); CYCLE_REQUEST's depends on n
PAYLOAD_BYTES = {
    "ALTER_START": 18,
    "LOCATION_REPORT": 52,
    "ALTER_END": 4,
    "ERROR": 6,
    "ALTER_DATA": 11,
    "LOCATION_QUERY": 1,
}
REPLY_PAYLOAD = PAYLOAD_BYTES["ALTER_DATA"]


def cycle_stride(cycle_s: float, rate_hz: float) -> int:
    """Every how many cycles of ``cycle_s`` (s) work limited to ``rate_hz`` (per second)
    runs: 1 for cycles of 1 / ``rate_hz`` or longer, e.g. 5 at 4 ms cycles and 50 Hz."""
    return max(1, math.ceil(1.0 / (rate_hz * cycle_s) - 1e-9))


def byte_time(baud: int) -> float:
    """Seconds one byte occupies the line at ``baud`` (8N1)."""
    if baud <= 0:
        raise ValueError(f"baud = {baud}; must be > 0")
    return BITS_PER_BYTE / baud


def request_payload(feedback_joints: int) -> int:
    """CYCLE_REQUEST payload bytes with ``feedback_joints`` joint angles (MSG-8)."""
    if not 0 <= feedback_joints <= 6:
        raise ValueError(f"feedback_joints = {feedback_joints}; allowed 0..6")
    return 5 + 2 * feedback_joints


def frame_bytes(message: str, feedback_joints: int = 2) -> int:
    """Bytes on the wire of the DDCMP data message carrying ``message`` (by name), or of a
    control message for ``"control"``."""
    if message == "control":
        return CONTROL_BYTES
    if message == "CYCLE_REQUEST":
        return request_payload(feedback_joints) + DDCMP_OVERHEAD
    return PAYLOAD_BYTES[message] + DDCMP_OVERHEAD


class LineModel:
    """One direction of the line (TIM-1): ``send(n, now)`` queues a frame of ``n`` bytes at
    ``now`` and returns the time its last byte arrives. ``baud`` None is a line without a
    rate (every frame arrives at once), for unpaced links and the link vectors."""

    def __init__(self, baud: int | None) -> None:
        self.tb = 0.0 if baud is None else byte_time(baud)
        self.free_at = -math.inf

    def start(self, now: float) -> float:
        """When a frame queued at ``now`` begins."""
        return max(now, self.free_at)

    def send(self, nbytes: int, now: float) -> float:
        self.free_at = self.start(now) + nbytes * self.tb
        return self.free_at

    def reset(self) -> None:
        self.free_at = -math.inf


def _ceil_ms(seconds: float) -> float:
    return math.ceil(round(seconds * 1e3, 6)) / 1e3


@dataclass(frozen=True, slots=True)
class Budget:
    """The per-cycle line budget at one rate (TIM-2..TIM-9). Times in seconds.

    ``host_deadline_s`` is D (TIM-4): from the last byte of a CYCLE_REQUEST to the first byte
    of its ALTER_DATA, so the reply's last byte reaches the controller at least
    ``CONTROLLER_GUARD_S + HOST_MARGIN_S`` before the boundary at which it is applied
    (D is rounded down to 0.01 ms, the precision of the tables)."""

    baud: int
    cycle_s: float
    feedback_joints: int
    reply_lead: int
    request_bytes: int
    reply_bytes: int
    request_wire_s: float
    reply_wire_s: float
    host_deadline_s: float

    @property
    def byte_s(self) -> float:
        return byte_time(self.baud)

    def wire_s(self, message: str) -> float:
        """Wire time of ``message``'s frame (a name of MSG-2, or ``"control"``)."""
        return frame_bytes(message, self.feedback_joints) * self.byte_s

    @property
    def ack_wait_s(self) -> float:
        """The longest time, in steady state, from a station's receipt of a data message to
        its next data message (TIM-7). The host's is D. The controller receives the reply
        to request k between T_k + W(request) + W(reply) (host answering at once) and
        T_(k+L) - g, and sends its next data message at the next boundary."""
        cyc = self.cycle_s
        earliest = self.request_wire_s + self.reply_wire_s
        latest = self.reply_lead * cyc - CONTROLLER_GUARD_S
        boundary_inside = math.floor(latest / cyc) * cyc > earliest
        controller = cyc if boundary_inside else math.ceil(earliest / cyc) * cyc - earliest
        return max(self.host_deadline_s, controller)

    @property
    def ack_delay_s(self) -> float:
        """TIM-7: 20 ms, or 1 ms more than the steady-state wait if that is longer."""
        return max(ACK_DELAY_S, _ceil_ms(self.ack_wait_s + 0.001))

    @property
    def rep_timeout_s(self) -> float:
        """TIM-8: ack_delay + W(LOCATION_REPORT) + W(ACK) + 5 ms, rounded up to a ms."""
        tb = self.byte_s
        wires = (frame_bytes("LOCATION_REPORT") + CONTROL_BYTES) * tb
        return _ceil_ms(self.ack_delay_s + wires + REP_ALLOWANCE_S)

    @property
    def occupancy_to_host(self) -> float:
        return self.request_wire_s / self.cycle_s

    @property
    def occupancy_to_controller(self) -> float:
        return self.reply_wire_s / self.cycle_s

    @property
    def fits(self) -> bool:
        """TIM-5: request and reply each within 80 % of a cycle."""
        return max(self.occupancy_to_host, self.occupancy_to_controller) <= MAX_OCCUPANCY

    def first_cycle_offset(self, backlog_bytes: int, queue_delay_s: float = 0.0) -> int:
        """TIM-6: cycles after the current boundary until the first request, when the
        controller queues ``backlog_bytes`` at its boundary (ALTER_START + LOCATION_REPORT,
        plus any ALTER_END, ERROR and LOCATION_REPORT before them) behind ``queue_delay_s``
        of bytes still on the line."""
        q = queue_delay_s + backlog_bytes * self.byte_s
        clear = q + self.ack_delay_s + CONTROL_BYTES * self.byte_s
        return max(1, math.ceil(round(clear / self.cycle_s, 9)))

    @property
    def default_timeout_cycles(self) -> int:
        """TIM-9: the smallest tolerance (>= 3) that survives one request corrupted (NAK)
        or lost (REP) on the line, the host answering at its deadline."""
        worst = max(nak_recovery(self).misses, nak_recovery(self, lost=True).misses)
        return max(MIN_TIMEOUT_CYCLES, worst)


def budget(
    baud: int = DEFAULT_BAUD,
    *,
    cycle_s: float = CYCLE_S,
    feedback_joints: int = 2,
    reply_lead: int | None = None,
) -> Budget:
    """The budget at ``baud``; ``reply_lead`` None picks the smallest lead (cycles) that
    leaves the host at least ``MIN_HOST_S`` (TIM-4): D = L * cycle - W(request) - W(reply)
    - g - m, rounded down to 0.01 ms."""
    tb = byte_time(baud)
    req = frame_bytes("CYCLE_REQUEST", feedback_joints)
    rep = frame_bytes("ALTER_DATA")
    wire = (req + rep) * tb
    if reply_lead is None:
        inside = wire + CONTROLLER_GUARD_S + HOST_MARGIN_S + MIN_HOST_S
        reply_lead = max(1, math.ceil(inside / cycle_s))
    if not 1 <= reply_lead <= MAX_REPLY_LEAD:
        raise ValueError(
            f"reply_lead = {reply_lead}; allowed 1..{MAX_REPLY_LEAD} (at {baud} baud with "
            f"{feedback_joints} feedback joints and a {cycle_s * 1e3:g} ms cycle)"
        )
    slack = reply_lead * cycle_s - wire - CONTROLLER_GUARD_S - HOST_MARGIN_S
    deadline = math.floor(round(slack * 1e5, 6)) / 1e5
    return Budget(
        baud, cycle_s, feedback_joints, reply_lead, req, rep, req * tb, rep * tb, deadline
    )


def check_fits(b: Budget) -> None:
    """TIM-5: raise ValueError naming the rate, cycle and joints if the frames do not fit."""
    if not b.fits:
        raise ValueError(
            f"at {b.baud} baud a {b.cycle_s * 1e3:g} ms cycle cannot carry the exchange with "
            f"{b.feedback_joints} feedback joints: request {100 * b.occupancy_to_host:.1f} %, "
            f"reply {100 * b.occupancy_to_controller:.1f} % of the cycle (at most "
            f"{100 * MAX_OCCUPANCY:g} %, rule TIM-5); use a higher rate or fewer joints"
        )


def first_request_cycle(
    line: LineModel, now: float, boundary_s: float, cycle: int, cycle_s: float, ack_delay_s: float
) -> int:
    """TIM-6: the first cycle after ``cycle`` (whose boundary was at ``boundary_s``) whose
    boundary comes once ALTER_START and its LOCATION_REPORT, queued at ``now`` on the
    controller's ``line`` behind whatever it still carries, have reached the host and the
    host's ACK (``ack_delay_s`` later) has cleared the other direction."""
    burst = frame_bytes("ALTER_START") + frame_bytes("LOCATION_REPORT")
    arrived = line.start(now) + burst * line.tb
    clear = arrived + ack_delay_s + CONTROL_BYTES * line.tb
    return cycle + max(1, math.ceil(round((clear - boundary_s) / cycle_s, 9)))


@dataclass(frozen=True, slots=True)
class Recovery:
    """Consecutive misses after one request is corrupted (``nak``) or lost (REP) on the line,
    the host answering ``host_s`` after each request arrives."""

    misses: int
    recovered_s: float  # from the broken request's boundary to the first on-time reply


def nak_recovery(b: Budget, *, host_s: float | None = None, lost: bool = False) -> Recovery:
    """Simulate TIM-9's recovery with the line model: request 0 is corrupted (the host NAKs
    it on arrival) or ``lost`` (the controller's REP timer finds it, the host answers NAK
    reason 3); the controller retransmits every outstanding request (LNK-13); the host
    discards out-of-sequence copies and answers each accepted request ``host_s`` (default D)
    after it arrives. Returns the consecutive misses from boundary L on."""
    host_s = b.host_deadline_s if host_s is None else host_s
    cyc = b.cycle_s
    to_host, to_ctl = LineModel(b.baud), LineModel(b.baud)
    req, ctl = b.request_bytes, CONTROL_BYTES
    for r in range(-b.reply_lead, 0):  # the replies of steady state still on the line
        to_ctl.send(b.reply_bytes, r * cyc + b.request_wire_s + host_s)
    first_end = to_host.send(req, 0.0)
    sent = {0: first_end}  # request -> arrival of its latest copy at the host
    if lost:
        rep_at = first_end + b.rep_timeout_s
        k = 1
        while k * cyc <= rep_at:
            to_host.send(req, k * cyc)  # discarded: out of sequence
            k += 1
        rep_end = to_host.send(ctl, rep_at)
        nak_end = to_ctl.send(ctl, rep_end)
    else:
        nak_end = to_ctl.send(ctl, first_end)
        k = 1
    while k * cyc <= nak_end:
        to_host.send(req, k * cyc)  # first copies, discarded: out of sequence
        k += 1
    for r in range(k):
        sent[r] = to_host.send(req, nak_end)  # retransmitted in order
    misses = 0
    j = 0
    while True:
        if j >= k:
            sent[j] = to_host.send(req, j * cyc)
        reply_end = to_ctl.send(b.reply_bytes, sent[j] + host_s)
        if reply_end <= (j + b.reply_lead) * cyc - CONTROLLER_GUARD_S + 1e-12:
            return Recovery(misses, (j + b.reply_lead) * cyc)
        misses += 1
        j += 1
        if j > 1000:
            return Recovery(misses, math.inf)


@dataclass(frozen=True, slots=True)
class Handover:
    """ALTOFF directly followed by ALTON at boundary c (time 0, TIM-8): the reply to the last
    request of the old session, its acknowledgement queued behind the controller's burst
    (ALTER_END + LOCATION_REPORT, ALTER_START + LOCATION_REPORT), against the host's REP
    timer. Times in seconds from T_c; the host answers at once (its REP timer starts
    earliest)."""

    reply_sent_s: float  # the reply's last byte leaves the host: its REP timer starts
    ack_s: float  # the acknowledgement's last byte reaches the host
    rep_s: float  # the host's REP timer expires
    clear_s: float  # the controller's direction is free again, the ACKs answering it included

    @property
    def rep_fires(self) -> bool:
        return self.rep_s < self.ack_s


def altoff_alton_handover(b: Budget) -> Handover:
    """TIM-8's ALTOFF directly followed by ALTON: with L = 1 the last reply has arrived
    before the burst is queued and ALTER_END carries its acknowledgement; with L >= 2 it is
    still in flight, so the acknowledgement waits behind the whole burst and, where that is
    longer than rep_timeout, the host's REP fires once and the controller answers it with a
    second ACK (LNK-15)."""
    tb = b.byte_s
    burst = sum(
        frame_bytes(m) for m in ("ALTER_END", "LOCATION_REPORT", "ALTER_START", "LOCATION_REPORT")
    )
    sent = -b.cycle_s + b.request_wire_s + b.reply_wire_s
    rep = sent + b.rep_timeout_s
    if sent <= 0.0:  # arrived before the burst was queued: ALTER_END acknowledges it
        ack = frame_bytes("ALTER_END") * tb
        return Handover(sent, ack, rep, burst * tb)
    ack = (burst + CONTROL_BYTES) * tb
    acks = 2 if rep < ack else 1
    return Handover(sent, ack, rep, (burst + acks * CONTROL_BYTES) * tb)

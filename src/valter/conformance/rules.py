"""The spec rules the checks cite (protocols/val2-alter.md v2, rule IDs PHY-n, FRM-n,
LNK-n, MSG-n, LIM-n, CYC-n, SES-n, TIM-n, VER-n), one place so that a renumbering of the
spec is one edit here. Each entry: the rule ID and what the check verifies."""

from __future__ import annotations

from valter.protocol.messages import ErrorCode
from valter.protocol.timing import ACK_DELAY_S

#: ERROR code VERSION (VER-3, VER-4), judged from the bytes (a v1 peer sends what it likes)
VERSION_ERROR = int(ErrorCode.VERSION)

__all__ = ["ACK_DELAY_S", "RULES", "VERSION_ERROR", "area", "checks_of", "rule", "title"]

RULES: dict[str, tuple[str, str]] = {
    # link (DDCMP) and the line
    "line_rate": ("PHY-2", "the device's frames arrive at the rate of --baud"),
    "startup": ("LNK-3", "link start-up: our STRT answered by STACK, our STACK by ACK"),
    "restart": ("LNK-8", "STRT while running restarts the link; numbering starts at 1"),
    "sequence": ("LNK-9", "data messages numbered R + 1: none out of sequence unprovoked"),
    "seq_wrap": ("LNK-1", "sequence numbers wrap 255 -> 0"),
    "duplicate": ("LNK-9", "an out-of-sequence data message is discarded, not delivered"),
    "duplicate_ack": ("LNK-9", "a discarded data message makes no acknowledgement due"),
    "nak_crc": ("LNK-12", "a data CRC error is answered by NAK reason 2"),
    "nak_recovery": ("LNK-13", "after a NAK the sender retransmits from A + 1"),
    "rep_answer": ("LNK-15", "REP with NUM = R is answered by ACK"),
    "rep_nak": ("LNK-15", "REP with NUM != R is answered by NAK reason 3"),
    "rep_timer": ("LNK-14", "unacknowledged data is followed by REP"),
    "rep_spurious": ("LNK-14", "no REP while every message is acknowledged in time"),
    # messages and session
    "alter_start": ("SES-2", "ALTER_START, then LOCATION_REPORT of cycle first_cycle"),
    "version": ("VER-1", "ALTER_START carries protocol version 2 at offset 17"),
    "version_end": ("VER-4", "ERROR VERSION from the host ends ALTER: ERROR, ALTER_END, report"),
    "version_refused": ("VER-3", "a version-1 ALTER_START: ERROR VERSION, no reply"),
    "requests": ("CYC-1", "CYCLE_REQUEST every cycle from first_cycle, +1, wrapping"),
    "cycle_wrap": ("CYC-1", "the 16-bit cycle wraps 65535 -> 0, the echo 255 -> 0"),
    "alter_end": ("SES-4", "ALTER_END reason PROGRAM names the last request; report follows"),
    "echo": ("CYC-9", "ALTER_DATA echoes a requested cycle modulo 256"),
    "reply_once": ("CYC-9", "exactly one ALTER_DATA per CYCLE_REQUEST"),
    "duplicate_reply": ("CYC-6", "a second reply for a cycle is discarded without ERROR"),
    "bad_cycle": ("CYC-6", "a reply for a cycle never requested draws ERROR BAD_CYCLE"),
    "late_reply": ("CYC-4", "a late reply's cycle is a miss flagged REPLY_MISSED, once"),
    "timeout": ("CYC-5", "timeout_cycles + 1 consecutive misses: ERROR, ALTER_END, report"),
    "host_end": ("SES-5", "host ALTER_END is answered by ALTER_END HOST_REQUEST"),
    "host_stops": ("CYC-9", "no reply to a CYCLE_REQUEST outside a session"),
    "not_active": ("CYC-7", "ALTER_DATA without ALTER draws ERROR NOT_ACTIVE"),
    "protocol_error": ("MSG-3", "a message of unknown type draws ERROR PROTOCOL"),
    "host_error": ("SES-9", "an ERROR from the host is counted and changes nothing else"),
    "host_quiet": ("MSG-3", "a host answers a protocol error with no message"),
    "misdirected": ("MSG-4", "a controller-only message from the host draws ERROR PROTOCOL"),
    "location_query": ("SES-13", "LOCATION_QUERY is answered by LOCATION_REPORT"),
    "step_limit": ("LIM-1", "an increment beyond step_limit is clamped and flagged"),
    "host_limits": ("LIM-5", "the host's increments stay within the announced limits"),
    "back_to_back": ("SES-12", "ALTOFF directly followed by ALTON: no miss, a clean session"),
    "sessions": ("SES-2", "five back-to-back sessions, each complete"),
    "host_sessions": (
        "SES-3",
        "five back-to-back sessions answered to the end, none ended by the host",
    ),
    # timing
    "request_grid": ("TIM-3", "each CYCLE_REQUEST is queued at its boundary"),
    "first_request": ("TIM-6", "the first request comes after the start-up messages cleared"),
    "no_miss": ("CYC-3", "no on-time reply counted as a miss (start-up included, SES-12)"),
    "reply_deadline": ("TIM-4", "each reply on the line before its due boundary less g"),
}


LINK_CHECKS = frozenset(list(RULES)[: list(RULES).index("alter_start")])
TIMING_CHECKS = frozenset(("request_grid", "first_request", "no_miss", "reply_deadline"))

#: the ``--role`` (the device under test) each check runs in, as protocols/conformance.md
#: section 5 lists them; every check of the role appears in each report (NOT-RUN when the
#: run never reached it)
ROLES: dict[str, tuple[str, ...]] = (
    {check: ("controller", "host") for check in RULES}
    | {
        check: ("controller",)
        for check in (
            "duplicate_ack",
            "rep_spurious",
            "alter_start",
            "version",
            "version_end",
            "requests",
            "alter_end",
            "duplicate_reply",
            "bad_cycle",
            "late_reply",
            "timeout",
            "host_end",
            "not_active",
            "protocol_error",
            "host_error",
            "misdirected",
            "location_query",
            "step_limit",
            "back_to_back",
            "sessions",
            "request_grid",
            "first_request",
            "no_miss",
        )
    }
    | {
        check: ("host",)
        for check in (
            "version_refused",
            "echo",
            "reply_once",
            "host_stops",
            "host_quiet",
            "host_limits",
            "host_sessions",
            "reply_deadline",
        )
    }
)


def area(check: str) -> str:
    """The check's area: ``link``, ``session`` or ``timing`` (``--only AREA``)."""
    return "link" if check in LINK_CHECKS else "timing" if check in TIMING_CHECKS else "session"


def checks_of(role: str) -> list[str]:
    """The checks that run with ``--role role`` (the device under test), in RULES order."""
    return [check for check in RULES if role in ROLES[check]]


def informational(check: str, role: str) -> bool:
    """Whether the check does not count for the exit code: ``seq_wrap`` (the run's length
    decides it) and, with ``--role controller``, ``cycle_wrap`` (the controller chooses its
    cycle numbers)."""
    return check == "seq_wrap" or (check == "cycle_wrap" and role == "controller")


def rule(check: str) -> str:
    return RULES[check][0]


def title(check: str) -> str:
    return RULES[check][1]

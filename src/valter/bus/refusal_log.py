"""Zenoh's own refusals, counted from its log: the sessions its authentication turns away
and the messages its access control drops, by reason, with who and which key.

Zenoh 1.10 has no counter of these reachable from Python: the PyPI wheel is built
without the ``stats`` feature that would count ACL drops (``zenoh_stats::DropStats``, in
zenoh's ``zenoh/src/net/routing/interceptor/access_control.rs``), and zenoh-python's
bridge of Zenoh's log into Python's ``logging`` exists in its source but is not exported
(``src/lib.rs``: ``// crate::logging::init_logger`` is a TODO). What remains is
``zenoh.init_log_from_env_or(directives)``, which writes Zenoh's tracing events as text
lines to the process's standard output. :class:`RefusalCounter` reads those lines; the
refusals it knows, as Zenoh 1.10.2 logs them on the side that enforces them:

- ``no_credentials``: ``zenoh_link_tls::unicast`` WARN ``peer sent no certificates.
  Hint: ...`` (a TLS client without a certificate on a mutual-TLS listener), or
  ``zenoh_transport::unicast::establishment::accept`` DEBUG ``UsrPwd extension - Recv
  InitSyn. Expected extension.`` (a session without user/password);
- ``bad_certificate``: ``zenoh_link_tls::unicast`` WARN ``invalid peer certificate:
  <why>. Hint: ...`` (another CA, expired);
- ``tls_handshake_failed``: ``zenoh_link_tls::unicast`` WARN ``<other error>. Hint: ...``
  (not TLS, a handshake timeout);
- ``bad_credentials``: ``...establishment::accept`` DEBUG ``UsrPwd extension - Recv
  OpenSyn. Invalid password.`` (or ``Invalid user.``);
- ``acl_denied``: ``zenoh::net::routing::interceptor::access_control`` TRACE ``<zid> on
  <subject> is unauthorized to <Message> (ingress) on <key>``, one line per subject the
  peer matches, or ``Using cached result: <zid> is unauthorized to ...``.

Zenoh also writes, on these targets, lines that refuse nothing (:data:`_BENIGN`, from
Zenoh's source and as 1.10.2 prints them): ``Access control is enabled`` (or
``disabled``) as each session opens, ``New transport link accepted from <zid> to <zid>:
...`` for every session let in, ``Transport Multicast is disabled in interceptor`` and
``Peer Multicast is disabled in interceptor``, and ``<zid> did not match any configured
ACL subject. Default permission `<p>` will be applied on all messages`` (its denials, if
any, come as lines of their own). They are recognised and dropped, so
``unrecognised_lines`` stays 0 on a normal run and counts only what may be a refusal in
words this module does not know.

Only ingress denials count (a message a peer sent and this process dropped); egress
denials are this process not forwarding, which its own rules want. When a key
expression is declared, Zenoh evaluates every message kind for it at once ("caching
permissions for ``<key>``") and logs each verdict although no message was refused:
those lines are skipped. The detail is bounded: at most :data:`MAX_DETAILS` distinct
(reason, text) entries, the rest counted under ``"(other)"``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

#: the tracing directives that give exactly the lines above (and few others)
DIRECTIVES = ",".join((
    "zenoh_link_tls::unicast=warn",
    "zenoh_transport::unicast::establishment::accept=debug",
    "zenoh::net::routing::interceptor::access_control=trace",
))  # fmt: skip
REASONS = (
    "no_credentials", "bad_credentials", "bad_certificate", "tls_handshake_failed",
    "acl_denied",
)  # fmt: skip
#: distinct detail entries kept (reason and text); later ones are counted as "(other)"
MAX_DETAILS = 32
#: peers whose name (certificate common name or user) is remembered by Zenoh id
MAX_PEERS = 256

_LINE = re.compile(
    r"^\S+\s+(?P<level>TRACE|DEBUG|INFO|WARN|ERROR)\s+(?:\S+\s+)?ThreadId\((?P<tid>\d+)\)\s+"
    r"(?P<target>[\w:]+): (?P<text>.*)$"
)
_VERDICT = re.compile(
    r"^(?P<cached>Using cached result: )?(?P<zid>[0-9a-f]+) (?:on (?P<subject>\S+) )?"
    r"is (?P<un>un)?authorized to (?P<message>.+) \((?P<flow>ingress|egress)\) on (?P<key>\S+)$"
)
_CACHING = re.compile(r"^ACL \((?P<flow>ingress|egress)\): caching permissions for `(?P<key>.*)`")
_NAME = re.compile(r"(?:CertCommonName|Username)\((?P<name>[^)]*)\)")
_TLS_HINT = ". Hint: increase the system open file limit."
_USRPWD = {
    "Expected extension.": ("no_credentials", "usrpwd: no user/password"),
    "Invalid password.": ("bad_credentials", "usrpwd: wrong password"),
    "Invalid user.": ("bad_credentials", "usrpwd: unknown user"),
}
#: the parts of Zenoh's subject description and the config's subject fields they match
_FIELDS = {
    "Interface": "interfaces", "CertCommonName": "cert_common_names",
    "Username": "usernames", "Transport": "link_protocols", "": "zids",
}  # fmt: skip
_ACL = "zenoh::net::routing::interceptor::access_control"
_TLS = "zenoh_link_tls::unicast"
_ACCEPT = "zenoh_transport::unicast::establishment::accept"
_TARGETS = (_ACL, _TLS, _ACCEPT)
#: lines of the targets above that refuse nothing (see the module docstring), by target
_BENIGN = {
    _ACL: re.compile(
        r"^(?:Access control is (?:enabled|disabled)"
        r"|(?:Transport|Peer) Multicast is disabled in interceptor"
        r"|[0-9a-f]+ did not match any configured ACL subject\. Default permission `\w+` will "
        r"be applied on all messages)$"
    ),
    _ACCEPT: re.compile(r"^New transport link accepted from [0-9a-f]+ to [0-9a-f]+: "),
}


class RefusalCounter:
    """Counts of Zenoh's refusals from its log lines (:meth:`feed`), bounded in memory."""

    def __init__(self, subjects: list[dict] | None = None) -> None:
        """``subjects``: the ``access_control/subjects`` of the process's Zenoh config."""
        self._config_subjects = subjects or []
        self._per_subject: dict[str, int] = {}
        self.counts = dict.fromkeys(REASONS, 0)
        self.details: dict[str, dict[str, int]] = {}
        self.lines = 0
        #: lines of the three targets above (or not in tracing's layout) that match no
        #: known form: another Zenoh's wording, so the counts may be short (the first kept)
        self.unrecognised = 0
        self.unrecognised_example = ""
        self._caching: dict[str, str] = {}  # thread -> key whose verdicts are precomputed
        self._last: dict[str, tuple[tuple[str, str, str], int]] = {}  # thread -> verdict, run
        self._names: dict[str, str] = {}  # zid -> certificate common name or user

    def feed(self, lines: Iterable[str]) -> list[str]:
        """Count the refusals among ``lines``; returns the lines that are not Zenoh log
        lines of the kinds above (to be passed on)."""
        others = []
        for line in lines:
            self.lines += 1
            match = _LINE.match(line)
            if match is not None and self._take(
                match["level"], match["tid"], match["target"], match["text"]
            ):
                continue
            others.append(line)
            if match is None or match["target"] in _TARGETS:
                self.unrecognised += 1
                self.unrecognised_example = self.unrecognised_example or line[:300]
        return others

    def _take(self, level: str, tid: str, target: str, text: str) -> bool:
        benign = _BENIGN.get(target)
        if benign is not None and level in ("DEBUG", "INFO") and benign.match(text):
            return True
        if target == _ACL:
            return self._acl(tid, text)
        if target == _TLS and level == "WARN" and text.endswith(_TLS_HINT):
            error = text[: -len(_TLS_HINT)]
            if error == "peer sent no certificates":
                self._count("no_credentials", f"tls: {error}")
            elif error.startswith("invalid peer certificate"):
                self._count("bad_certificate", f"tls: {error}")
            else:
                self._count("tls_handshake_failed", f"tls: {error}")
            return True
        if target == _ACCEPT and "UsrPwd extension - " in text:
            for ending, (reason, detail) in _USRPWD.items():
                if ending in text:
                    self._count(reason, detail)
                    return True
        return False

    def _acl(self, tid: str, text: str) -> bool:
        caching = _CACHING.match(text)
        if caching is not None:
            if caching["flow"] == "ingress":
                self._caching[tid] = caching["key"]
            else:
                self._caching.pop(tid, None)
            self._last.pop(tid, None)
            return True
        verdict = _VERDICT.match(text)
        if verdict is None:
            return False
        key, flow = verdict["key"], verdict["flow"]
        if not verdict["cached"] and self._caching.get(tid) == key and flow == "ingress":
            return True  # a precomputed verdict, no message
        self._caching.pop(tid, None)
        if verdict["subject"]:
            name = _NAME.search(verdict["subject"])
            if name is not None and (verdict["zid"] in self._names or
                                     len(self._names) < MAX_PEERS):  # fmt: skip
                self._names[verdict["zid"]] = name["name"]
        if flow != "ingress":
            self._last.pop(tid, None)
            return True
        one = (verdict["zid"], verdict["message"], key)
        last, run = self._last.pop(tid, (None, 0))
        if verdict["cached"]:  # the cache holds the final verdict: one line a message
            if verdict["un"]:
                self._count("acl_denied", self._acl_detail(one))
            return True
        # Zenoh logs one verdict per subject the peer matches until one allows, and a
        # verdict depends only on (subject, message, key): a run of n denials of the same
        # message and key on one thread is n / subjects messages (subjects: _subjects)
        per_message = self._subjects(verdict["subject"] or "")
        run = run + 1 if last == one else 1
        if verdict["un"]:
            self._last[tid] = (one, run)
            if (run - 1) % per_message == 0:
                self._count("acl_denied", self._acl_detail(one))
        elif last == one and (run - 1) % per_message:  # a later subject allowed it
            self._count("acl_denied", self._acl_detail(one), -1)
        return True

    def _subjects(self, subject: str) -> int:
        """How many of the configured subjects the peer described by ``subject``
        (``Interface(lo)+Username(operator)+Transport(Tcp)+<zid>``) matches: Zenoh merges
        subjects that name the same attributes, so it is the number of distinct sets of
        attributes among the matching entries (1 without a config)."""
        if subject in self._per_subject:
            return self._per_subject[subject]
        peer: dict[str, str] = {}
        for part in subject.split("+"):
            name, paren, value = part.partition("(")
            if not paren:  # the peer's Zenoh id
                peer["zids"] = name
            elif name in _FIELDS and value.endswith(")"):
                peer[_FIELDS[name]] = value[:-1].lower() if name == "Transport" else value[:-1]
        combos = set()
        for entry in self._config_subjects:
            fields = [f for f in _FIELDS.values() if entry.get(f)]
            if all(peer.get(f) in [str(v).lower() for v in entry[f]] for f in fields):
                combos.add(tuple((f, peer[f]) for f in fields))
        count = max(1, len(combos))
        if len(self._per_subject) < MAX_PEERS:
            self._per_subject[subject] = count
        return count

    def _acl_detail(self, one: tuple[str, str, str]) -> str:
        zid, message, key = one
        who = self._names.get(zid, f"zid {zid}")
        return f"{message.lower()} {key} from {who}"

    def _count(self, reason: str, detail: str, n: int = 1) -> None:
        self.counts[reason] += n
        details = self.details.setdefault(reason, {})
        if detail not in details and sum(map(len, self.details.values())) >= MAX_DETAILS:
            detail = "(other)"
        details[detail] = details.get(detail, 0) + n

    def snapshot(self) -> dict:
        """``{"refused": {reason: n}, "detail": {reason: {text: n}}}``, with only the
        reasons that occurred."""
        out = {
            "refused": {k: v for k, v in self.counts.items() if v},
            "detail": {k: dict(v) for k, v in self.details.items() if any(v.values())},
        }
        if self.unrecognised:
            out["unrecognised_lines"] = self.unrecognised
            out["unrecognised_example"] = self.unrecognised_example
        return out

"""Zenoh's own refusals counted from its log (valter.bus.refusal_log, refusal_tap;
docs/security.md "What Zenoh refused"): lines as Zenoh 1.10.2 writes them on the side
that refuses (captured on loopback with the configs of `valter keys init`), then the tap
in a process of its own against a real session without a certificate."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import zenoh

from tests.test_children import alive
from valter.bus import peer_config
from valter.bus.refusal_log import MAX_DETAILS, RefusalCounter
from valter.security import Deployment, init_keystore

ZID = "39fe36eb5775c464f16fcd50e5fb9747"
ACL = "zenoh::net::routing::interceptor::access_control"
KEY = "valter/acl/sensor/ultrasound/ultrasound0"
#: the peer as Zenoh describes it with user/password, and with mutual TLS
USRPWD_PEER = f"Interface(lo)+Username(operator)+Transport(Tcp)+{ZID}"
TLS_PEER = f"Interface(lo)+CertCommonName(operator)+Transport(Tls)+{ZID}"
#: the subjects of `valter keys init`'s zenoh-usrpwd.json5: the operator matches its own
#: and the wildcard `deployment`, so Zenoh logs two verdicts per message
USRPWD_SUBJECTS = [
    {"id": "operator", "usernames": ["operator"]},
    {"id": "gateway", "usernames": ["gateway"]},
    {"id": "deployment"},
]


def line(text: str, target: str = ACL, level: str = "TRACE", thread: str = " rx-0 ThreadId(09)"):
    return f"2026-12-16T01:23:19.467711Z {level}{thread} {target}: {text}"


def verdict(
    peer: str,
    message: str,
    key: str = KEY,
    allowed=False,
    flow="ingress",
    thread=" rx-0 ThreadId(09)",
) -> str:
    return line(f"{ZID} on {peer} is {'' if allowed else 'un'}authorized to {message} ({flow}) "
                f"on {key}", thread=thread)  # fmt: skip


def test_tls_and_usrpwd_refusals_are_named() -> None:
    counter = RefusalCounter()
    others = counter.feed([
        "2026-12-16T01:22:59.749589Z  WARN acc-0 ThreadId(06) zenoh_link_tls::unicast: peer sent "
        "no certificates. Hint: increase the system open file limit.",
        line("invalid peer certificate: UnknownIssuer. Hint: increase the system open file "
             "limit.", "zenoh_link_tls::unicast", " WARN", " acc-0 ThreadId(07)"),
        "2026-12-16T01:23:04.717286Z DEBUG acc-0 ThreadId(05) zenoh_transport::unicast::"
        "establishment::accept: UsrPwd extension - Recv InitSyn. Expected extension. at /root/"
        ".cargo/git/checkouts/zenoh/io/zenoh-transport/src/unicast/establishment/ext/auth/"
        "usrpwd.rs:380.",
        line("UsrPwd extension - Recv OpenSyn. Invalid password. at usrpwd.rs:424.",
             "zenoh_transport::unicast::establishment::accept", "DEBUG"),
        line("Gossip is disabled: cannot de-duplicate data", "zenoh::net::routing::hat::peer",
             " WARN"),
        "not a Zenoh line",
    ])  # fmt: skip
    assert counter.snapshot() == {
        "refused": {"no_credentials": 2, "bad_credentials": 1, "bad_certificate": 1},
        "detail": {
            "no_credentials": {"tls: peer sent no certificates": 1, "usrpwd: no user/password": 1},
            "bad_certificate": {"tls: invalid peer certificate: UnknownIssuer": 1},
            "bad_credentials": {"usrpwd: wrong password": 1},
        },
        # a line out of tracing's layout: another Zenoh's, or something else on fd 1
        "unrecognised_lines": 1,
        "unrecognised_example": "not a Zenoh line",
    }
    assert len(others) == 2 and others[1] == "not a Zenoh line"


def test_a_reworded_refusal_is_counted_as_unrecognised_not_as_nothing() -> None:
    """Another Zenoh may word its refusals otherwise (docs/security.md, Limits): a line of
    the refusal targets that matches no known form is counted, with an example, so the
    summary does not read as "nothing was refused"."""
    counter = RefusalCounter()
    counter.feed([
        line("7a4b on CertCommonName(operator) is not authorized to Put (ingress) on "
             "valter/demo/sensor/ultrasound/u0", "zenoh::net::routing::interceptor::"
             "access_control", "TRACE"),
        line("Gossip is disabled: cannot de-duplicate data", "zenoh::net::routing::hat::peer",
             " WARN"),
    ])  # fmt: skip
    snap = counter.snapshot()
    assert snap["refused"] == {} and snap["unrecognised_lines"] == 1
    assert "is not authorized" in snap["unrecognised_example"]


#: lines Zenoh 1.10.2 wrote on the refusal targets in a normal run (a gateway with the
#: mutual-TLS and the user/password configs of `valter keys init` letting a sensor in),
#: verbatim but for the link description's tail
BENIGN_LINES = [
    "2026-12-16T05:14:08.025525Z DEBUG ThreadId(01) zenoh::net::routing::interceptor::"
    "access_control: Access control is enabled",
    "2026-12-16T05:14:08.627536Z DEBUG acc-0 ThreadId(05) zenoh_transport::unicast::"
    "establishment::accept: New transport link accepted from 6ce78766599622e0748170f4c533c8be"
    " to 8f1792636f1c30d3d1ccb5b915419056: TransportLinkUnicast { link: Link { src: "
    "tls/127.0.0.1:57411, dst: tls/127.0.0.1:45344, mtu: 49152, is_reliable: true, "
    "is_streamed: true }, config: TransportLinkUnicastConfig { direction: Inbound, ... } } ",
    "2026-12-16T05:14:16.358408Z DEBUG acc-0 ThreadId(05) zenoh_transport::unicast::"
    "establishment::accept: New transport link accepted from 313c2b01881b07344d580ae0e9d8fc9"
    " to 6e5754ffb9edb2a9e52e5afabaa42228: TransportLinkUnicast { link: Link { src: "
    "tcp/127.0.0.1:33515, dst: tcp/127.0.0.1:48038, ... } } ",
    "2026-12-16T05:14:19.107762Z DEBUG ThreadId(01) zenoh::net::routing::interceptor::"
    "access_control: Access control is disabled",
    # from Zenoh's source (access_control.rs), not seen with the shipped configs
    line("Transport Multicast is disabled in interceptor", level="DEBUG"),
    line("Peer Multicast is disabled in interceptor", level="DEBUG"),
    line(f"{ZID} did not match any configured ACL subject. Default permission `Deny` will be "
         "applied on all messages", level=" INFO"),
]  # fmt: skip


def test_zenohs_benign_lines_are_not_unrecognised() -> None:
    """Every run logs "Access control is enabled" and a line per session let in: they
    refuse nothing, so counting them would make unrecognised_lines nonzero on every start
    and useless as the alarm docs/security.md makes it."""
    counter = RefusalCounter()
    assert counter.feed(BENIGN_LINES) == []
    assert counter.snapshot() == {"refused": {}, "detail": {}}
    # the same words in a warning, or another line of the accept target, are still news
    counter.feed([
        line("Access control is enabled", level=" WARN"),
        line("Received invalid message", "zenoh_transport::unicast::establishment::accept",
             "DEBUG"),
    ])  # fmt: skip
    assert counter.snapshot()["unrecognised_lines"] == 2


def test_acl_denials_count_messages_not_precomputed_verdicts() -> None:
    """Declaring a key makes Zenoh log a verdict per message kind without any message;
    then each put gets one line per subject the peer matches (two here)."""
    counter = RefusalCounter(USRPWD_SUBJECTS)
    acc = " acc-0 ThreadId(05)"
    precomputed = [line("ACL (ingress): caching permissions for `valter/acl/sensor` ...",
                        thread=acc)]  # fmt: skip
    for message in ("Query", "Put", "Delete"):
        precomputed += [verdict(USRPWD_PEER, message, "valter/acl/sensor", thread=acc)] * 2
    precomputed.append(line("ACL (egress): caching permissions for `valter/acl/sensor` ...",
                            thread=acc))  # fmt: skip
    puts = [verdict(USRPWD_PEER, "Put")] * 6  # three puts on one thread, two lines each
    other_thread = [verdict(USRPWD_PEER, "Put", thread=" rx-1 ThreadId(10)")] * 2
    egress = [verdict(USRPWD_PEER, "Delete", flow="egress")] * 2  # ours, not refused from them
    assert counter.feed(precomputed + puts + other_thread + egress) == []
    assert counter.snapshot() == {
        "refused": {"acl_denied": 4},
        "detail": {"acl_denied": {f"put {KEY} from operator": 4}},
    }


def test_a_message_a_later_subject_allows_is_not_a_denial() -> None:
    counter = RefusalCounter(USRPWD_SUBJECTS)
    counter.feed([
        verdict(USRPWD_PEER, "Declare Subscriber"),
        verdict(USRPWD_PEER, "Declare Subscriber", allowed=True),
        verdict(USRPWD_PEER, "Put"), verdict(USRPWD_PEER, "Put"),
    ])  # fmt: skip
    assert counter.snapshot()["refused"] == {"acl_denied": 1}


def test_cached_verdicts_count_one_a_message_and_name_the_peer_seen_before() -> None:
    counter = RefusalCounter()
    cached = line(f"Using cached result: {ZID} is unauthorized to Put (ingress) on {KEY}")
    counter.feed([verdict(TLS_PEER, "Put"), cached, cached])
    assert counter.snapshot()["detail"] == {"acl_denied": {f"put {KEY} from operator": 3}}


def test_the_detail_is_bounded() -> None:
    counter = RefusalCounter()
    counter.feed(verdict(TLS_PEER, "Put", f"valter/x/k{i}") for i in range(MAX_DETAILS + 50))
    detail = counter.snapshot()["detail"]["acl_denied"]
    assert len(detail) == MAX_DETAILS + 1 and detail["(other)"] == 50
    assert sum(detail.values()) == counter.counts["acl_denied"] == MAX_DETAILS + 50


def test_the_reader_skips_a_flood_it_cannot_keep_up_with_and_estimates_it(monkeypatch) -> None:
    """Zenoh's writes never wait for the reader: what the reader has not read beyond its
    bound is skipped, the file emptied, and the skipped lines estimated (lost_lines)."""
    import io
    import os

    from valter.bus import refusal_tap

    monkeypatch.setattr(refusal_tap, "READ_BYTES", 1 << 14)
    monkeypatch.setattr(refusal_tap, "MAX_BEHIND_BYTES", 1 << 16)
    log = os.memfd_create("test-log")
    flood = (verdict(TLS_PEER, "Put") + "\n").encode() * 2000  # about 440 KB
    os.write(log, flood)
    lifeline_r, lifeline_w = os.pipe()
    os.close(lifeline_w)  # ended at once: one pass, then the last snapshot
    out = io.StringIO()
    try:
        refusal_tap.read_counts(log, [], lifeline=lifeline_r, out=out)
        size = os.fstat(log).st_size
    finally:
        os.close(log)
        os.close(lifeline_r)
    last = json.loads(out.getvalue().splitlines()[-1])
    counted, lost = last["refused"]["acl_denied"], last["lost_lines"]
    assert size == 0 and 0 < counted < 2000 and abs(counted + lost - 2000) <= 2, last


TAPPED = textwrap.dedent("""
    import json, sys, time
    from valter.bus import config_from_file
    from valter.bus.refusal_tap import RefusalTap
    config = config_from_file(sys.argv[1])
    config.insert_json5("listen/endpoints", json.dumps([sys.argv[2]]))
    config.insert_json5("connect/endpoints", "[]")
    tap = RefusalTap.install("the test's listener", config)
    import zenoh
    session = zenoh.open(config)
    print("ready", flush=True)
    deadline = time.monotonic() + 20
    while not tap.poll()["refused"] and time.monotonic() < deadline:
        time.sleep(0.05)
    print(json.dumps({**tap.summary(), "reader_pid": tap.reader_pid}), flush=True)
    session.close()
""")


@pytest.fixture(scope="module")
def deployment(tmp_path_factory: pytest.TempPathFactory) -> Deployment:
    return init_keystore(tmp_path_factory.mktemp("keys"), "acl", ["ultrasound/ultrasound0"])


def test_the_tap_counts_a_refused_handshake_and_keeps_stdout(deployment: Deployment) -> None:
    """A process with the tap listens with the gateway's mutual-TLS config; a session
    that trusts the CA but has no certificate tries to connect. The process's own
    output still reaches its stdout, and its reader process ends with it."""
    from valter.bus import free_port

    endpoint = f"tls/localhost:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-c", TAPPED, str(deployment.zenoh_config("gateway")), endpoint],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout.readline() == "ready\n", proc.stderr.read()
        config = peer_config(connect=[endpoint])
        ca = Path(deployment.role_dir("operator")) / "ca.pem"
        config.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(ca)))
        attacker = zenoh.open(config)
        try:
            out, err = proc.communicate(timeout=60)
        finally:
            attacker.close()
    finally:
        if proc.poll() is None:
            proc.kill()
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["refused"].get("no_credentials", 0) >= 1, (summary, err)
    assert "unrecognised_lines" not in summary, summary  # "Access control is enabled"
    assert summary["where"] == "the test's listener"
    assert "Hint" not in out + err  # Zenoh's lines went to the reader, not to the output
    reader = summary["reader_pid"]
    deadline = time.monotonic() + 10
    while alive(reader) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(reader)


FULL = textwrap.dedent("""
    import sys
    from valter.bus import config_from_file
    from valter.bus.refusal_tap import RefusalTap
    from valter.entry import entry_point

    @entry_point("tapped")
    def main(argv=None):
        RefusalTap.install("test", config_from_file(sys.argv[1]))
        print("a summary")
        return 0

    sys.exit(main())
""")


def test_a_full_stdout_with_the_tap_is_one_line_and_exit_1(deployment: Deployment) -> None:
    """The tap moves stdout off descriptor 1; a failed write still ends as the entry
    point promises (valter.entry), with nothing left to raise at exit."""
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [sys.executable, "-c", FULL, str(deployment.zenoh_config("gateway"))],
            stdout=full, stderr=subprocess.PIPE, text=True, timeout=60,
        )  # fmt: skip
    assert done.returncode == 1, done.stderr
    assert done.stderr.strip() == "tapped: cannot write to stdout: No space left on device"


class CountsOnly:
    """A tap that has counted (the gateway's own is a process-wide singleton)."""

    def summary(self) -> dict:
        detail = {"acl_denied": {f"put {KEY} from operator": 3}}
        return {"refused": {"acl_denied": 3}, "detail": detail, "where": "here"}

    def close(self) -> dict:
        return {}


def test_the_status_query_shows_zenohs_refusals(monkeypatch) -> None:
    """The operator's status query carries the counts as zenoh_refused_<reason>."""
    import threading

    from gateway.telemetry import Telemetry
    from valter.bus import GatewayStatus, free_port, loopback_config, query_json, refusal_tap

    monkeypatch.setattr(refusal_tap, "_tap", CountsOnly())
    port = free_port()
    gateway_side = zenoh.open(loopback_config(port))
    operator = zenoh.open(loopback_config(None, [port]))
    status = GatewayStatus(
        robot="puma", stamp_ns=0, state="idle", uptime_s=0.0, cycles=0,
        counters={"rejected_unsigned": 2}, message="",
    )  # fmt: skip
    telemetry = Telemetry(gateway_side, "puma", (), lambda: status, time.monotonic(), print)
    answers: list = []
    asking = threading.Thread(
        target=lambda: answers.extend(query_json(operator, "valter/puma/gateway/status", 10.0))
    )
    try:
        time.sleep(0.5)  # the link
        asking.start()
        while asking.is_alive():
            telemetry.answer_queries()
            time.sleep(0.01)
        assert telemetry.refusals()["refused"] == {"acl_denied": 3}
    finally:
        telemetry.close()
        operator.close()
        gateway_side.close()
    assert answers and answers[0]["counters"] == {
        "rejected_unsigned": 2, "zenoh_refused_acl_denied": 3
    }  # fmt: skip


def test_a_reader_whose_parent_does_not_poll_never_waits_and_sends_whole_lines() -> None:
    """refusal_tap's snapshots (its docstring): a snapshot that finds the pipe full is
    dropped, never waited for, a line already begun is finished first, and the final one
    is written whole: the parent, reading late, gets only complete JSON lines and the last
    counts."""
    import os
    import threading

    from valter.bus.refusal_tap import _Snapshots

    r, w = os.pipe()
    with os.fdopen(w, "w") as out:
        sink = _Snapshots(out)

        def offer_many() -> None:  # far more than a pipe holds: it would block if it waited
            for i in range(20000):
                sink.offer(json.dumps({"n": i, "pad": "x" * 300}) + "\n")

        offering = threading.Thread(target=offer_many, daemon=True)
        offering.start()
        offering.join(10)
        assert not offering.is_alive(), "the reader waited for its parent"
        got: list[bytes] = []
        reader = threading.Thread(target=lambda: got.append(_read_all(r)))
        reader.start()
        sink.offer(json.dumps({"n": "final"}) + "\n", final=True)
    reader.join(10)
    lines = got[0].decode().splitlines()
    numbers = [json.loads(line)["n"] for line in lines]  # every line whole JSON
    assert numbers[-1] == "final" and 0 < len(numbers) < 20000
    assert numbers[:-1] == sorted(numbers[:-1])


def _read_all(fd: int) -> bytes:
    import os

    data = b""
    while chunk := os.read(fd, 65536):
        data += chunk
    os.close(fd)
    return data

"""What counting Zenoh's refusals costs (valter.bus.refusal_tap, docs/security.md).

A listener in the gateway's role (the mutual-TLS and access-control config of
``valter keys init``) takes N allowed puts of 250 bytes from a session in the probe's
role at RATE Hz, once without the tap and once with it (every message through the access
control is then a trace line for the tap's reader). Reported: the CPU seconds (user +
system) of the listener process, and of the reader process with the tap, from start to
the last put received; the difference between the two listener runs is the tap's cost in
the process that enforces (Zenoh writing the lines, the reader's start), the reader's
time is its own (about 0.4 s of it is Python starting). CPU time, not wall time, so a
loaded machine changes these figures less than a timing would, but it still does.

Then a flood of puts the listener's access control denies, sent as fast as the listener
takes them: how long it takes without the tap and with it (Zenoh then formats and writes
a line per denial), how many the tap counted and how many lines it skipped (a reader
more than 32 MiB behind skips, and estimates what it skipped).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TITLE = "Refusal tap: CPU cost of counting Zenoh's refusals from its log"
KEY = "valter/bench/sensor/ultrasound/ultrasound0"


def _config(keys: str, role: str, side: str, endpoint: str):
    from valter.bus import config_from_file
    from valter.security import Deployment

    config = config_from_file(Deployment.load(keys).zenoh_config(role))
    other = "connect" if side == "listen" else "listen"
    config.insert_json5(f"{side}/endpoints", json.dumps([endpoint]))
    config.insert_json5(f"{other}/endpoints", "[]")
    return config


def _listen(keys: str, endpoint: str, n: int, tap: bool) -> None:
    import zenoh

    config = _config(keys, "gateway", "listen", endpoint)
    reader = None
    if tap:
        from valter.bus.refusal_tap import RefusalTap

        reader = RefusalTap.install("bench", config)
    session = zenoh.open(config)
    got = [0]
    sub = session.declare_subscriber(KEY, lambda _s: got.__setitem__(0, got[0] + 1))
    print("ready", flush=True)
    while got[0] < n:
        time.sleep(0.02)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    out = {"listener_cpu_s": usage.ru_utime + usage.ru_stime}
    if reader is not None:
        stat = Path(f"/proc/{reader.reader_pid}/stat").read_text()
        fields = stat.rsplit(")", 1)[1].split()
        out["reader_cpu_s"] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        out["lines"] = reader.close().get("lines", 0)
    print(json.dumps(out), flush=True)
    sub.undeclare()
    session.close()


def _flooded(keys: str, endpoint: str, tap: bool) -> None:
    """A listener that only refuses: it reports its counts when told on stdin."""
    import zenoh

    config = _config(keys, "gateway", "listen", endpoint)
    reader = None
    if tap:
        from valter.bus.refusal_tap import RefusalTap

        reader = RefusalTap.install("bench", config)
    session = zenoh.open(config)
    sub = session.declare_subscriber(KEY, lambda _s: None)
    print("ready", flush=True)
    sys.stdin.readline()
    out = {}
    if reader is not None:
        reader.close()
        summary = reader.summary()
        out = {"counted": summary["refused"].get("acl_denied", 0),
               "lost_lines": summary.get("lost_lines", 0)}  # fmt: skip
    print(json.dumps(out), flush=True)
    sub.undeclare()
    session.close()


def _flood(keys: str, endpoint: str, n: int) -> None:
    """The operator's session putting ``n`` times on the probe's key, as fast as it can
    (congestion control BLOCK: as fast as the listener takes them)."""
    import zenoh

    session = zenoh.open(_config(keys, "operator", "connect", endpoint))
    publisher = session.declare_publisher(KEY, congestion_control=zenoh.CongestionControl.BLOCK)
    while not list(session.info.peers_zid()):
        time.sleep(0.01)
    time.sleep(0.5)
    start = time.monotonic()
    for _ in range(n):
        publisher.put(b"x" * 100)
    print(json.dumps({"send_s": time.monotonic() - start}), flush=True)
    time.sleep(3.0)  # what is still queued goes out before the session closes
    session.close()


def _send(keys: str, endpoint: str, n: int, rate: float) -> None:
    import zenoh

    session = zenoh.open(_config(keys, "sensor.ultrasound.ultrasound0", "connect", endpoint))
    publisher = session.declare_publisher(KEY)
    while not publisher.matching_status.matching:
        time.sleep(0.01)
    start = time.monotonic()
    for i in range(n + 500):  # until the listener has its n (and is killed)
        publisher.put(b"x" * 250)
        if (wait := start + (i + 1) / rate - time.monotonic()) > 0:
            time.sleep(wait)
    session.close()


def _one(keys: str, n: int, rate: float, tap: bool) -> dict:
    from valter.bus import free_port

    endpoint = f"tls/localhost:{free_port()}"
    me = [sys.executable, "-m", "bench.bench_refusal_tap"]
    listener = subprocess.Popen(
        [*me, "listen", keys, endpoint, str(n), "1" if tap else "0"], stdout=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        assert listener.stdout.readline() == "ready\n", "the listener did not start"
        sender = subprocess.Popen([*me, "send", keys, endpoint, str(n), str(rate)])
        try:
            return json.loads(listener.stdout.readline())
        finally:
            sender.kill()
            sender.wait()
    finally:
        listener.wait(30)


def _one_flood(keys: str, n: int, tap: bool) -> dict:
    from valter.bus import free_port

    endpoint = f"tls/localhost:{free_port()}"
    me = [sys.executable, "-m", "bench.bench_refusal_tap"]
    listener = subprocess.Popen(
        [*me, "flooded", keys, endpoint, str(n), "1" if tap else "0"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert listener.stdout.readline() == "ready\n", "the listener did not start"
        sender = subprocess.run(
            [*me, "flood", keys, endpoint, str(n)], capture_output=True, text=True, timeout=600
        )
        listener.stdin.write("done\n")
        listener.stdin.flush()
        return {**json.loads(sender.stdout), **json.loads(listener.stdout.readline())}
    finally:
        listener.wait(30)


def run(quick: bool = False) -> str:
    from valter.security import init_keystore

    n, rate, flood = (2000, 1000.0, 20000) if quick else (20000, 2000.0, 300000)
    with tempfile.TemporaryDirectory() as tmp:
        init_keystore(tmp, "bench", ["ultrasound/ultrasound0"])
        without, with_tap = _one(tmp, n, rate, False), _one(tmp, n, rate, True)
        flood_without, flood_with = _one_flood(tmp, flood, False), _one_flood(tmp, flood, True)
    return (
        f"{n} allowed puts at {rate:g} Hz into a mutual-TLS + ACL listener "
        f"(`python -m bench refusal_tap`):\n\n"
        "| | listener CPU (s) | reader CPU (s) | log lines read |\n|---|---|---|---|\n"
        f"| without the tap | {without['listener_cpu_s']:.2f} | - | - |\n"
        f"| with the tap | {with_tap['listener_cpu_s']:.2f} | {with_tap['reader_cpu_s']:.2f} "
        f"| {with_tap['lines']} |\n\n"
        f"A flood: the operator's session puts {flood} times on the probe's key as fast as "
        "the listener takes them (congestion control BLOCK); every put is denied:\n\n"
        "| | time to send (s) | denials counted | lines skipped (estimate) |\n"
        "|---|---|---|---|\n"
        f"| without the tap | {flood_without['send_s']:.1f} | - | - |\n"
        f"| with the tap | {flood_with['send_s']:.1f} | {flood_with['counted']} "
        f"| {flood_with['lost_lines']} |\n"
    )


if __name__ == "__main__":
    command, keys, endpoint, count = sys.argv[1:5]
    if command == "listen":
        _listen(keys, endpoint, int(count), sys.argv[5] == "1")
    elif command == "flooded":
        _flooded(keys, endpoint, sys.argv[5] == "1")
    elif command == "flood":
        _flood(keys, endpoint, int(count))
    else:
        _send(keys, endpoint, int(count), float(sys.argv[5]))

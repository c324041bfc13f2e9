"""The processes of one ``valter demo`` scan: the emulator, the ultrasound probe and the
gateway, joined by Zenoh over mutual TLS on loopback, and the serial pty between them."""

from __future__ import annotations

import argparse
import json
import secrets
import select
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from valter.children import Children
from valter.cli.demo_scenario import ROBOT, SENSOR_USER

#: lockstep: how long the gateway waits for a cycle's sample (ms). The first sample of a
#: session takes 47-73 ms on an idle machine (later ones 1-9 ms) and took over 500 ms (the
#: gateway's default) in a loaded CI run, whose cycle was then answered holding and moved
#: the incidence figure from 0.27 to 0.41 degrees; still under the emulator's 2 s
#: lockstep grace, so a late sample never becomes a miss.
LOCKSTEP_WAIT_MS = 1500


class Processes(Children):
    """The child processes of one run (:class:`valter.children.Children`)."""

    def lines(self, proc: subprocess.Popen[str]) -> Iterator[str]:
        """Lines of ``proc``'s stdout until it exits, and "" every 0.2 s without one; raises
        DemoError as soon as any other process of the run dies first."""
        assert proc.stdout is not None
        while True:
            ready, _, _ = select.select([proc.stdout], [], [], 0.2)
            if ready:
                line = proc.stdout.readline()
                if not line:
                    return
                yield line
            else:
                yield ""
            failed = self.failed(besides=proc)
            if failed is not None:
                name, code = failed
                raise DemoError(f"{name} exited with {code}:\n{self.log_tail(name)}")


class DemoError(RuntimeError):
    """A process of the demo failed; the message holds the tail of its output."""


def bin_path(name: str) -> str:
    """The console script ``name`` of this installation (next to this interpreter first)."""
    found = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if found is None:
        raise DemoError(f"{name} is not installed; run `make demo` (it installs the project)")
    return found


def _caps(scenario: dict[str, Any], *flags: tuple[str, str]) -> list[str]:
    """The cap flags of ``scenario["caps"]`` (``(flag, key)`` pairs); none without caps:
    the process's own defaults then hold."""
    caps = scenario.get("caps")
    return [] if caps is None else [a for flag, key in flags for a in (flag, f"{caps[key]:g}")]


def one_run(
    label: str,
    scenario: dict[str, Any],
    args: argparse.Namespace,
    correct: bool,
    total: int | None,
) -> dict[str, Any]:
    """One scan: emulator, probe and gateway; returns the gateway's JSON summary."""
    from tqdm import tqdm

    from valter.bus import LatestSubscriber, config_from_file, cycle_key, free_port, open_session
    from valter.estimation.evaluate import TruthLog

    out: Path = args.out
    keys = scenario["keys"]
    p_emu, p_probe, p_gw = free_port(), free_port(), free_port()
    tls = lambda p: f"tls/localhost:{p}"  # noqa: E731
    zenoh = lambda role: ["--zenoh-config", str(keys.zenoh_config(role))]  # noqa: E731
    recording = out / f"{label}.mcap"
    recording.unlink(missing_ok=True)
    # a name no later run uses: an orphaned gateway reopening it can never reach another pty
    link = out / f"{label}-{secrets.token_hex(4)}.pty"
    lockstep = args.clock == "lockstep"
    with Processes(out) as procs:
        emulator = procs.start(
            f"{label}-emulator",
            [
                bin_path("valter-emulator"), "--pty", "--pty-link", str(link),
                "--clock", args.clock,
                "--program", str(scenario["program"]), "--execute", scenario["name"],
                f"--tool={scenario['tool']}", "--robot", ROBOT, "--exit-when-done",
                "--baud", str(args.baud), "--feedback-joints", str(args.feedback_joints),
                *_caps(scenario, ("--total-limit-mm", "limit_mm"),
                       ("--total-limit-deg", "limit_deg")),
                *([] if args.reply_lead is None else ["--reply-lead", str(args.reply_lead)]),
                "--json-events", *zenoh("emulator"), "--listen", tls(p_emu),
            ],
            stdout=subprocess.PIPE,
        )  # fmt: skip
        assert emulator.stdout is not None
        first = emulator.stdout.readline()
        if not first:
            raise DemoError(f"the emulator exited at start:\n{procs.log_tail(label + '-emulator')}")
        procs.start(
            f"{label}-ultrasound",
            [
                bin_path("valter-sensor-ultrasound"), "--robot", ROBOT, *zenoh(SENSOR_USER),
                "--connect", tls(p_emu), "--listen", tls(p_probe),
                "--sample-key", str(keys.sample_keys(SENSOR_USER)), "--trigger", "truth",
                "--workpiece", scenario["flawed"], "--ascan",
                "--offset", f"{args.offset_mm:g},0,0", "--tilt", f"0,{args.tilt_deg:g}",
                f"--beam-dir={scenario['beam']}", "--noise-mm", f"{args.noise_mm:g}",
                "--dropout", f"{args.dropout:g}",
                "--seed", str(args.seed),
            ],
        )  # fmt: skip
        time.sleep(1.0)  # let the probe's subscription reach the emulator before cycles start
        gateway = procs.start(
            f"{label}-gateway",
            [
                bin_path("valter-gateway"), "--port", str(link), "--clock", args.clock,
                "--robot", ROBOT, *zenoh("gateway"), "--connect", tls(p_emu),
                "--connect", tls(p_probe), "--listen", tls(p_gw),
                *scenario["gateway_keys"], f"--beam-tool={scenario['beam']}",
                "--workpiece", scenario["workpiece"], "--estimator", args.estimator,
                "--baud", str(args.baud),
                *_caps(scenario, ("--total-cap-mm", "mm"), ("--total-cap-deg", "deg")),
                "--record", str(recording), "--json-summary",
                *([] if correct else ["--no-correct"]),
                *(["--lockstep-wait-ms", str(LOCKSTEP_WAIT_MS)] if lockstep else []),
            ],
            stdout=subprocess.PIPE,
        )  # fmt: skip
        observer = config_from_file(keys.zenoh_config("operator"))
        # the emulator too: the truth log (evaluation only) listens to its ground truth
        observer.insert_json5("connect/endpoints", json.dumps([tls(p_gw), tls(p_emu)]))
        session = open_session(observer)
        cycles = LatestSubscriber(session, cycle_key(ROBOT), decode_payload=False)
        truth = TruthLog(session, ROBOT)  # evaluation only: the true errors of the run
        bar = tqdm(total=total, desc=f"{label:>13}", unit="cycle", file=sys.stderr)
        try:
            for line in procs.lines(emulator):
                bar.update(cycles.store.count - bar.n)
                event = json.loads(line) if line else {}
                if event.get("event") == "error":
                    bar.write(f"emulator: {event.get('message', event)}")
            if emulator.wait() != 0:
                raise DemoError(f"the emulator failed:\n{procs.log_tail(label + '-emulator')}")
            gateway.send_signal(signal.SIGTERM)  # the scan is over: end, flush the recording
            try:
                stdout, _ = gateway.communicate(timeout=15)
            except subprocess.TimeoutExpired:
                raise DemoError("the gateway did not stop within 15 s of SIGTERM") from None
            lines = [ln for ln in stdout.splitlines() if ln.startswith("{")]
            if gateway.returncode != 0 or not lines:
                raise DemoError(f"the gateway failed:\n{procs.log_tail(label + '-gateway')}")
            summary = json.loads(lines[-1])
            bar.update(summary["cycles"] - bar.n)  # telemetry may trail the last cycles
        finally:
            bar.close()
            cycles.close()
            truth.close()
            session.close()
        truth.save(out / f"{label}-truth.npz")
    link.unlink(missing_ok=True)  # the emulator removes it; not if it was killed
    return summary

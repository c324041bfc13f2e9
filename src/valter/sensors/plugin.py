"""The sensor-plugin interface: a plugin is its own process that publishes samples of one
documented schema on ``valter/<robot>/sensor/<kind>/<id>`` (protocols/zenoh.md).

A plugin subclasses :class:`SensorPlugin`, names its ``kind``, ``sample_type`` and
``description``, adds its options in :meth:`~SensorPlugin.add_arguments` and implements
:meth:`~SensorPlugin.measure`, which returns the measurement fields of one sample.
Everything else (argparse with ``--help``, the Zenoh session, the main loop, the
sample header with timestamps, sequence numbers and the ground-truth cycle, the 1 Hz
heartbeat, clean shutdown on SIGINT/SIGTERM) comes from the base class and
:mod:`valter.sensors.runner`. Install a plugin through the ``valter.sensors``
entry-point group so that ``valter sensor list`` shows it.

Exit codes of a plugin process: 0 stopped by SIGINT/SIGTERM, 1 runtime failure (e.g. the
Zenoh session cannot be opened, or the plugin still running 3 s after the stop signal:
it then writes its threads' stacks to stderr and exits at once), 2 bad usage. A signal
that comes while the process starts, before its options are read, ends it as the
signal's default action does (no exit code). The 3 s bound holds for work that lets
Python run (a wait on I/O, a lock, a sleep, Python code): a C call that keeps the GIL
(some drivers' blocking reads) delays the shutdown until it returns, and only the
parent's SIGKILL bounds that.
"""

from __future__ import annotations

import argparse
import faulthandler
import os
import signal
import sys
import threading
import time
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar, NoReturn

import numpy as np

from valter.argv import OneLineParser
from valter.bus.codec import Payload
from valter.bus.config import add_zenoh_arguments
from valter.bus.payloads import Truth
from valter.entry import stacks_on_sigusr1
from valter.sensors.runner import PluginRunner, Reading

if TYPE_CHECKING:
    import zenoh

    from valter.security.verify import SampleSigner

TRIGGERS = ("truth", "rate", "both")
#: seconds from SIGINT/SIGTERM to a forced exit (under the 5 s valter.children allows)
SHUTDOWN_DEADLINE_S = 3.0


class SensorPlugin(ABC):
    """Base class of sensor plugins.

    ``self.args`` holds the parsed options and ``self.rng`` a ``numpy`` generator seeded
    with ``--seed``: draw every random number from it so that the same seed and the same
    ground truth give identical samples.
    """

    kind: ClassVar[str]
    sample_type: ClassVar[type[Payload]]
    description: ClassVar[str]
    default_rate_hz: ClassVar[float] = 100.0
    default_trigger: ClassVar[str] = "truth"
    #: When True, no sample is taken before the first ground-truth message arrives.
    needs_truth: ClassVar[bool] = True

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.rng = np.random.default_rng(args.seed)

    @classmethod  # noqa: B027 (an optional hook: empty by design)
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        """Add the plugin's own options (the base adds robot, id, trigger, rate, seed, zenoh)."""

    @abstractmethod
    def measure(self, truth: Truth | None) -> Reading | None:
        """Take one measurement at the ground-truth state ``truth`` (None when no ground
        truth was received and ``needs_truth`` is False); None publishes nothing. Called
        from the process's worker thread, not its main thread (which keeps the shutdown
        bounded: a call that never returns ends the process 3 s after the stop signal,
        unless it keeps the GIL: see the module docstring)."""

    @classmethod
    def build_parser(cls, prog: str | None = None) -> argparse.ArgumentParser:
        """The plugin's command line: common options plus :meth:`add_arguments`."""
        parser = OneLineParser(
            prog=prog or f"valter-sensor-{cls.kind}",
            description=cls.description,
            epilog="Exit codes: 0 stopped by SIGINT/SIGTERM, 1 runtime failure (also: not "
            f"stopped within {SHUTDOWN_DEADLINE_S:g} s of the signal), 2 bad usage.",
        )
        parser.add_argument(
            "--robot", default="puma", help="robot name in the keys (default: puma)"
        )
        parser.add_argument(
            "--id",
            dest="sensor_id",
            default=f"{cls.kind}0",
            help=f"sensor id (default: {cls.kind}0)",
        )
        parser.add_argument(
            "--trigger",
            choices=TRIGGERS,
            default=cls.default_trigger,
            help="truth: one sample per ground-truth message, tagged with its cycle "
            "(deterministic lockstep runs); rate: periodic at --rate from the latest "
            f"ground truth; both (default: {cls.default_trigger})",
        )
        parser.add_argument(
            "--rate",
            type=float,
            default=cls.default_rate_hz,
            metavar="HZ",
            help=f"periodic sample rate for --trigger rate/both (default: {cls.default_rate_hz:g})",
        )
        parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
        parser.add_argument(
            "--sample-key",
            metavar="FILE",
            help="sign every sample with this sensor's HMAC key: the sample-keys.json of "
            "its folder from `valter keys init` (docs/security.md)",
        )
        parser.add_argument(
            "--insecure",
            action="store_true",
            help="start even though the Zenoh session is open to the network without "
            "authentication (a listener beyond loopback, multicast scouting: docs/security.md;"
            " refused otherwise: anyone could feed the plugin ground truth)",
        )
        add_zenoh_arguments(parser)
        cls.add_arguments(parser)
        return parser

    @classmethod
    def main(cls, argv: list[str] | None = None) -> int:
        """Run the plugin as the process; it ends the process with the exit code."""
        from valter.argv import join_negative_vectors
        from valter.bus.config import session_config
        from valter.bus.keys import sensor_key
        from valter.security.exposure import exposure_problem_of_config
        from valter.security.verify import SampleSigner

        parser = cls.build_parser()
        args = parser.parse_args(join_negative_vectors(sys.argv[1:] if argv is None else argv))
        try:
            if not 0 < args.rate <= 1e5:
                raise ValueError(f"--rate {args.rate:g}; allowed: 0 < HZ <= 100000")
            key = sensor_key(args.robot, cls.kind, args.sensor_id)
            signer = None
            if args.sample_key:
                try:
                    signer = SampleSigner.from_keystore(args.sample_key, key)
                except ValueError as exc:  # KeystoreError: unreadable, too large, no key
                    raise ValueError(f"--sample-key: {exc}") from None
            config = session_config(args.zenoh_config, args.listen, args.connect)
            exposed = exposure_problem_of_config(config)
            if exposed and not args.insecure:
                raise ValueError(exposed)
            plugin = cls(args)
        except ValueError as exc:
            parser.error(str(exc))
        return _run_until_stopped(parser.prog, config, args, plugin, signer)


def _run_until_stopped(
    prog: str,
    config: zenoh.Config,
    args: argparse.Namespace,
    plugin: SensorPlugin,
    signer: SampleSigner | None,
) -> NoReturn:
    """Run the plugin in a worker thread that owns the Zenoh session, until SIGINT or
    SIGTERM; the main thread only waits and keeps the shutdown bounded. A worker still
    alive :data:`SHUTDOWN_DEADLINE_S` after the signal (a ``measure`` blocked in a
    driver, a Zenoh call that does not return) has its threads' stacks written to stderr
    and the process exits 1: a plugin must never outlive the run that stopped it. The
    process ends here, without the interpreter's finalization (see the end)."""
    from valter.bus.session import open_session

    runners: list[PluginRunner] = []
    code: list[int] = []
    stopped_at: list[float] = []  # the stop signals' times; non-empty: stop

    def on_signal(_signum: int, _frame: object) -> None:
        # No lock in here (valter.entry.SignalStop says why): a list append and the
        # runner's SimpleQueue put, which is safe in a signal handler.
        stopped_at.append(time.monotonic())
        for runner in runners:
            runner.stop()

    def work() -> None:
        try:
            session = open_session(config)
        except RuntimeError as exc:
            print(f"{prog}: {exc}", file=sys.stderr)
            code.append(1)
            return
        try:
            runner = PluginRunner(
                plugin, session, args.robot, args.sensor_id, args.trigger, args.rate, signer
            )
            runners.append(runner)
            if stopped_at:  # after the append: on_signal or this sees it
                runner.stop()
            try:
                runner.run()
            finally:
                runner.close()
        finally:
            session.close()
        code.append(0)

    # Installed before the session opens, so an early SIGTERM still ends with exit 0.
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)
    stacks_on_sigusr1()
    worker = threading.Thread(target=work, name=f"{prog}-worker", daemon=True)
    worker.start()
    while worker.is_alive() and not stopped_at:
        worker.join(0.5)  # a timed join: the signal handlers run meanwhile
    if stopped_at:  # the deadline counts from the signal, not from this join's start
        worker.join(max(0.0, stopped_at[0] + SHUTDOWN_DEADLINE_S - time.monotonic()))
    if worker.is_alive():
        print(
            f"{prog}: still running {SHUTDOWN_DEADLINE_S:g} s after the stop signal; "
            "exiting without a clean shutdown (the threads' stacks follow)",
            file=sys.stderr,
            flush=True,
        )
        faulthandler.dump_traceback(file=2, all_threads=True)
        os._exit(1)
    # The work is done and the session closed, but Zenoh's threads may still drop the
    # truth subscriber's callback, a Python object: met by the interpreter's finalization
    # that aborted the process ("FATAL: exception not rethrown", exit -6) in 7 to 14 of 60
    # plugins stopped by SIGTERM beside two busy processes, and in none of 60 that ended
    # here instead. So the process ends now, its output flushed.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code[0] if code else 1)  # none: the worker raised (its traceback is on stderr)

"""valter.entry: a command wrapped by ``entry_point`` writes every thread's Python stack
to stderr on SIGUSR1 and goes on running (``kill -USR1 PID`` on a process that does not
stop)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

PROGRAM = """
import time
from valter.entry import entry_point

@entry_point("sleeper")
def main(argv=None):
    print("ready", flush=True)
    time.sleep(60)
    return 0

main()
"""


def test_sigusr1_writes_the_stacks_and_the_process_goes_on() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", PROGRAM], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "ready\n"
        proc.send_signal(signal.SIGUSR1)
        time.sleep(1.0)
        assert proc.poll() is None  # still running
    finally:
        proc.kill()
        _, err = proc.communicate(timeout=30)
    assert "most recent call first" in err and " in main" in err, err  # its stack

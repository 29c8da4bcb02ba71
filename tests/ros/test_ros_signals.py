"""SIGINT / SIGTERM become a flag: the handler takes no lock (the main thread may hold the node's)."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

from lieskill.ros.signals import StopSignals

REPO = Path(__file__).resolve().parents[2]


def test_a_signal_while_the_main_thread_holds_a_lock_only_sets_the_flag() -> None:
    # in a child process: the handlers are the process's, and a deadlock must not hang pytest
    code = (
        "import os, signal, threading, time\n"
        "from lieskill.ros.signals import StopSignals\n"
        "lock = threading.Lock()\n"
        "before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)\n"
        "stop = StopSignals().install()\n"
        "with lock:  # as the control loop holds the node's lock for most of a period\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    deadline = time.monotonic() + 10\n"
        "    while not stop.requested and time.monotonic() < deadline:\n"
        "        time.sleep(0.001)\n"
        "assert stop.requested and stop.name == 'SIGTERM', stop.name\n"
        "stop.restore()\n"
        # the handlers the process had (a parent that ignores SIGINT passes SIG_IGN on through exec)
        "assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before\n"
        "print('ok')\n"
    )
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO / "src")}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]


def test_the_flag_starts_clear_and_install_restore_pair() -> None:
    before = signal.getsignal(signal.SIGTERM)
    stop = StopSignals().install()
    try:
        assert not stop.requested and stop.name == ""
        assert signal.getsignal(signal.SIGTERM) == stop._handle
    finally:
        stop.restore()
    assert signal.getsignal(signal.SIGTERM) == before

"""A ROS 1 graph for the tests: a real roscore on 127.0.0.1 at a free port, nodes, a probe; all cleaned up.

Every process is started in its own session (process group) and ended by its group id
in :meth:`RosGraph.close` — SIGINT first (ROS shuts down cleanly), SIGKILL after a
grace period — whatever the test did. Every process also carries the graph's mark in
its environment (``LIESKILL_ROS_GRAPH``), inherited by what it starts, so that
:meth:`RosGraph.leftovers` finds survivors in any session (roslaunch starts each node
in a session of its own). Logs go to the test's folder; ROS_HOME too, so nothing is
written to ``~/.ros``.

The nodes run in the ROS Python (``ros_python()``): a virtualenv of Debian's
``/usr/bin/python3`` with ``--system-site-packages`` (``make ros``), with this
checkout's ``src`` first on ``PYTHONPATH``.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import time
import uuid
import xmlrpc.client
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "src"
PROBE = Path(__file__).resolve().parent / "probe.py"


def ros_python() -> Path | None:
    """The ROS Python: ``$LIESKILL_ROS_PYTHON``, else this checkout's ``.venv-ros``; None when absent."""
    env = os.environ.get("LIESKILL_ROS_PYTHON")
    cand = Path(env) if env else REPO / ".venv-ros" / "bin" / "python"
    return cand if cand.is_file() else None


def ros_missing() -> str | None:
    """Why the ROS tests cannot run here ('' / None when they can)."""
    py = ros_python()
    if py is None:
        return "no ROS Python (run `make ros` as root, or set LIESKILL_ROS_PYTHON)"
    for exe in ("/usr/bin/roscore", "/usr/bin/rosmaster"):
        if not Path(exe).is_file():
            return f"{exe} is missing (run `make ros` as root)"
    proc = subprocess.run([str(py), "-c", "import rospy, tf2_ros, torch, lieskill.runtime"],
                          capture_output=True, text=True, timeout=120, env=_env_base(py))  # fmt: skip
    if proc.returncode != 0:
        return f"{py} cannot import rospy/tf2_ros/torch/lieskill: {proc.stderr.strip().splitlines()[-1:]}"
    return None


def _env_base(py: Path) -> dict[str, str]:
    return {
        "PATH": f"{py.parent}:/usr/bin:/bin",
        "PYTHONPATH": str(SRC),
        "OMP_NUM_THREADS": "1",
        "LANG": "C.UTF-8",
        "HOME": os.environ.get("HOME", "/tmp"),
        **({"LIESKILL_CACHE": os.environ["LIESKILL_CACHE"]} if "LIESKILL_CACHE" in os.environ else {}),
    }


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Timeout(xmlrpc.client.Transport):
    def make_connection(self, host: Any) -> Any:
        conn = super().make_connection(host)
        conn.timeout = 2.0
        return conn


def wait_for(pred: Callable[[], Any], timeout: float, what: str, poll: float = 0.05) -> Any:
    """Poll ``pred`` until it returns something truthy; AssertionError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    last: Any = None
    while time.monotonic() < deadline:
        last = pred()
        if last:
            return last
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what} (last: {last!r})")


class Probe:
    """The test's end of :mod:`probe` (JSON lines over a pipe)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        line = proc.stdout.readline() if proc.stdout else ""
        if not line:
            raise AssertionError("the probe did not start (see probe.log)")

    def __call__(self, op: str, **kw: Any) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps({"op": op, **kw}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise AssertionError(f"the probe died during {op!r} (see probe.log)")
        out: dict[str, Any] = json.loads(line)
        if not out.pop("ok"):
            raise AssertionError(f"probe {op}: {out['error']}")
        return out

    def status(self) -> dict[str, Any] | None:
        st: dict[str, Any] | None = self("status")["status"]
        return st


class RosGraph:
    """roscore and the nodes of one test, in ``tmp``."""

    def __init__(self, tmp: Path) -> None:
        py = ros_python()
        assert py is not None
        self.py = py
        self.tmp = tmp
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        (tmp / "ros_home" / "log").mkdir(parents=True, exist_ok=True)
        self.env = _env_base(py) | {
            "ROS_MASTER_URI": self.uri,
            "ROS_IP": "127.0.0.1",
            "ROS_HOME": str(tmp / "ros_home"),
            "ROS_LOG_DIR": str(tmp / "ros_home" / "log"),
            "PYTHONUNBUFFERED": "1",
            "PYTHONFAULTHANDLER": "1",  # a hung node dumps its threads' stacks on SIGABRT
            "LIESKILL_ROS_GRAPH": uuid.uuid4().hex,
        }
        self.procs: dict[str, subprocess.Popen[str]] = {}

    # ------------------------------------------------------------------ processes
    def start(
        self, name: str, argv: list[str], pipe: bool = False, env: dict[str, str] | None = None
    ) -> subprocess.Popen[str]:
        """Start ``argv`` in its own session; its output goes to ``tmp/<name>.log``."""
        log = open(self.tmp / f"{name}.log", "w")  # noqa: SIM115 - kept open by the child
        proc = subprocess.Popen(
            argv,
            env=self.env | (env or {}),
            cwd=self.tmp,
            stdin=subprocess.PIPE if pipe else subprocess.DEVNULL,
            stdout=subprocess.PIPE if pipe else log,
            stderr=log,
            text=True,
            start_new_session=True,
        )
        log.close()
        self.procs[name] = proc
        return proc

    def roscore(self) -> None:
        """Start roscore and wait until its master answers."""
        self.start("roscore", ["/usr/bin/roscore", "-p", str(self.port)])
        master = xmlrpc.client.ServerProxy(self.uri, transport=_Timeout())

        def up() -> bool:
            try:
                code, _, state = master.getSystemState("/test")
            except (OSError, xmlrpc.client.Error):
                return False
            return bool(code == 1 and any(topic == "/rosout_agg" for topic, _ in state[0]))

        wait_for(up, 60.0, f"roscore at {self.uri}", poll=0.1)

    def lieskill(self, name: str, *args: str) -> subprocess.Popen[str]:
        """``lieskill ARGS…`` of the ROS Python."""
        return self.start(name, [str(self.py.parent / "lieskill"), *args])

    def probe(self, base: str, ee: str, target: str, node: str = "lieskill") -> Probe:
        """Start the probe (it also broadcasts the target frame)."""
        proc = self.start("probe", [str(self.py), str(PROBE), base, ee, target, node], pipe=True)
        return Probe(proc)

    def alive(self, name: str) -> bool:
        """Whether the process is still running."""
        return self.procs[name].poll() is None

    def log(self, name: str) -> str:
        """A process's log."""
        p = self.tmp / f"{name}.log"
        return p.read_text(errors="replace") if p.exists() else ""

    def signal(self, name: str, sig: int) -> None:
        """Send ``sig`` to a process (by its id)."""
        os.kill(self.procs[name].pid, sig)

    def stop(self, name: str, grace: float = 20.0) -> None:
        """End one process's group: SIGINT, then SIGKILL after ``grace`` seconds."""
        proc = self.procs.get(name)
        if proc is None:
            return
        try:
            pgid = os.getpgid(proc.pid)
        except ProcessLookupError:
            pgid = None
        if proc.stdin:
            with contextlib.suppress(OSError):
                proc.stdin.close()
        if pgid is not None:
            for sig in (signal.SIGCONT, signal.SIGINT):
                try:
                    os.killpg(pgid, sig)
                except ProcessLookupError:
                    break
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(grace)
        if pgid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pgid, signal.SIGKILL)  # the leader's children too (rosmaster, rosout)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(5.0)
        if proc.stdout:
            proc.stdout.close()

    def close(self) -> None:
        """End every process, the nodes first and roscore last."""
        for name in [n for n in self.procs if n != "roscore"][::-1]:
            self.stop(name)
        self.stop("roscore")

    def marked(self) -> list[int]:
        """Ids of the live processes carrying this graph's mark (whatever session they are in)."""
        mark = f"LIESKILL_ROS_GRAPH={self.env['LIESKILL_ROS_GRAPH']}".encode()
        out = []
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                env = (d / "environ").read_bytes()
                state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:  # gone meanwhile, or not ours to read
                continue
            if mark in env.split(b"\0") and state != "Z":
                out.append(int(d.name))
        return sorted(out)

    def leftovers(self) -> list[str]:
        """This graph's processes still alive (must be empty after close): groups, and marked processes."""
        out = []
        for name, proc in self.procs.items():
            try:
                os.killpg(proc.pid, 0)  # the group id is the leader's pid (start_new_session)
                out.append(f"{name} (group {proc.pid})")
            except ProcessLookupError:
                pass
            except PermissionError:
                out.append(f"{name} (group {proc.pid})")
        for pid in self.marked():
            try:
                cmd = (Path("/proc") / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            out.append(f"{pid}: {cmd.strip()[:200]}")
        return out

    def kill_marked(self) -> None:
        """SIGKILL the marked survivors, by their ids (after :meth:`leftovers` reported them)."""
        for pid in self.marked():
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)

"""``--executor ray`` on a real Ray cluster that the tests start on this host (2 CPUs) and stop.

The door example (two skills, a few epochs, real training and reports) gives the same
weights and report figures as the local executor; a worker killed while it trains is
replaced and the run completes with intact, recorded outputs; a run without an address
starts its own local instance and stops it; a sweep of two trials (Ray Tune, one per CPU,
at once) writes its table, plot and suggestion and leaves ``lieskill.yaml`` alone (the
grid's order over two keys: ``tests/pipeline/test_sweep.py``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from lieskill.cli import main
from lieskill.pipeline import content_hash
from lieskill.pipeline.examples import init_workspace

ray = pytest.importorskip("ray", reason="the Ray executor needs `pip install 'lieskill[ray]'`")

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("ray")]


def run_cli(args: list[object], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run ``lieskill ARGS`` in this process; (exit code, stdout, stderr)."""
    code = 0
    try:
        main([str(a) for a in args])
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    out = capsys.readouterr()
    return code, out.out, out.err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("", 0))  # free on every interface: the head binds them all
        return int(s.getsockname()[1])


def _processes_in(temp_dir: str) -> list[Any]:
    import psutil

    found = []
    for p in psutil.process_iter(["cmdline"]):
        with_cmd = p.info.get("cmdline") or []
        if any(temp_dir in a for a in with_cmd):
            found.append(p)
    return found


def _client_port() -> tuple[str, ...]:
    """The Ray Client server's port option, only where ``ray[client]`` is installed.

    ``lieskill[ray]`` does not pull it; ``ray start`` refuses the option without it and
    otherwise starts the client server on the fixed port 10001.
    """
    from ray._private.utils import get_ray_client_dependency_error

    return ("ray-client-server-port",) if get_ray_client_dependency_error() is None else ()


def _start_head(temp_dir: str, log: Path) -> tuple[subprocess.Popen[bytes], str]:
    """``ray start --head`` (2 CPUs) as a user starts it: on the address Ray itself resolves for this host.

    Ray's drivers turn a loopback address into the host's own IP before connecting, so a head
    pinned to 127.0.0.1 is not what ``ray.init(address=...)`` looks for on every machine.
    """
    port = _free_port()
    ports = {
        f"--{k}={_free_port()}"
        for k in (
            *_client_port(),
            "dashboard-agent-listen-port",
            "dashboard-agent-grpc-port",
            "metrics-export-port",
            "runtime-env-agent-port",
            "node-manager-port",
            "object-manager-port",
        )
    }
    cmd = [
        str(Path(sys.executable).parent / "ray"),
        "start",
        "--head",
        "--block",
        f"--port={port}",
        "--num-cpus=2",
        "--include-dashboard=false",
        "--disable-usage-stats",
        f"--temp-dir={temp_dir}",
        *sorted(ports),
    ]
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    env.pop("RAY_ADDRESS", None)
    # SIGTERM to the head when this test process dies (util-linux setpriv, where there is
    # one): `ray start --block` then stops its node, so a crashed xdist worker leaves no head
    setpriv = shutil.which("setpriv")
    if setpriv is not None:
        cmd = [setpriv, "--pdeathsig", "TERM", *cmd]
    with log.open("ab") as out:
        head = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=out, stderr=subprocess.STDOUT)
    return head, f"{ray.util.get_node_ip_address()}:{port}"


def _stop_head(head: subprocess.Popen[bytes]) -> None:
    if head.poll() is not None:
        return
    head.send_signal(signal.SIGTERM)  # `ray start --block` stops the node's processes
    try:
        head.wait(60)
    except subprocess.TimeoutExpired:
        os.killpg(head.pid, signal.SIGKILL)
        head.wait(10)


def _joinable(address: str, head: subprocess.Popen[bytes], seconds: float) -> bool:
    """True once a driver can join ``address`` and sees the head's 2 CPUs; False if the head died."""
    deadline = time.monotonic() + seconds
    while True:
        try:
            ray.init(address=address, logging_level="ERROR")
            cpus = ray.cluster_resources().get("CPU")
            ray.shutdown()
            if cpus == 2.0:
                return True
        except (ConnectionError, RuntimeError):
            if ray.is_initialized():
                ray.shutdown()
        if head.poll() is not None or time.monotonic() > deadline:
            return False
        time.sleep(0.5)


@pytest.fixture(scope="module")
def ray_head() -> Iterator[tuple[str, int]]:
    """A Ray head node (2 CPUs) on this host, stopped after the module: (address, its pid).

    A head that dies while starting (a port taken between choosing and binding it) is started
    again on new ports; one that never becomes joinable fails the module with its own log.
    """
    temp_dir = tempfile.mkdtemp(prefix="lsray-", dir="/tmp")  # Ray's socket paths must stay short
    log = Path(temp_dir) / "head.log"
    head: subprocess.Popen[bytes] | None = None
    try:
        for _attempt in range(3):
            head, address = _start_head(temp_dir, log)
            if _joinable(address, head, seconds=180):
                break
            _stop_head(head)
        else:
            tail = log.read_text(errors="replace")[-4000:] if log.exists() else "(no output)"
            pytest.fail(f"no joinable Ray head after 3 starts; the last one's output:\n{tail}")
        yield address, head.pid
    finally:
        if ray.is_initialized():
            ray.shutdown()
        if head is not None:
            _stop_head(head)
        deadline = time.monotonic() + 30
        while _processes_in(temp_dir) and time.monotonic() < deadline:
            time.sleep(0.5)
        left = _processes_in(temp_dir)
        for p in left:
            p.kill()
        shutil.rmtree(temp_dir, ignore_errors=True)
        assert not left, f"Ray processes left behind: {left}"


def _door(root: Path, epochs: int = 3, report: bool = True) -> Path:
    init_workspace(root, "door", n_demos=3)
    cfg = root / "lieskill.yaml"
    data = yaml.safe_load(cfg.read_text())
    for s in data["skills"]:
        # model selection kept (two candidates per skill), epochs of 1024 field evaluations
        s["train"].update(epochs=epochs, max_seconds=600, threads=1, epoch_samples=1024)
    data["report"] = {"enabled": report, "n_random": 16}
    data["package"] = {"enabled": False}
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    return root


def _weights(root: Path) -> dict[str, str]:
    return {p.parent.name: content_hash(p) for p in sorted((root / "skills").glob("*/model.safetensors"))}


def _figures(root: Path, skill: str) -> Any:
    """A report's metrics.json without its wall-clock fields and the workspace's path."""

    def strip(node: Any) -> Any:
        if isinstance(node, dict):
            return {
                k: strip(v)
                for k, v in node.items()
                if "seconds" not in k and k not in ("train_dir", "workspace")
            }
        if isinstance(node, list):
            return [strip(v) for v in node]
        return node

    return strip(json.loads((root / "reports" / skill / "metrics.json").read_text()))


def _lock_matches_files(root: Path) -> None:
    lock = json.loads((root / "lieskill.lock").read_text())["stages"]
    for rec in lock.values():
        assert rec["outputs"] == {k: content_hash(root / k) for k in rec["outputs"]}


def _selection(ws: Path, skill: str) -> dict[str, Any]:
    """The model selection's record without its wall-clock seconds."""
    doc = json.loads((ws / "skills" / skill / "selection.json").read_text())
    for c in doc["candidates"]:
        c.pop("train_seconds")
    return doc  # type: ignore[no-any-return]


def test_ray_run_equals_local_run(
    ray_head: tuple[str, int],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    address, _ = ray_head
    a, b = _door(tmp_path / "local"), _door(tmp_path / "ray")
    code, out, err = run_cli(["run", a], capsys)
    assert code == 0, err
    code, out, err = run_cli(["run", b, "--executor", "ray", "--ray-address", address], capsys)
    assert code == 0, err
    assert f"ray: joined {address} (1 node(s), 2 CPUs)" in out
    for name in ("train:approach", "train:grasp_twist_pull"):
        assert f"  {name}: ran on " in out and "(1 CPU)" in out
    assert "  report:approach: ran on " in out
    for skill in ("approach", "grasp_twist_pull"):  # model selection's candidates: nested Ray tasks
        assert f"  train: skill {skill}: 2 candidates as Ray tasks" in out
        assert _selection(a, skill) == _selection(b, skill)
    assert _weights(a) == _weights(b) and len(_weights(a)) == 2
    for skill in ("approach", "grasp_twist_pull"):
        assert _figures(a, skill) == _figures(b, skill)
    assert (b / "reports" / "task-open_door" / "index.html").is_file()
    _lock_matches_files(b)
    # up to date either way, and an up-to-date run joins no cluster
    for extra in (["--executor", "ray", "--ray-address", address], []):
        code, out, err = run_cli(["run", b, *extra], capsys)
        assert code == 0, err
        assert "0 of 8 stages ran" in out and "ray:" not in out


def _kill_when_running(head_pid: int, title: str, killed: list[int], stop: threading.Event) -> None:
    import psutil

    while not stop.is_set():
        for p in psutil.Process(head_pid).children(recursive=True):
            try:
                if p.cmdline()[:1] == [title]:
                    p.send_signal(signal.SIGKILL)
                    killed.append(p.pid)
                    return
            except psutil.Error:
                continue
        time.sleep(0.05)


def test_killed_worker_is_replaced_and_the_run_completes(
    ray_head: tuple[str, int],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    address, head_pid = ray_head
    ws = _door(tmp_path / "ws", epochs=8, report=False)
    killed: list[int] = []
    stop = threading.Event()
    killer = threading.Thread(
        target=_kill_when_running, args=(head_pid, "ray::train:approach", killed, stop), daemon=True
    )
    killer.start()
    try:
        code, out, err = run_cli(["run", ws, "--executor", "ray", "--ray-address", address], capsys)
    finally:
        stop.set()
        killer.join(10)
    assert killed, "the worker running train:approach was never seen"
    assert code == 0, err
    assert "train:approach: its Ray worker was lost (" in out
    assert "running it again (attempt 2 of 4)" in out
    assert "  train:approach: ran on " in out and "(1 CPU, attempt 2)" in out
    _lock_matches_files(ws)
    summary = json.loads((ws / "skills" / "approach" / "train_summary.json").read_text())
    assert summary["epochs_run"] == 8
    assert not [p for p in (ws / "skills").iterdir() if p.name.startswith(".")]  # no temporaries left
    code, out, err = run_cli(["run", ws, "--executor", "ray", "--ray-address", address], capsys)
    assert code == 0 and "0 of 5 stages ran" in out, err


def test_a_run_without_address_starts_and_stops_its_own_instance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import psutil

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    ws = _door(tmp_path / "ws", epochs=1, report=False)
    cfg = ws / "lieskill.yaml"
    data = yaml.safe_load(cfg.read_text())
    data["run"] = {"executor": "ray", "ray": {"num_cpus": 1}}
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    code, out, err = run_cli(["train", ws, "--skill", "approach"], capsys)
    assert code == 7 and "input segments/skills/approach does not exist" in err  # nothing started
    code, out, err = run_cli(
        ["run", ws, "--stage", "ingest", "--stage", "prepare", "--stage", "segment"], capsys
    )
    assert code == 0, err
    before = {p.pid for p in psutil.Process().children(recursive=True)}  # e.g. the module's head node
    code, out, err = run_cli(["train", ws, "--skill", "approach"], capsys)
    assert code == 0, err
    assert "ray: started a local Ray instance (1 CPUs)" in out
    assert "  train:approach: ran on " in out
    assert not ray.is_initialized()

    def ray_children() -> list[str]:
        found = []
        for p in psutil.Process().children(recursive=True):
            if p.pid in before:
                continue
            try:
                if p.status() != psutil.STATUS_ZOMBIE and p.name() in ("raylet", "gcs_server"):
                    found.append(p.name())
            except psutil.Error:
                continue
        return found

    deadline = time.monotonic() + 20  # the instance's processes exit a moment after ray.shutdown
    while ray_children() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not ray_children()


def test_sweep_of_two_trials_at_once(
    ray_head: tuple[str, int],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("RAY_ADDRESS", ray_head[0])  # joined through the environment
    ws = _door(tmp_path / "ws", epochs=2)
    grid = tmp_path / "sweep.yaml"
    grid.write_text(
        yaml.safe_dump({"skill": "approach", "params": {"train.lr": [0.003, 0.01], "train.seed": [1]}})
    )
    before = (ws / "lieskill.yaml").read_bytes()
    code, out, err = run_cli(["sweep", ws, "--grid", grid], capsys)
    assert code == 0, err
    assert f"ray: joined {ray_head[0]}" in out
    assert "sweep: 2 trials of skill approach (grid), 1 CPU(s) each" in out
    head = next(line for line in out.splitlines() if "worst_fidelity_ratio" in line)
    assert head.split() == ["trial", "train.lr", "train.seed", "status", "stable", "worst_fidelity_ratio"]
    out_dir = ws / "sweeps" / "approach"
    rows = (out_dir / "trials.csv").read_text().splitlines()
    assert len(rows) == 3
    assert [r.split(",")[:3] for r in rows[1:]] == [["0", "0.003", "1"], ["1", "0.01", "1"]]
    for k in range(2):
        assert (out_dir / f"trial-{k:03d}" / "skill" / "model.safetensors").is_file()
        assert (out_dir / f"trial-{k:03d}" / "report" / "metrics.json").is_file()
    assert (out_dir / "trials.png").is_file() and not (out_dir / ".tune").exists()
    assert (ws / "lieskill.yaml").read_bytes() == before  # never applied
    assert not (ws / "skills" / "approach").exists()
    if "sweep: suggestion (trial " in out:
        frag = yaml.safe_load((out_dir / "suggestion.yaml").read_text())
        assert frag["skills"][0]["name"] == "approach" and set(frag["skills"][0]["train"]) == {"lr", "seed"}
    else:
        assert "no stable trial finished: no suggestion" in out


def test_map_runs_each_item_as_a_task(ray_head: tuple[str, int], monkeypatch: pytest.MonkeyPatch) -> None:
    from lieskill.errors import PipelineError, TrainingError
    from lieskill.pipeline.executor import RayExecutor

    here = Path(__file__).resolve().parent
    src = Path(__file__).resolve().parents[2] / "src"
    env = {"PYTHONPATH": os.pathsep.join([str(here), str(src)]), "LIESKILL_TEST_MARK": "on the worker"}
    sys.path.insert(0, str(here))
    import ray_helpers

    lines: list[str] = []
    cancelled: list[str] = []
    real_cancel = ray.cancel

    def cancel(ref: Any, **kw: Any) -> None:
        cancelled.append(ref.hex())
        real_cancel(ref, **kw)

    monkeypatch.setattr(ray, "cancel", cancel)
    with RayExecutor(ray_head[0], echo=lines.append) as ex:
        got = list(ex.map(ray_helpers.threads_and_square, [3, 1, 2], cpus=2, env=env))
        assert got == [(2, 9, "on the worker"), (2, 1, "on the worker"), (2, 4, "on the worker")]
        # every task returned: none is cancelled (Ray 2.61 aborts the driver when a task is
        # force-cancelled while its reply arrives; a worker of this suite died so)
        assert cancelled == []
        with pytest.raises(TrainingError, match="item 5: the loss is not finite"):
            list(ex.map(ray_helpers.refuse, [5], env=env))
        with pytest.raises(PipelineError, match="declares 3 CPUs but no Ray node has more than 2"):
            list(ex.map(ray_helpers.refuse, [5], cpus=3))
    assert lines and lines[0].startswith(f"ray: joined {ray_head[0]}")
    assert not ray.is_initialized()

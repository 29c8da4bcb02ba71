"""The executor choice and the runner's remote path, without Ray (a thread pool stands in for it).

The real Ray cluster is in ``test_executor_ray.py``; here the runner's contract with any
executor that runs stages elsewhere: several stages at once, the lock and reasons kept,
the first error raised after the running stages are recorded, outputs checked.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib.util
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from lieskill import __version__
from lieskill.errors import ConfigError, PipelineError, TrainingError
from lieskill.pipeline import Workspace, build_stages, content_hash, run_stages
from lieskill.pipeline.executor import (
    Executor,
    Job,
    LocalExecutor,
    RayExecutor,
    make_executor,
    ray_address,
    require_ray,
)
from lieskill.pipeline.remote import RemoteResult, RemoteWork, execute
from lieskill.pipeline.runner import Stage
from lieskill.schemas.config import RunConfig, parse_config


@dataclass
class _ThreadJob(Job):
    name: str
    future: cf.Future[RemoteResult]

    def result(self) -> RemoteResult:
        return self.future.result()

    def describe(self) -> str:
        return "a thread"


class _ThreadExecutor(Executor):
    """Runs each remote stage's :func:`execute` in a thread; records the order of events."""

    remote = True
    name = "threads"

    def __init__(self, tamper: bool = False) -> None:
        self.pool = cf.ThreadPoolExecutor(2)
        self.events: list[str] = []
        self.tamper = tamper

    def submit(self, stage: Stage, inputs: dict[str, str]) -> Job:
        assert stage.remote is not None
        self.events.append(f"submit {stage.name}")
        outputs = [stage.rel(p) for p in stage.outputs]
        fut = self.pool.submit(execute, stage.remote, str(stage.root), inputs, outputs, __version__)
        return _ThreadJob(stage.name, fut)

    def wait_any(self, jobs: Sequence[Job]) -> Job:
        futures = {j.future: j for j in jobs if isinstance(j, _ThreadJob)}
        done, _ = cf.wait(futures, return_when=cf.FIRST_COMPLETED)
        job = futures[next(iter(done))]
        self.events.append(f"done {job.name}")
        if self.tamper and job.future.exception() is None:
            res = job.future.result()
            bad: cf.Future[RemoteResult] = cf.Future()
            bad.set_result(RemoteResult(res.lines, "elsewhere", res.seconds, dict.fromkeys(res.outputs, "0")))
            job.future = bad
        return job

    def close(self) -> None:
        self.pool.shutdown()


def _stages(root: Path, lines: list[str]) -> list[Stage]:
    ws = Workspace.open(root)
    return build_stages(ws, ws.config(), lines.append)


def _weights(root: Path) -> dict[str, str]:
    return {p.parent.name: content_hash(p) for p in sorted((root / "skills").glob("*/model.safetensors"))}


def test_make_executor_choices(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert isinstance(make_executor(None, None, RunConfig()), LocalExecutor)
    with pytest.raises(ConfigError, match=r"--executor: got 'dask'; allowed: local, ray"):
        make_executor("dask", None, RunConfig())
    with pytest.raises(ConfigError, match="--ray-address: only with the Ray executor"):
        make_executor("local", "127.0.0.1:6379", RunConfig())
    run = RunConfig.model_validate({"executor": "ray", "ray": {"address": "cfg:1", "num_cpus": 1}})
    if importlib.util.find_spec("ray") is not None:
        ex = make_executor(None, None, run)
        assert isinstance(ex, RayExecutor) and ex.address == "cfg:1" and ex.num_cpus == 1
    assert ray_address(None, run) == "cfg:1"
    monkeypatch.setenv("RAY_ADDRESS", "env:2")
    assert ray_address(None, run) == "env:2"
    assert ray_address("cli:3", run) == "cli:3"
    monkeypatch.setenv("RAY_ADDRESS", "  ")
    assert ray_address(None, RunConfig()) is None


def test_missing_ray_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "ray" else real(n, *a))
    with pytest.raises(ConfigError, match=r"--executor ray needs Ray.*pip install 'lieskill\[ray\]'"):
        require_ray("--executor ray")
    with pytest.raises(ConfigError, match="needs Ray"):
        make_executor("ray", None, RunConfig())


def test_bad_run_section_names_the_key() -> None:
    with pytest.raises(ConfigError, match=r"run\.executor"):
        parse_config({"skills": [{"name": "s"}], "run": {"executor": "slurm"}})
    with pytest.raises(ConfigError, match=r"run\.ray\.num_cpus"):
        parse_config({"skills": [{"name": "s"}], "run": {"ray": {"num_cpus": 0}}})


def test_run_section_changes_no_stage_key(door_ws: Path, fake_train: list[str]) -> None:
    lines: list[str] = []
    run_stages(_stages(door_ws, lines), door_ws / "lieskill.lock", lines.append)
    cfg = door_ws / "lieskill.yaml"
    data = yaml.safe_load(cfg.read_text())
    data["run"] = {"executor": "ray", "ray": {"num_cpus": 1, "max_retries": 1, "report_cpus": 2}}
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    lines.clear()
    out = run_stages(_stages(door_ws, lines), door_ws / "lieskill.lock", lines.append)
    assert not any(o.ran for o in out)
    assert all(line.endswith(": up to date") for line in lines)
    assert "run" not in Workspace.open(door_ws).config().model_dump()


def test_remote_stages_run_at_once_with_the_same_outputs(
    door_ws: Path, tmp_path: Path, fake_train: list[str]
) -> None:
    import shutil

    other = tmp_path / "other"
    shutil.copytree(door_ws, other)
    lines: list[str] = []
    local = run_stages(_stages(door_ws, lines), door_ws / "lieskill.lock", lines.append)
    ex = _ThreadExecutor()
    with ex:
        remote_lines: list[str] = []
        remote = run_stages(
            _stages(other, remote_lines), other / "lieskill.lock", remote_lines.append, executor=ex
        )
    assert [(o.name, o.ran, o.reasons) for o in remote] == [(o.name, o.ran, o.reasons) for o in local]
    # both skills were sent before either finished: they train at the same time
    assert ex.events[:2] == ["submit train:approach", "submit train:grasp_twist_pull"]
    assert _weights(other) == _weights(door_ws) and len(_weights(other)) == 2
    assert any(line.startswith("  train:approach: ran on ") for line in remote_lines)
    lock = json.loads((other / "lieskill.lock").read_text())["stages"]
    for name in ("train:approach", "train:grasp_twist_pull"):
        assert lock[name]["outputs"] == {k: content_hash(other / k) for k in lock[name]["outputs"]}
    again: list[str] = []
    with _ThreadExecutor() as ex2:
        second = run_stages(_stages(other, again), other / "lieskill.lock", again.append, executor=ex2)
    assert not any(o.ran for o in second)


def test_a_failed_remote_stage_lets_the_other_finish(
    door_ws: Path, fake_train: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    mod = sys.modules["lieskill.stages.train"]
    good = mod.train_skill  # type: ignore[attr-defined]

    def train_skill(data: Any, *a: Any, **kw: Any) -> Any:
        if data.name == "approach":
            raise TrainingError("skill approach: the demos do not reach a common target")
        return good(data, *a, **kw)

    monkeypatch.setattr(mod, "train_skill", train_skill)
    lines: list[str] = []
    with _ThreadExecutor() as ex, pytest.raises(TrainingError, match="common target"):
        run_stages(_stages(door_ws, lines), door_ws / "lieskill.lock", lines.append, executor=ex)
    lock = json.loads((door_ws / "lieskill.lock").read_text())["stages"]
    assert "train:grasp_twist_pull" in lock and "train:approach" not in lock
    assert (door_ws / "skills" / "grasp_twist_pull" / "model.safetensors").is_file()
    assert not (door_ws / "skills" / "approach").exists()


def test_outputs_seen_differently_are_not_recorded(door_ws: Path, fake_train: list[str]) -> None:
    lines: list[str] = []
    with _ThreadExecutor(tamper=True) as ex, pytest.raises(PipelineError, match="every node mounts"):
        run_stages(_stages(door_ws, lines), door_ws / "lieskill.lock", lines.append, executor=ex)
    lock = json.loads((door_ws / "lieskill.lock").read_text())["stages"]
    assert not any(name.startswith("train:") for name in lock)


def _work(root: Path) -> tuple[RemoteWork, dict[str, str], list[str]]:
    lines: list[str] = []
    run_stages(
        _stages(root, lines), root / "lieskill.lock", lines.append, only={"ingest", "prepare", "segment"}
    )
    st = next(s for s in _stages(root, lines) if s.name == "train:approach")
    assert st.remote is not None
    return st.remote, {st.rel(p): content_hash(p) for p in st.inputs()}, [st.rel(p) for p in st.outputs]


def test_execute_refuses_what_the_driver_does_not_see(
    door_ws: Path, tmp_path: Path, fake_train: list[str]
) -> None:
    work, inputs, outputs = _work(door_ws)
    with pytest.raises(PipelineError, match=r"the driver 0\.0\.0; install the same version"):
        execute(work, str(door_ws), inputs, outputs, "0.0.0")
    with pytest.raises(PipelineError, match=r"lieskill.yaml does not exist on the Ray node .*same path"):
        execute(work, str(tmp_path / "elsewhere"), inputs, outputs, __version__)
    stale = dict(inputs)
    key = sorted(stale)[0]
    stale[key] = "0" * 64
    with pytest.raises(PipelineError, match=f"the input {key} differs from the driver's"):
        execute(work, str(door_ws), stale, outputs, __version__)
    assert fake_train == []
    res = execute(work, str(door_ws), inputs, outputs, __version__)
    assert fake_train == ["approach"]
    assert res.outputs == {k: content_hash(door_ws / k) for k in outputs}
    assert any("train: skill approach done" in line for line in res.lines)


def test_local_map_runs_in_order_here() -> None:
    seen: list[int] = []

    def square(x: int) -> int:
        seen.append(x)
        return x * x

    assert list(LocalExecutor().map(square, [3, 1, 2])) == [9, 1, 4]
    assert seen == [3, 1, 2]

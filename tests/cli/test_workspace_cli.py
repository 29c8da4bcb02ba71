"""Workspace integrity from the command line (issue 11): the lock, stale temporaries, the
file system's refusals as one line, and ``--stage`` selection.

A stand-in train stage keeps these fast: it writes a model file with the shared atomic
writer (the real training's integrity is tested in tests/stages/train).
"""

from __future__ import annotations

import errno
import os
import shutil
import socket
import subprocess
import sys
import textwrap
import time
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from cli_helpers import run_cli as _cli

import lieskill
from lieskill import atomic
from lieskill.pipeline.examples import init_workspace
from lieskill.pipeline.wslock import BUSY_FILE
from lieskill.stages.trained import TrainSummary

SRC = str(Path(lieskill.__file__).resolve().parents[1])

# `lieskill ARGS` with the stand-in train stage; it records each training in calls.txt
# and, given a "started" and a "release" file, holds the workspace until released.
_DRIVER = textwrap.dedent(
    """
    import os, sys, time, types
    from pathlib import Path

    started, release, calls = (Path(p) if p != "-" else None for p in sys.argv[1:4])

    def train_skill(data, model, train, out_dir, progress=None, resume=True):
        with open(calls, "a") as f:
            f.write(f"{os.getpid()} {data.name} resume={resume}\\n")
        if started is not None:
            started.touch()
            deadline = time.monotonic() + 120
            while not release.exists() and time.monotonic() < deadline:
                time.sleep(0.02)
        from lieskill.atomic import atomic_directory
        from lieskill.stages.trained import TrainSummary
        with atomic_directory(out_dir) as tmp:
            (tmp / "model.safetensors").write_bytes(data.name.encode())
        return types.SimpleNamespace(summary=TrainSummary(skill=data.name), warnings=[])

    mod = types.ModuleType("lieskill.stages.train")
    mod.train_skill = train_skill
    sys.modules["lieskill.stages.train"] = mod
    from lieskill.cli import main
    main(sys.argv[4:])
    """
)


def _spawn(args: list[str], started: Path | None, release: Path | None, calls: Path, log: Path) -> Any:
    env = {**os.environ, "PYTHONPATH": SRC, "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-c", _DRIVER, str(started or "-"), str(release or "-"), str(calls), *args]
    return subprocess.Popen(cmd, stdout=log.open("w"), stderr=subprocess.STDOUT, env=env)


def _wait_for(predicate: Any, what: str, proc: Any = None) -> None:
    deadline = time.monotonic() + 180
    while not predicate():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the process ended (exit {proc.returncode}) before {what}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def door_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("door_integrity")
    init_workspace(root, "door", n_demos=2)
    cfg = root / "lieskill.yaml"
    data = yaml.safe_load(cfg.read_text())
    data["report"] = {"enabled": False}
    data["package"] = {"enabled": False}
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    return root


@pytest.fixture
def door_ws(door_template: Path, tmp_path: Path) -> Path:
    root = tmp_path / "ws"
    shutil.copytree(door_template, root)
    return root


@pytest.fixture
def stand_in_train(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[tuple[str, bool]]]:
    """The stand-in train stage in this process; yields (skill, resume) per training."""
    calls: list[tuple[str, bool]] = []

    def train_skill(
        data: Any, model: Any, train: Any, out_dir: Path, progress: Any = None, resume: bool = True
    ) -> types.SimpleNamespace:
        calls.append((data.name, resume))
        with atomic.atomic_directory(out_dir) as tmp:
            (tmp / "model.safetensors").write_bytes(data.name.encode() + train.model_dump_json().encode())
        return types.SimpleNamespace(summary=TrainSummary(skill=data.name), warnings=[])  # a TrainResult's

    mod = types.ModuleType("lieskill.stages.train")
    mod.train_skill = train_skill  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "lieskill.stages.train", mod)
    yield calls


# ------------------------------------------------------------------ item 6: the workspace lock
@pytest.mark.slow
def test_a_second_run_is_refused_naming_the_holder_and_waits_with_wait(
    door_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two `lieskill run WS` at once: the second says who holds the workspace and exits 75;
    with --wait it waits, then finds every stage up to date; every skill trained once."""
    started, release, calls = tmp_path / "started", tmp_path / "release", tmp_path / "calls.txt"
    a = _spawn(["run", str(door_ws)], started, release, calls, tmp_path / "a.log")
    try:
        _wait_for(started.exists, "the first run to reach training", a)
        for args in (["run"], ["train"], ["prepare"], ["segment"], ["train", "--force"]):
            code, out, err = _cli([*args, str(door_ws)], capsys)
            assert code == 75, (args, out, err)
            assert err.count("\n") == 1
            assert f"PID {a.pid} on {socket.gethostname()} (`lieskill run {door_ws}`) since" in err
            assert "--wait" in err
        code, _, err = _cli(["init", str(door_ws), "--force"], capsys)
        assert code == 75, err
        c = _spawn(["run", str(door_ws), "--wait"], None, None, calls, tmp_path / "c.log")
        try:
            _wait_for(
                lambda: "waiting for the workspace lock" in (tmp_path / "c.log").read_text(), "C to wait", c
            )
            assert f"PID {a.pid}" in (tmp_path / "c.log").read_text()
            release.touch()
            assert a.wait(timeout=180) == 0, (tmp_path / "a.log").read_text()
            assert c.wait(timeout=180) == 0, (tmp_path / "c.log").read_text()
        finally:
            c.kill()
    finally:
        release.touch()
        a.kill()
        a.wait()
    assert "0 of 5 stages ran" in (tmp_path / "c.log").read_text()
    trained = calls.read_text().splitlines()
    assert sorted(line.split()[1] for line in trained) == ["approach", "grasp_twist_pull"]
    assert {line.split()[0] for line in trained} == {str(a.pid)}


def test_a_killed_holders_lock_is_taken_over(
    door_ws: Path, capsys: pytest.CaptureFixture[str], stand_in_train: list[tuple[str, bool]]
) -> None:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    holder = f'{{"command": "lieskill run ws", "host": "{socket.gethostname()}", "pid": {proc.pid}, '
    holder += '"since": "2025-01-01T10:00:00"}\n'
    (door_ws / BUSY_FILE).write_text(holder)  # left by a killed run: its flock died with it
    code, out, err = _cli(["run", str(door_ws), "--stage", "ingest"], capsys)
    assert code == 0, err
    assert f"took over the workspace lock of PID {proc.pid}" in out
    assert (door_ws / BUSY_FILE).read_text() == ""  # released: no holder named


# ------------------------------------------------------------ item 5: stale temporaries
def test_the_next_run_cleans_dead_writers_temps_and_restores_a_lost_output(
    door_ws: Path, capsys: pytest.CaptureFixture[str], stand_in_train: list[tuple[str, bool]]
) -> None:
    code, _, err = _cli(["run", str(door_ws)], capsys)
    assert code == 0, err
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    dead = proc.pid
    # the states a kill left with the two-rename swap: store/ moved aside, temps everywhere
    os.rename(door_ws / "store", door_ws / f".store.old-{dead}-0a0a0a0a")
    litter = [
        door_ws / f".store.tmp-{dead}-1b1b1b1b",
        door_ws / "skills" / f".approach.tmp-{dead}",
        door_ws / "skills" / "approach" / f".checkpoint.tmp-{dead}-2c2c2c2c",
        door_ws / f".lieskill.lock.tmp-{dead}-3d3d3d3d",
    ]
    for p in litter:
        if "lock" in p.name:
            p.write_text("{")
        else:
            p.mkdir()
            (p / "payload.bin").write_bytes(b"x" * 10_000)
    live = door_ws / "skills" / f".approach.tmp-{os.getpid()}-4e4e4e4e"  # a live writer's: kept
    live.mkdir()
    code, out, err = _cli(["run", str(door_ws)], capsys)
    assert code == 0, err
    assert "restored store from a killed run's previous copy" in out
    assert "removed 4 temporary" in out
    assert "0 of 5 stages ran" in out  # the restored store is the recorded one
    assert not [p for p in litter if p.exists()] and live.is_dir()
    assert not [p for p in door_ws.iterdir() if atomic.parse_temp_name(p.name)]


# ------------------------------------------------- item 9: the file system's refusals
def test_full_disk_during_a_stage_is_one_line_and_leaves_nothing(
    door_ws: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    stand_in_train: list[tuple[str, bool]],
) -> None:
    code, _, err = _cli(["run", str(door_ws)], capsys)
    assert code == 0, err
    before = (door_ws / "skills" / "approach" / "model.safetensors").read_bytes()
    real = Path.write_bytes

    def full(self: Path, data: Any) -> int:
        if self.name == "model.safetensors":
            real(self, data[:3])  # half written, then the disk is full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    code, _, err = _cli(["train", str(door_ws), "--force"], capsys)
    assert code == 74, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "stage train:approach: skills/approach: cannot write: no space left on the device" in err
    assert "free some space" in err
    monkeypatch.undo()
    assert (door_ws / "skills" / "approach" / "model.safetensors").read_bytes() == before
    assert not [p for p in (door_ws / "skills").iterdir() if p.name.startswith(".")]


def _read_only(monkeypatch: pytest.MonkeyPatch, root: Path) -> None:
    """The workspace's file system refuses every write with EROFS (as a `mount -o ro` would)."""
    real_open, real_mkdir = os.open, os.mkdir
    inside = str(root)

    def ro_open(path: Any, flags: int, *a: Any, **k: Any) -> int:
        if str(path).startswith(inside) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real_open(path, flags, *a, **k)

    def ro_mkdir(path: Any, *a: Any, **k: Any) -> None:
        if str(path).startswith(inside):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        real_mkdir(path, *a, **k)

    monkeypatch.setattr(os, "open", ro_open)
    monkeypatch.setattr(os, "mkdir", ro_mkdir)


def test_read_only_workspace_is_one_line_not_a_bug(
    door_ws: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    stand_in_train: list[tuple[str, bool]],
) -> None:
    code, _, err = _cli(["run", str(door_ws), "--stage", "ingest"], capsys)
    assert code == 0, err
    _read_only(monkeypatch, door_ws)
    # what is up to date is still reported (a read-only workspace can be inspected) ...
    code, out, err = _cli(["run", str(door_ws), "--stage", "ingest"], capsys)
    assert code == 0 and "ingest: up to date" in out, err
    # ... and what must be written fails with the path and the fix
    code, out, err = _cli(["run", str(door_ws)], capsys)
    assert code == 74, err
    assert err.count("\n") == 1
    assert "stage prepare: prepared: cannot write: the file system is read-only" in err
    assert "remount it read-write" in err


def test_really_read_only_workspace(
    door_ws: Path, capsys: pytest.CaptureFixture[str], stand_in_train: list[tuple[str, bool]]
) -> None:
    """The same with a real read-only folder (chmod), where this user's writes obey it."""
    code, _, err = _cli(["run", str(door_ws), "--stage", "ingest"], capsys)
    assert code == 0, err
    modes = {p: p.stat().st_mode for p in [door_ws, *door_ws.rglob("*")] if not p.is_symlink()}
    for p in [door_ws, *door_ws.rglob("*")]:
        if p.is_dir() and not p.is_symlink():
            p.chmod(0o555)
    try:
        try:
            (door_ws / ".probe").write_text("x")
        except PermissionError:
            pass
        else:
            (door_ws / ".probe").unlink()
            pytest.skip("this user writes into a 0555 folder (root or CAP_DAC_OVERRIDE); see the EROFS test")
        code, _, err = _cli(["run", str(door_ws)], capsys)
        assert code == 74, err
        assert err.count("\n") == 1
        assert "stage prepare: prepared: permission denied" in err
    finally:
        for p, mode in modes.items():
            p.chmod(mode)
    assert not [p for p in door_ws.iterdir() if atomic.parse_temp_name(p.name)]


def test_a_symlink_loop_in_sources_is_named(door_ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = door_ws / "sources"
    (src / "a.bag").symlink_to("b.bag")
    (src / "b.bag").symlink_to("a.bag")
    code, _, err = _cli(["run", str(door_ws)], capsys)
    assert code == 3, err
    assert err.count("\n") == 1
    assert "a.bag is a symbolic link loop" in err and "remove the link" in err
    (src / "a.bag").unlink()
    (src / "b.bag").unlink()
    (src / "c.bag").symlink_to("gone.bag")
    code, _, err = _cli(["run", str(door_ws)], capsys)
    assert code == 3 and "c.bag is a symbolic link to gone.bag, which does not exist" in err


def test_a_full_disk_when_creating_the_workspace_lock(
    door_ws: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    real_open = os.open

    def full(path: Any, flags: int, *a: Any, **k: Any) -> int:
        if str(path).endswith(BUSY_FILE):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_open(path, flags, *a, **k)

    monkeypatch.setattr(os, "open", full)
    code, _, err = _cli(["run", str(door_ws)], capsys)
    assert code == 74 and f"workspace lock: {BUSY_FILE}: cannot write: no space left" in err


# --------------------------------------------------------------- item 14: --stage selection
def test_unknown_stage_is_an_error_listing_the_stages(
    door_ws: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _cli(["run", str(door_ws), "--stage", "bogus"], capsys)
    assert code == 2 and "stages ran" not in out
    assert err.count("\n") == 1
    assert "no stage 'bogus'" in err
    assert "ingest, prepare, segment, train:approach, train:grasp_twist_pull" in err
    code, _, err = _cli(["run", str(door_ws), "--stage", "report"], capsys)
    assert code == 2 and "report.enabled: false" in err
    code, _, err = _cli(["train", str(door_ws), "--skill", "bogus"], capsys)
    assert code == 2 and "no stage 'train:bogus'" in err


def test_stage_groups_select_every_skills_stage(door_template: Path, tmp_path: Path, capsys: Any) -> None:
    root = tmp_path / "full"
    shutil.copytree(door_template, root)
    cfg = root / "lieskill.yaml"
    data = yaml.safe_load(cfg.read_text())
    del data["report"], data["package"]
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    # report and package select their stages (which then want the trained skills first)
    for group, first in (("report", "report:approach"), ("package", "package:approach")):
        code, out, err = _cli(["run", str(root), "--stage", group], capsys)
        assert code == 7, (out, err)
        assert f"stage {first}: input skills/approach does not exist" in err
    code, out, err = _cli(["run", str(root), "--stage", "ingest", "--stage", "prepare"], capsys)
    assert code == 0 and "2 of 2 stages ran" in out, err


# ------------------------------------------------------------ item 7: --force starts fresh
def test_force_trains_fresh_and_a_plain_run_may_resume(
    door_ws: Path, capsys: pytest.CaptureFixture[str], stand_in_train: list[tuple[str, bool]]
) -> None:
    code, _, err = _cli(["run", str(door_ws)], capsys)
    assert code == 0, err
    code, _, err = _cli(["train", str(door_ws), "--skill", "approach", "--force"], capsys)
    assert code == 0, err
    assert stand_in_train == [("approach", True), ("grasp_twist_pull", True), ("approach", False)]

"""Train stage integrity (issue 11): a checkpoint resumes only its own run, the output swap
survives a SIGKILL at any step, a full disk leaves the previous checkpoint and no temporary."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from lieskill import atomic
from lieskill.schemas.skill import ModelConfig, TrainConfig
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import train_skill
from lieskill.stages.train.loop import MODEL_FILE, run_key


def _sha(path: Path) -> str:
    return hashlib.sha256((path / MODEL_FILE).read_bytes()).hexdigest()


def _summary(path: Path) -> dict[str, Any]:
    out: dict[str, Any] = json.loads((path / "train_summary.json").read_text())
    return out


class _KillError(Exception):
    pass


def _kill_at(epoch: int) -> Any:
    def cb(m: dict[str, float]) -> None:
        if m["epoch"] == epoch:
            raise _KillError

    return cb


# ---------------------------------------------------- item 7: a checkpoint resumes only its run
def test_fewer_epochs_after_a_longer_run_train_that_run_not_the_longer_one(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    """The issue's 10/6 case: epochs 10 then 6 in one folder gives the 6-epoch weights."""
    ten, six = tiny_train.model_copy(update={"epochs": 10}), tiny_train.model_copy(update={"epochs": 6})
    train_skill(r2_data, tiny_model, six, tmp_path / "fresh6")
    out = tmp_path / "skill"
    train_skill(r2_data, tiny_model, ten, out)
    res = train_skill(r2_data, tiny_model, six, out)
    assert res.summary.resumed_from_epoch is None
    assert res.summary.epochs_run == 6 and _summary(out)["epochs_run"] == 6
    assert _sha(out) == _sha(tmp_path / "fresh6")
    # an interrupted 10-epoch run is not continued as a 6-epoch one either
    with pytest.raises(_KillError):
        train_skill(r2_data, tiny_model, ten, tmp_path / "k", callback=_kill_at(5))
    res = train_skill(r2_data, tiny_model, six, tmp_path / "k")
    assert res.summary.resumed_from_epoch is None and _sha(tmp_path / "k") == _sha(tmp_path / "fresh6")
    assert run_key(r2_data, tiny_model, ten) != run_key(r2_data, tiny_model, six)
    every = tiny_train.model_copy(update={"checkpoint_every": 3})
    assert run_key(r2_data, tiny_model, every) == run_key(r2_data, tiny_model, tiny_train)


def test_a_time_budget_run_is_never_extended(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    """With max_seconds, training again in the same folder (`train --force`) ran 1 → 2 → 3 epochs."""
    budget = tiny_train.model_copy(update={"epochs": 1000, "max_seconds": 1e-6, "checkpoint_every": 1})
    out = tmp_path / "skill"
    for _ in range(3):
        res = train_skill(r2_data, tiny_model, budget, out)
        assert res.summary.epochs_run == 1 and res.summary.stop_reason == "max_seconds"
        assert res.summary.resumed_from_epoch is None
    assert not (out / "checkpoint").exists()  # a finished run keeps no checkpoint


def test_resume_false_starts_fresh_from_an_interrupted_run(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    """`--force` starts fresh; a plain run after a kill resumes bit-identically."""
    train_skill(r2_data, tiny_model, tiny_train, tmp_path / "full")
    for resume, resumed_from in ((False, None), (True, 2)):
        out = tmp_path / f"resume-{resume}"
        with pytest.raises(_KillError):
            train_skill(r2_data, tiny_model, tiny_train, out, callback=_kill_at(3))
        res = train_skill(r2_data, tiny_model, tiny_train, out, resume=resume)
        assert res.summary.resumed_from_epoch == resumed_from
        assert _sha(out) == _sha(tmp_path / "full")


# ------------------------------------------ item 5: SIGKILL at every step of the output swap
_SWAP_CHILD = """
import os, shutil, signal, sys
from pathlib import Path
sys.path.insert(0, {here!r})
from train_data import r2_skill
import lieskill.atomic as A
import lieskill.stages.train.loop as L
from lieskill.schemas.skill import ModelConfig, TrainConfig

kill_at, steps, active = int(sys.argv[1]), 0, False

def step():
    global steps
    if active:
        steps += 1
        if steps == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)

for mod, name in ((os, "rename"), (os, "replace"), (shutil, "rmtree")):
    orig = getattr(mod, name)
    setattr(mod, name, lambda *a, _o=orig, **k: (step(), _o(*a, **k))[1])
if A._EXCHANGE is not None:
    ex = A._EXCHANGE
    A._EXCHANGE = lambda a, b: (step(), ex(a, b))[1]
write = L._write_outputs

def watched(*a, **k):
    global active
    active = True
    write(*a, **k)
    active = False

L._write_outputs = watched
L.train_skill(r2_skill(), ModelConfig.model_validate_json({model!r}),
              TrainConfig.model_validate_json({train!r}), Path({out!r}))
print(steps)
"""


@pytest.mark.slow
def test_sigkill_during_the_output_swap_keeps_a_whole_skill(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    """The old two-rename swap left skills/<name>/ missing (the finished model in a temp)."""
    first = tiny_train
    second = tiny_train.model_copy(update={"lr": 1e-2})
    base = tmp_path / "base"  # the old output: a model and an interrupted run's checkpoint
    train_skill(r2_data, tiny_model, first, base)
    with pytest.raises(_KillError):
        train_skill(r2_data, tiny_model, second, base, callback=_kill_at(3))
    train_skill(r2_data, tiny_model, second, tmp_path / "second")
    old, new = _sha(base), _sha(tmp_path / "second")

    def child(out: Path, kill_at: int) -> subprocess.CompletedProcess[str]:
        code = _SWAP_CHILD.format(
            here=str(Path(__file__).parent),
            model=tiny_model.model_dump_json(),
            train=second.model_dump_json(),
            out=str(out),
        )
        return subprocess.run(
            [sys.executable, "-c", code, str(kill_at)],
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )

    dry = tmp_path / "dry" / "skill"
    shutil.copytree(base, dry)
    done = child(dry, 0)
    assert done.returncode == 0, done.stderr[-2000:]
    n_steps = int(done.stdout.split()[-1])
    assert n_steps >= 1 and _sha(dry) == new
    for k in range(1, n_steps + 1):
        out = tmp_path / f"kill-{k}" / "skill"
        shutil.copytree(base, out)
        killed = child(out, k)
        assert killed.returncode == -signal.SIGKILL, (k, killed.stderr[-2000:])
        assert _sha(out) in (old, new), k  # never missing, never mixed
        if _sha(out) == old:
            assert (out / "checkpoint" / "state.json").is_file(), k  # the resumable state stays
        atomic.clean_stale_temps(out.parent)
        assert sorted(p.name for p in out.parent.iterdir()) == ["skill"], k
        train_skill(r2_data, tiny_model, second, out)
        assert _sha(out) == new, k


# ------------------------------------------------ item 9: a full disk while checkpointing
def test_full_disk_while_checkpointing_keeps_the_previous_checkpoint(
    tmp_path: Path,
    r2_data: SkillData,
    tiny_model: ModelConfig,
    tiny_train: TrainConfig,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    out = tmp_path / "skill"
    with pytest.raises(_KillError):
        train_skill(r2_data, tiny_model, tiny_train, out, callback=_kill_at(3))
    ck = out / "checkpoint"
    before = {p.name: p.read_bytes() for p in ck.iterdir()}
    real = Path.write_text

    def full(self: Path, data: str, *a: Any, **k: Any) -> int:
        if self.name == "state.json":
            real(self, data[: len(data) // 2], *a, **k)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, data, *a, **k)

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(OSError) as info:
        train_skill(r2_data, tiny_model, tiny_train, out)
    assert info.value.errno == errno.ENOSPC
    assert atomic.target_of(Path(info.value.filename)) == ck
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in ck.iterdir()} == before
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint"]  # no .checkpoint.tmp-* left
    res = train_skill(r2_data, tiny_model, tiny_train, out)
    assert res.summary.resumed_from_epoch == 2

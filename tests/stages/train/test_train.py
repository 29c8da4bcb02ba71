"""Train stage: loss goes down, determinism, resume, best-on-validation, outputs, bad inputs."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from rich.console import Console
from rich.progress import Progress
from train_data import r2_skill

from lieskill.errors import ConfigError, TrainingError
from lieskill.schemas.skill import ModelConfig, PrimitiveConfig, TrainConfig
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import build_field_spec, load_trained, split_demos, train_skill
from lieskill.stages.train.loop import MODEL_FILE, scheduled_lr
from lieskill.stages.train.spec import AUTO_POSITION_FRACTION
from lieskill.stages.trained import TrainSummary


def _cfg(**kw: object) -> TrainConfig:
    """A TrainConfig for tiny tests: one pass over the data per epoch, no model selection."""
    return TrainConfig(**{"epoch_samples": None, "candidates": [], **kw})  # type: ignore[arg-type]


def _sha(path: Path) -> str:
    return hashlib.sha256((path / MODEL_FILE).read_bytes()).hexdigest()


def _metrics(path: Path) -> list[dict[str, float]]:
    return [json.loads(line) for line in (path / "metrics.jsonl").read_text().splitlines()]


def test_training_reduces_validation_loss_and_writes_outputs(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    # the velocity regression alone, so that the saved validation loss can be recomputed below
    tiny_train = tiny_train.model_copy(update={"trajectory_weight": 0.0})
    out = tmp_path / "skill"
    with Progress(console=Console(file=open(tmp_path / "p.txt", "w"), force_terminal=False)) as p:
        res = train_skill(r2_data, tiny_model, tiny_train, out, progress=p)
    m = _metrics(out)
    assert [r["epoch"] for r in m] == list(range(1, 7))
    assert set(m[0]) == {"epoch", "train_loss", "val_loss", "lr", "seconds"}
    assert min(r["val_loss"] for r in m) < 0.85 * res.summary.initial_val_loss
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary == res.summary.to_json()
    # the typed summary writes what earlier versions wrote: unknowns as null, no selection keys
    assert summary["resumed_from_epoch"] is None and "candidates" not in summary
    assert TrainSummary.model_validate(summary).to_json() == summary
    assert summary["stop_reason"] == "epochs" and summary["epochs_run"] == 6
    assert summary["n_train_demos"] == 4 and summary["n_val_demos"] == 2
    assert summary["param_count"] > 0 and summary["seed"] == 0
    # best-on-validation is what is saved
    best = min(m, key=lambda r: r["val_loss"])
    assert summary["best_epoch"] == best["epoch"]
    assert summary["best_val_loss"] == pytest.approx(best["val_loss"])
    # loads back, float32, identical outputs to a recomputation of the saved val loss
    spec, net = load_trained(out)
    assert spec.to_dict() == res.spec.to_dict()
    assert all(p.dtype == torch.float32 for p in net.parameters())
    _, val, _ = split_demos(r2_data, tiny_train)
    sel = np.isin(r2_data.demo_index, val)
    y = torch.tensor(r2_data.states[sel], dtype=torch.float32)
    v = torch.tensor(r2_data.velocities[sel], dtype=torch.float32)
    with torch.no_grad():
        err = (v - net(y)) / net.scale
        loss = float((err * err).sum(-1).mean())
    assert loss == pytest.approx(summary["best_val_loss"], rel=1e-4)
    _, net2 = load_trained(out)
    with torch.no_grad():
        assert torch.equal(net(y), net2(y))
    assert not list(tmp_path.glob(".skill.*"))  # no temp folders left


def test_best_checkpoint_not_last(tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig) -> None:
    """With a huge learning rate the loss jumps around; the saved model is the best epoch's."""
    cfg = _cfg(epochs=6, batch_size=32, lr=0.3, patience=50, threads=1, trajectory_weight=0.0)
    out = tmp_path / "s"
    train_skill(r2_data, tiny_model, cfg, out)
    m = _metrics(out)
    best = min(m, key=lambda r: r["val_loss"])
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["best_epoch"] == best["epoch"]
    _, net = load_trained(out)
    _, val, _ = split_demos(r2_data, cfg)
    sel = np.isin(r2_data.demo_index, val)
    y = torch.tensor(r2_data.states[sel], dtype=torch.float32)
    v = torch.tensor(r2_data.velocities[sel], dtype=torch.float32)
    with torch.no_grad():
        err = (v - net(y)) / net.scale
    assert float((err * err).sum(-1).mean()) == pytest.approx(best["val_loss"], rel=1e-4)


def test_deterministic(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    train_skill(r2_data, tiny_model, tiny_train, tmp_path / "a")
    train_skill(r2_data, tiny_model, tiny_train, tmp_path / "b")
    assert _sha(tmp_path / "a") == _sha(tmp_path / "b")
    other = tiny_train.model_copy(update={"seed": 1})
    train_skill(r2_data, tiny_model, other, tmp_path / "c")
    assert _sha(tmp_path / "a") != _sha(tmp_path / "c")


class _KillError(Exception):
    pass


def test_resume_after_interruption_gives_identical_weights(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    train_skill(r2_data, tiny_model, tiny_train, tmp_path / "full")

    def kill_after_3(m: dict[str, float]) -> None:
        if m["epoch"] == 3:  # checkpoint_every=2: the last checkpoint is epoch 2
            raise _KillError

    out = tmp_path / "resumed"
    with pytest.raises(_KillError):
        train_skill(r2_data, tiny_model, tiny_train, out, callback=kill_after_3)
    assert (out / "checkpoint" / "state.json").exists() and not (out / MODEL_FILE).exists()
    res = train_skill(r2_data, tiny_model, tiny_train, out)
    assert res.summary.resumed_from_epoch == 2
    assert _sha(out) == _sha(tmp_path / "full")
    full, resumed = _metrics(tmp_path / "full"), _metrics(out)
    assert [r["val_loss"] for r in full] == [r["val_loss"] for r in resumed]
    # a checkpoint of another configuration is not resumed
    res2 = train_skill(r2_data, tiny_model, tiny_train.model_copy(update={"lr": 1e-3}), out)
    assert res2.summary.resumed_from_epoch is None


def test_few_demos_validate_on_train_with_warning(tmp_path: Path, tiny_model: ModelConfig) -> None:
    data = r2_skill(n_demos=2)
    cfg = _cfg(epochs=1, batch_size=64, threads=1)
    res = train_skill(data, tiny_model, cfg, tmp_path / "s")
    assert res.summary.val_is_train and any("2 demonstration" in w for w in res.warnings)


def test_plateau_stops(tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig) -> None:
    cfg = _cfg(epochs=50, batch_size=64, lr=1e-9, patience=2, min_delta=0.5, threads=1)
    res = train_skill(r2_data, tiny_model, cfg, tmp_path / "s")
    assert (
        res.summary.stop_reason == "plateau" and res.summary.epochs_run == 3
    )  # 1 improvement + 2 flat


def test_field_spec_scale_and_plane(r2_data: SkillData) -> None:
    spec = build_field_spec(r2_data, ModelConfig(group="r2"))
    d = np.abs(r2_data.states).sum(1)
    # auto: a quarter of the 90th percentile of the samples' L1 distance to the target
    assert AUTO_POSITION_FRACTION == 0.25
    assert spec.scale == [pytest.approx(0.25 * float(np.percentile(d, 90)))] * 2
    assert spec.layout == [["pos", 2]]
    fixed = build_field_spec(r2_data, ModelConfig(group="r2", length_scale=0.5))
    assert fixed.scale == [0.5, 0.5]
    # a limit cycle on R²: circle of radius 0.2 about the target
    th = np.linspace(0, 4 * np.pi, 200)
    cyc = r2_skill(n_demos=1)
    cyc.states = 0.2 * np.stack([np.cos(th), np.sin(th)], 1)
    cyc.velocities = 0.2 * np.stack([-np.sin(th), np.cos(th)], 1)
    cyc.demo_index = np.zeros(200, dtype=np.int64)
    spec = build_field_spec(cyc, ModelConfig(group="r2", primitive=PrimitiveConfig(kind="limit_cycle")))
    assert spec.plane is not None and spec.plane["direction"] == 1
    r = np.asarray(spec.plane["radii"]) * spec.scale[0]
    assert r == pytest.approx([0.2, 0.2], rel=0.05)


def test_bad_inputs(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    empty = r2_skill(n_demos=1)
    empty.states = np.zeros((0, 2))
    empty.velocities = np.zeros((0, 2))
    empty.demo_index = np.zeros(0, dtype=np.int64)
    with pytest.raises(TrainingError, match="no training samples"):
        train_skill(empty, tiny_model, tiny_train, tmp_path / "e")
    nan = r2_skill()
    nan.velocities[7, 1] = np.nan
    with pytest.raises(TrainingError, match=r"non-finite velocities.*sample 7.*demo_0"):
        train_skill(nan, tiny_model, tiny_train, tmp_path / "n")
    bad_group = r2_skill()
    bad_group.group = "se4"
    with pytest.raises(ConfigError, match="'se4'"):
        train_skill(bad_group, tiny_model, tiny_train, tmp_path / "g")
    with pytest.raises(ConfigError, match=r"model\.group is 'se3'"):
        build_field_spec(r2_data, ModelConfig(group="se3"))
    assert not (tmp_path / "e").exists() and not (tmp_path / "n").exists()


_CHILD = """
import os, signal, sys
from pathlib import Path
sys.path.insert(0, {here!r})
from train_data import r2_skill
from lieskill.schemas.skill import ModelConfig, TrainConfig
from lieskill.stages.train import train_skill

def kill(m):
    if m["epoch"] == 3:
        os.kill(os.getpid(), signal.SIGKILL)

train_skill(r2_skill(), ModelConfig.model_validate_json({model!r}),
            TrainConfig.model_validate_json({train!r}), Path({out!r}), callback=kill)
"""


def test_resume_after_sigkill(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    """A training process killed with SIGKILL continues from its checkpoint to the same weights."""
    import subprocess
    import sys

    out = tmp_path / "killed"
    code = _CHILD.format(
        here=str(Path(__file__).parent),
        model=tiny_model.model_dump_json(),
        train=tiny_train.model_dump_json(),
        out=str(out),
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    assert proc.returncode == -9, proc.stderr.decode()[-2000:]
    assert (out / "checkpoint" / "state.json").exists() and not (out / MODEL_FILE).exists()
    res = train_skill(r2_data, tiny_model, tiny_train, out)
    assert res.summary.resumed_from_epoch == 2
    train_skill(r2_data, tiny_model, tiny_train, tmp_path / "full")
    assert _sha(out) == _sha(tmp_path / "full")


def test_scheduled_lr_cosine_over_epochs_and_wall_time() -> None:
    const = _cfg(epochs=10, lr=1e-3)
    assert scheduled_lr(const, 7, 100.0) == 1e-3
    cos = _cfg(epochs=10, lr=1e-3, lr_schedule="cosine", lr_final_factor=0.1)
    rates = [scheduled_lr(cos, e, 0.0) for e in range(11)]
    assert rates[0] == pytest.approx(1e-3) and rates[10] == pytest.approx(1e-4)
    assert rates[5] == pytest.approx(0.55e-3)
    assert all(a > b for a, b in itertools.pairwise(rates))
    # a wall budget that ends the run before the epochs drives the schedule
    timed = cos.model_copy(update={"epochs": 1000, "max_seconds": 20.0})
    assert scheduled_lr(timed, 1, 10.0) == pytest.approx(0.55e-3)
    assert scheduled_lr(timed, 2, 30.0) == pytest.approx(1e-4)  # past the budget: the floor


def test_cosine_schedule_trains_deterministically_and_resumes(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    cfg = tiny_train.model_copy(update={"lr_schedule": "cosine", "lr_final_factor": 0.1})
    train_skill(r2_data, tiny_model, cfg, tmp_path / "full")
    lrs = [m["lr"] for m in _metrics(tmp_path / "full")]
    assert lrs[0] == pytest.approx(cfg.lr)
    assert lrs == sorted(lrs, reverse=True) and lrs[-1] < 0.2 * cfg.lr

    def kill_after_3(m: dict[str, float]) -> None:
        if m["epoch"] == 3:
            raise _KillError

    out = tmp_path / "resumed"
    with pytest.raises(_KillError):
        train_skill(r2_data, tiny_model, cfg, out, callback=kill_after_3)
    res = train_skill(r2_data, tiny_model, cfg, out)
    assert res.summary.resumed_from_epoch == 2
    assert _sha(out) == _sha(tmp_path / "full")
    # the schedule's horizon shapes the weights: another epoch count does not resume
    res2 = train_skill(r2_data, tiny_model, cfg.model_copy(update={"epochs": 12}), out)
    assert res2.summary.resumed_from_epoch is None



def test_trajectory_objective_saves_its_best_validation_epoch(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    from lieskill.stages.train.loop import _objectives, _val_limit

    tiny_train = tiny_train.model_copy(update={"trajectory_weight": 1.0})
    out = tmp_path / "t"
    res = train_skill(r2_data, tiny_model, tiny_train, out)
    m = _metrics(out)
    best = min(m, key=lambda r: r["val_loss"])
    assert res.summary.best_epoch == best["epoch"]
    assert min(r["val_loss"] for r in m) < res.summary.initial_val_loss
    spec, net = load_trained(out)
    tr, val, _ = split_demos(r2_data, tiny_train)
    tr_idx = np.flatnonzero(np.isin(r2_data.demo_index, tr))
    val_idx = np.flatnonzero(np.isin(r2_data.demo_index, val))
    _, obj_val = _objectives(net, r2_data, spec, tiny_train, tr_idx, val_idx)
    assert obj_val.windows is not None
    assert obj_val.evaluate(net, _val_limit(obj_val, tiny_train)) == pytest.approx(best["val_loss"], rel=1e-4)


def test_model_selection_keeps_the_most_faithful_candidate(
    tmp_path: Path, r2_data: SkillData, tiny_model: ModelConfig, tiny_train: TrainConfig
) -> None:
    from lieskill.schemas.skill import TrainCandidate
    from lieskill.stages.train.select import SELECTION_FILE, validation_fidelity, verdict_score

    cfg = tiny_train.model_copy(
        update={"candidates": [TrainCandidate(trajectory_weight=0.0), TrainCandidate(seed=3, lr=1e-6)]}
    )
    out = tmp_path / "sel"
    res = train_skill(r2_data, tiny_model, cfg, out)
    sel = json.loads((out / SELECTION_FILE).read_text())
    scores = [c["score"] for c in sel["candidates"]]
    keys = [(c["score"], c["dtw_score"], c["index"]) for c in sel["candidates"]]
    assert len(scores) == 3 and sel["selected"] == min(range(3), key=keys.__getitem__)
    assert sel["candidates"][1]["overrides"] == {"trajectory_weight": 0.0}
    for c in sel["candidates"]:  # every figure per block; the score counts the failed ones
        assert set(c["figures"]) == set(c["ratios"])
        for block, figs in c["figures"].items():
            assert set(figs) == {"dtw", "dtw_worst", "frechet", "end", "duration"}
            assert figs["dtw"] == c["ratios"][block]
        # a start of the workspace box that has not arrived within 2× the longest demo: one more
        assert 0.0 <= c["converged"] <= 1.0
        assert c["score"] == pytest.approx(verdict_score(c["figures"]) + (c["converged"] < 1.0))
        assert c["dtw_score"] == pytest.approx(sum(c["ratios"].values()))
    assert res.summary.selected_candidate == sel["selected"]
    # a learning rate of 1e-6 barely moves the weights: it is never the most faithful
    assert sel["selected"] != 2
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["selected_candidate"] == sel["selected"] and len(summary["candidates"]) == 3
    # the saved model is the selected candidate's: its score recomputes
    _, net = load_trained(out)
    _, val, _ = split_demos(r2_data, cfg)
    kept = scores[sel["selected"]]
    assert validation_fidelity(net, r2_data, val).score == pytest.approx(kept, rel=1e-5, abs=1e-9)
    assert not list(tmp_path.glob(".sel.candidate-*"))  # candidates' folders removed


def test_train_summary_reads_an_old_file_and_refuses_a_broken_one(tmp_path: Path) -> None:
    """The summary is typed: keys of an earlier version default, a broken file names itself."""
    from lieskill.errors import InputError
    from lieskill.stages.trained import TrainedSkillDir

    folder = TrainedSkillDir(tmp_path)
    folder.summary.write_text(json.dumps({"best_epoch": 3, "epochs_run": 5, "seed": 1, "later_key": 1}))
    old = folder.read_summary()
    assert (old.best_epoch, old.epochs_run, old.seed) == (3, 5, 1)
    assert old.start_ramp.tau_s == 0.0 and old.candidates is None and old.warnings == []
    folder.summary.write_text(json.dumps({"best_epoch": "three"}))
    with pytest.raises(InputError, match=r"train_summary\.json: cannot read the train summary"):
        folder.read_summary()
    folder.summary.unlink()
    with pytest.raises(InputError, match="re-run `lieskill train`"):
        folder.read_summary()


@pytest.mark.parametrize(
    ("primitive", "names"),
    [
        ("tanh", {"dtw", "dtw_worst", "frechet", "end", "duration"}),
        ("limit_cycle", {"dtw", "dtw_worst", "frechet"}),
    ],
)
def test_validation_fidelity_records_the_figures_of_the_primitive(primitive: str, names: set[str]) -> None:
    """Point attractors record every path figure; a cycle (no end, no arrival) DTW and Fréchet."""
    from lieskill.schemas.skill import PrimitiveConfig
    from lieskill.skill import StableVectorField
    from lieskill.stages.train.select import validation_fidelity, verdict_score
    from lieskill.stages.train.spec import build_field_spec

    th = np.linspace(0, 4 * np.pi, 120)
    states = [r * np.stack([np.cos(th), np.sin(th)], 1) for r in (0.19, 0.2, 0.21)]
    vels = [r * np.stack([-np.sin(th), np.cos(th)], 1) * 2.0 for r in (0.19, 0.2, 0.21)]
    data = SkillData.from_demos("loop", "r2", np.zeros(2), states, vels, float(th[1] - th[0]) / 2.0)
    prim = PrimitiveConfig(kind=primitive, hidden=[8], omega_hidden=[8])  # type: ignore[arg-type]
    model = ModelConfig(group="r2", flow={"hidden": [8], "steps": 2}, primitive=prim)  # type: ignore[arg-type]
    torch.manual_seed(0)
    net = StableVectorField(build_field_spec(data, model)).eval()
    fit = validation_fidelity(net, data, [0, 1, 2])
    assert set(fit.figures) == {"pos"} and set(fit.figures["pos"]) == names
    assert fit.dtw_score == fit.ratios["pos"] == fit.figures["pos"]["dtw"] > 0
    assert fit.score == verdict_score(fit.figures) + (fit.converged < 1.0)
    assert fit.score >= min(1.0, math.log2(max(fit.ratios["pos"], 1.0)))

"""Planning a sweep's trials, their metrics, the best stable trial, table, plot and suggestion.

Running the trials with Ray Tune is in ``test_executor_ray.py`` (a real Ray cluster).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from lieskill.errors import ConfigError
from lieskill.pipeline import Workspace
from lieskill.pipeline.sweep import (
    Trial,
    TrialRow,
    _best,
    format_table,
    plan_trials,
    trial_metrics,
    write_plot,
    write_suggestion,
    write_table,
)
from lieskill.schemas.config import parse_config
from lieskill.schemas.sweep import SweepFile
from lieskill.stages.reported import SkillReport


def _sweep(**kw: object) -> SweepFile:
    return SweepFile.model_validate(kw)


def test_grid_is_the_product_in_file_order(door_ws: Path) -> None:
    cfg = Workspace.open(door_ws).config()
    sweep = _sweep(params={"train.lr": [0.001, 0.01], "model.flow.hidden": [[8], [16, 16]]})
    trials = plan_trials(sweep, cfg, "approach", "sweep.yaml")
    assert [t.overrides for t in trials] == [
        {"train.lr": 0.001, "model.flow.hidden": [8]},
        {"train.lr": 0.001, "model.flow.hidden": [16, 16]},
        {"train.lr": 0.01, "model.flow.hidden": [8]},
        {"train.lr": 0.01, "model.flow.hidden": [16, 16]},
    ]
    got = parse_config(trials[3].config)
    assert got.skill("approach").train.lr == 0.01 and got.skill("approach").model.flow.hidden == [16, 16]
    # the other skill and the base config are untouched
    assert got.skill("grasp_twist_pull").train == cfg.skill("grasp_twist_pull").train
    assert cfg.skill("approach").train.lr != 0.01 or cfg.skill("approach").model.flow.hidden != [16, 16]
    assert trials[1].label() == "train.lr=0.001, model.flow.hidden=[16, 16]"


def test_random_search_is_seeded_and_in_range(door_ws: Path) -> None:
    cfg = Workspace.open(door_ws).config()
    spec = {
        "search": "random",
        "samples": 6,
        "seed": 7,
        "params": {
            "train.seed": {"randint": [0, 3]},
            "train.lr": {"loguniform": [1e-4, 1e-2]},
            "train.weight_decay": {"uniform": [0.0, 0.5]},
            "model.flow.steps": [2, 3],
        },
    }
    a = plan_trials(_sweep(**spec), cfg, "approach", "s")
    b = plan_trials(_sweep(**spec), cfg, "approach", "s")
    assert [t.overrides for t in a] == [t.overrides for t in b] and len(a) == 6
    c = plan_trials(_sweep(**{**spec, "seed": 8}), cfg, "approach", "s")
    assert [t.overrides for t in a] != [t.overrides for t in c]
    for t in a:
        o = t.overrides
        assert o["train.seed"] in range(4) and isinstance(o["train.seed"], int)
        assert 1e-4 <= o["train.lr"] <= 1e-2 and 0.0 <= o["train.weight_decay"] <= 0.5
        assert o["model.flow.steps"] in (2, 3)


def test_bad_key_or_value_fails_before_anything_runs(door_ws: Path) -> None:
    cfg = Workspace.open(door_ws).config()
    with pytest.raises(
        ConfigError, match=r"sweep.yaml: params.train.lrr: train has no key 'lrr' \(its keys: .*lr"
    ):
        plan_trials(_sweep(params={"train.lrr": [1]}), cfg, "approach", "sweep.yaml")
    with pytest.raises(ConfigError, match=r"model.flow.hidden.x: model.flow.hidden has no key 'x'"):
        plan_trials(_sweep(params={"model.flow.hidden.x": [1]}), cfg, "approach", "sweep.yaml")
    with pytest.raises(ConfigError, match=r"sweep.yaml: trial 1 \(train.lr=5\): .*lr"):
        plan_trials(_sweep(params={"train.lr": [0.01, 5.0]}), cfg, "approach", "sweep.yaml")


def _report(status: str, stable: bool | None, end: float, dtw: float = 0.5) -> SkillReport:
    metrics = {
        "fidelity_dtw_ratio": dtw,
        "fidelity_frechet_ratio": 0.3,
        "fidelity_end_ratio": end,
        "fidelity_duration_ratio": None,
        "convergence_rate": 1.0 if stable else 0.5,
        "val_loss": 0.1,
        "train_seconds": 2.0,
    }
    verdict = {"ok": status != "FAIL", "status": status, "stable": stable, "text": status}
    if stable is None:  # a report of an earlier version: no status, no stability verdict
        verdict = {"ok": status != "FAIL", "text": status}
    doc = {
        "skill": "approach",
        "group": "se3xr1",
        "chart": "decoupled",
        "primitive": "tanh",
        "n_demos": 3,
        "verdict": {**verdict, "failures": [], "warnings": []},
        **metrics,
        "metrics": metrics,
        "files": {"html": "index.html", "metrics": "metrics.json", "rerun": None, "figures": []},
    }
    return SkillReport.from_document(doc)


def test_trial_metrics_and_the_best_stable_trial() -> None:
    m = trial_metrics(_report("WARN", True, 2.0))
    assert m["status"] == "WARN" and m["stable"] is True and m["worst_fidelity_ratio"] == 2.0
    assert m["train_seconds"] == 2.0 and m["val_loss"] == 0.1
    for k in ("fidelity_duration_ratio", "fidelity_end_rot_ratio"):
        v = m[k]
        assert isinstance(v, float) and math.isnan(v)
    old = trial_metrics(_report("PASS", None, 0.4))  # no stability verdict: never the suggestion
    assert old["status"] == "PASS" and old["stable"] is False
    rows = [
        TrialRow(
            Trial(0, {"train.lr": 0.1}, {}), trial_metrics(_report("FAIL", False, 0.1))
        ),  # best, unstable
        TrialRow(Trial(1, {"train.lr": 0.2}, {}), trial_metrics(_report("WARN", True, 3.0))),
        TrialRow(Trial(2, {"train.lr": 0.3}, {}), trial_metrics(_report("PASS", True, 0.9, dtw=0.9))),
        TrialRow(Trial(3, {"train.lr": 0.4}, {}), {}, "training diverged"),
    ]
    assert _best(rows, "worst_fidelity_ratio") == 2
    assert _best(rows, "fidelity_dtw_ratio") == 1  # 0.5 < 0.9 among the stable ones
    assert _best(rows[:1] + rows[3:], "worst_fidelity_ratio") is None
    table = format_table(rows, "worst_fidelity_ratio", 2)
    assert table[0].split() == ["trial", "train.lr", "status", "stable", "worst_fidelity_ratio"]
    assert table[3].split() == ["*", "2", "0.3", "PASS", "yes", "0.9"]
    assert table[4].split() == ["3", "0.4", "error"]


def test_table_plot_and_suggestion_files(door_ws: Path, tmp_path: Path) -> None:
    rows = [
        TrialRow(
            Trial(0, {"train.lr": 0.1, "model.flow.hidden": [8]}, {}),
            trial_metrics(_report("WARN", True, 3.0)),
        ),
        TrialRow(
            Trial(1, {"train.lr": 0.2, "model.flow.hidden": [16]}, {}),
            trial_metrics(_report("PASS", True, 0.7)),
        ),
        TrialRow(Trial(2, {"train.lr": 0.3, "model.flow.hidden": [32]}, {}), {}, "bad, with a comma"),
    ]
    write_table(rows, tmp_path / "trials.csv")
    lines = (tmp_path / "trials.csv").read_text().splitlines()
    assert lines[0].startswith("trial,train.lr,model.flow.hidden,status,stable,worst_fidelity_ratio,")
    assert lines[2].startswith("1,0.2,[16],PASS,True,0.7,") and lines[3].endswith(',"bad, with a comma"')
    write_plot(rows, "worst_fidelity_ratio", 1, tmp_path / "trials.png")
    assert (tmp_path / "trials.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    write_suggestion(rows, 1, "approach", "worst_fidelity_ratio", tmp_path / "suggestion.yaml")
    text = (tmp_path / "suggestion.yaml").read_text()
    assert "trial 1" in text and "Not applied" in text
    frag = yaml.safe_load(text)
    assert frag == {
        "skills": [{"name": "approach", "train": {"lr": 0.2}, "model": {"flow": {"hidden": [16]}}}]
    }
    # the fragment is what lieskill.yaml takes: merged into the skill it validates
    cfg = Workspace.open(door_ws).config().model_dump(mode="json")
    sk = next(s for s in cfg["skills"] if s["name"] == "approach")
    sk["train"]["lr"] = 0.2
    sk["model"]["flow"]["hidden"] = [16]
    assert parse_config(cfg).skill("approach").train.lr == 0.2


def test_a_trial_that_fails_is_a_row_with_its_error(
    door_ws: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tune = pytest.importorskip("ray.tune")
    from lieskill import __version__
    from lieskill.pipeline.sweep import _rows_from, _trial_task

    reported: list[dict[str, object]] = []
    monkeypatch.setattr(tune, "report", reported.append)
    cfg = Workspace.open(door_ws).config()
    trials = plan_trials(_sweep(params={"train.lr": [0.01]}), cfg, "approach", "s")
    # the driver's hash of the skill's data is not what this node sees: refused, reported, not raised
    _trial_task(
        {"trial": 0},
        root=str(door_ws),
        skill="approach",
        trials=[{"index": 0, "config": trials[0].config}],
        data_hash="0" * 64,
        out_root=str(tmp_path),
        version=__version__,
    )
    assert len(reported) == 1 and reported[0]["trial"] == 0
    assert "sweep trial 0: the input segments/skills/approach differs from the driver's" in str(
        reported[0]["error"]
    )

    class _Result:
        def __init__(self, metrics: dict[str, object], error: BaseException | None = None) -> None:
            self.metrics, self.config, self.error = metrics, {"trial": metrics.get("trial", 1)}, error

    two = plan_trials(_sweep(params={"train.lr": [0.01, 0.02, 0.03]}), cfg, "approach", "s")
    rows = _rows_from([_Result(reported[0]), _Result({}, RuntimeError("worker died\nmore"))], two)
    assert rows[0].error.startswith("sweep trial 0: ") and not rows[0].metrics
    assert rows[1].error == "Ray: worker died"
    assert rows[2].error == "no result (the trial did not run)"


def test_a_killed_sweeps_temporary_is_cleaned(door_ws: Path) -> None:
    import os
    import subprocess
    import sys

    from lieskill.pipeline.wslock import clean_workspace_temps

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    stale = door_ws / "sweeps" / f".approach.tmp-{proc.pid}-5f5f5f5f"
    (stale / "trial-000" / "skill").mkdir(parents=True)
    (stale / "trial-000" / "skill" / "model.safetensors").write_bytes(b"x" * 1000)
    live = door_ws / "sweeps" / f".grasp_twist_pull.tmp-{os.getpid()}-6a6a6a6a"  # a running sweep's: kept
    live.mkdir()
    rep = clean_workspace_temps(door_ws)
    assert stale in rep.removed and not stale.exists() and live.is_dir()

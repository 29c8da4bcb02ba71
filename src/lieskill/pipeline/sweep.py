"""``lieskill sweep``: train and report one skill under many configurations with Ray Tune.

The sweep file (:class:`~lieskill.schemas.sweep.SweepFile`) names the keys and their
values; :func:`plan_trials` turns it into trials — every combination of a grid, or
``samples`` seeded draws — each a complete workspace configuration that is validated
before anything runs (a bad value fails the sweep at once, naming the trial and key).
Ray Tune runs the trials (:func:`run_sweep`): each is a task declaring the skill's
``train.threads`` CPUs that trains into and reports from its own folder through the
pipeline's own train and report code (:func:`~lieskill.pipeline.stages.run_train`,
:func:`~lieskill.pipeline.stages.run_report`) and reports the report's figures —
fidelity ratios to the demos' spread, the stability verdict — as its metrics.
A trial lost with its worker is run again (``run.ray.max_retries``); a trial whose
configuration fails to train is a row with its error, not the end of the sweep.

Everything goes to ``sweeps/<skill>/``, replaced as a whole when the sweep finishes
(the trials work inside its temporary sibling, on the workspace's shared file system):
``trials.csv`` (one row per trial: its values, status, figures), ``trials.png`` (the
ranking metric per trial), ``trial-NNN/`` (each trial's trained skill and report) and
``suggestion.yaml`` — the best stable trial's keys as a ``lieskill.yaml`` fragment.
The workspace's ``lieskill.yaml`` is never changed: applying a suggestion is the
user's decision.
"""

from __future__ import annotations

import copy
import csv
import itertools
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from lieskill import __version__
from lieskill.errors import ConfigError, LieskillError, PipelineError
from lieskill.pipeline.cache import atomic_dir, content_hash
from lieskill.pipeline.workspace import Workspace
from lieskill.schemas.config import WorkspaceConfig, parse_config
from lieskill.schemas.sweep import Range, SweepFile
from lieskill.stages.reported import Scalar, SkillReport, SkillReportDir

__all__ = ["SweepResult", "Trial", "TrialRow", "plan_trials", "run_sweep", "trial_metrics"]

Echo = Callable[[str], None]

#: The report figures a trial reports (``metrics.json`` keys), besides its verdict.
FIGURES = (
    "fidelity_dtw_ratio",
    "fidelity_frechet_ratio",
    "fidelity_end_ratio",
    "fidelity_duration_ratio",
    "fidelity_end_rot_ratio",
    "convergence_rate",
    "val_loss",
)


@dataclass(frozen=True)
class Trial:
    """One planned trial.

    Attributes:
        index: Its number (0-based; its folder is ``trial-NNN``).
        overrides: Key path under the skill → the trial's value, in the sweep file's order.
        config: The workspace configuration with the overrides applied (JSON dump).
    """

    index: int
    overrides: dict[str, Any]
    config: dict[str, Any] = field(repr=False)

    def label(self) -> str:
        """The overrides in one short line (``train.lr=0.003, train.seed=1``)."""
        return ", ".join(f"{k}={_show(v)}" for k, v in self.overrides.items())


@dataclass
class TrialRow:
    """One trial's outcome: its metrics (the report's figures), or its error."""

    trial: Trial
    metrics: dict[str, Any]
    error: str = ""

    def value(self, metric: str) -> float:
        """The ranking metric (NaN when missing)."""
        v = self.metrics.get(metric)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


@dataclass
class SweepResult:
    """What :func:`run_sweep` produced.

    Attributes:
        rows: One per trial, in trial order.
        best: Index of the best stable trial (``None``: no trial was stable and finished).
        out_dir: ``sweeps/<skill>/``.
        seconds: Wall time of the trials.
    """

    rows: list[TrialRow]
    best: int | None
    out_dir: Path
    seconds: float


def _show(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return json.dumps(v) if isinstance(v, (list, dict)) else str(v)


def _skill_index(dump: dict[str, Any], skill: str) -> int:
    for i, s in enumerate(dump["skills"]):
        if s["name"] == skill:
            return i
    raise ConfigError(f"no skill {skill!r}")  # pragma: no cover - checked by the caller


def _apply(dump: dict[str, Any], skill: str, key: str, value: Any, where: str) -> None:
    """Set ``skills.<skill>.<key>`` in a config dump; the key must exist there."""
    node: Any = dump["skills"][_skill_index(dump, skill)]
    parts = key.split(".")
    for i, part in enumerate(parts):
        if not isinstance(node, dict) or part not in node:
            known = sorted(node) if isinstance(node, dict) else []
            at = ".".join(parts[:i]) or "the skill"
            raise ConfigError(
                f"{where}: params.{key}: {at} has no key {part!r}"
                + (f" (its keys: {', '.join(known)})" if known else "")
            )
        if i == len(parts) - 1:
            node[part] = value
        else:
            node = node[part]


def _draw(spec: list[Any] | Range, rng: np.random.Generator) -> Any:
    if isinstance(spec, list):
        return copy.deepcopy(spec[int(rng.integers(len(spec)))])
    if spec.uniform is not None:
        return float(rng.uniform(*spec.uniform))
    if spec.loguniform is not None:
        lo, hi = spec.loguniform
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    assert spec.randint is not None
    return int(rng.integers(spec.randint[0], spec.randint[1] + 1))


def plan_trials(sweep: SweepFile, cfg: WorkspaceConfig, skill: str, where: str) -> list[Trial]:
    """Every trial of a sweep, each a validated workspace configuration.

    A grid is the product of the lists in the file's order (the last key varies
    fastest); a random search draws ``samples`` times from each key's list or range
    with ``numpy.random.default_rng(seed)`` (the same file plans the same trials).

    Args:
        sweep: The sweep file.
        cfg: The workspace configuration (the trials' base).
        skill: The skill swept.
        where: The sweep file's name, for messages.

    Raises:
        ConfigError: A key does not exist under the skill, or a trial's value is invalid
            (the message names the trial, its values and the key).
    """
    base = cfg.model_dump(mode="json")
    keys = list(sweep.params)
    if sweep.search == "grid":
        lists = [sweep.params[k] for k in keys]
        assert all(isinstance(v, list) for v in lists)
        combos = [list(c) for c in itertools.product(*lists)]
    else:
        rng = np.random.default_rng(sweep.seed)
        combos = [[_draw(sweep.params[k], rng) for k in keys] for _ in range(sweep.n_trials())]
    trials: list[Trial] = []
    for i, values in enumerate(combos):
        dump = copy.deepcopy(base)
        overrides = dict(zip(keys, values, strict=True))
        for k, v in overrides.items():
            _apply(dump, skill, k, copy.deepcopy(v), where)
        trial = Trial(i, overrides, dump)
        parse_config(dump, f"{where}: trial {i} ({trial.label()})")
        trials.append(trial)
    return trials


def trial_metrics(report: SkillReport) -> dict[str, str | bool | float]:
    """A trial's metrics from its report.

    ``status`` (PASS/WARN/FAIL), ``stable`` (the report's stability verdict; a report of
    an earlier version without one: not stable), the figures of :data:`FIGURES` (NaN
    when the report has none) and ``worst_fidelity_ratio``: the largest fidelity ratio
    to the demos' spread (DESIGN's figures; 1 is "as far off as the demos are from each
    other").
    """
    figures = {k: _number(report.metrics.get(k)) for k in FIGURES}
    ratios = [v for k, v in figures.items() if k.startswith("fidelity_") and math.isfinite(v)]
    return {
        "status": report.verdict.status,
        "stable": report.verdict.stable is True,
        **figures,
        "worst_fidelity_ratio": max(ratios) if ratios else math.nan,
        "train_seconds": _number(report.metrics.get("train_seconds")),
    }


def _number(v: Scalar) -> float:
    """A metric as a float (NaN when it is missing or not a number)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _trial_task(
    config: dict[str, Any],
    *,
    root: str,
    skill: str,
    trials: list[dict[str, Any]],
    data_hash: str,
    out_root: str,
    version: str,
) -> None:
    """A Ray Tune trial: train and report one configuration; report its metrics."""
    import torch
    from ray import tune

    from lieskill.pipeline.remote import check_workspace
    from lieskill.pipeline.stages import run_report, run_train

    k = int(config["trial"])
    spec = trials[k]
    ws_root = Path(root)
    out = Path(out_root) / f"trial-{k:03d}"
    lines: list[str] = []
    try:
        check_workspace(ws_root, {f"segments/skills/{skill}": data_hash}, f"sweep trial {k}", version)
        cfg = parse_config(spec["config"], f"sweep trial {k}")
        torch.set_num_threads(cfg.skill(skill).train.threads)
        ws = Workspace(ws_root)
        out.mkdir(parents=True, exist_ok=True)
        run_train(ws, cfg, skill, lines.append, resume=True, progress=False, out=out / "skill")
        run_report(ws, cfg, skill, lines.append, train_dir=out / "skill", out=out / "report")
        metrics = trial_metrics(SkillReportDir(out / "report").read())
        tune.report({"trial": k, "error": "", **metrics})
    except LieskillError as exc:  # the configuration's own failure: a row, not a retry
        tune.report({"trial": k, "error": str(exc).splitlines()[0][:500]})


def _best(rows: Sequence[TrialRow], metric: str) -> int | None:
    ok = [
        r for r in rows if not r.error and r.metrics.get("stable") is True and math.isfinite(r.value(metric))
    ]
    if not ok:
        return None
    return min(ok, key=lambda r: (r.value(metric), r.trial.index)).trial.index


def _nest(overrides: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, v in overrides.items():
        node = out
        *head, last = key.split(".")
        for p in head:
            node = node.setdefault(p, {})
        node[last] = v
    return out


def _columns(rows: Sequence[TrialRow]) -> list[str]:
    keys = list(rows[0].trial.overrides) if rows else []
    return ["trial", *keys, "status", "stable", "worst_fidelity_ratio", *FIGURES, "train_seconds", "error"]


def _cell(row: TrialRow, col: str) -> str:
    if col == "trial":
        return str(row.trial.index)
    if col in row.trial.overrides:
        return _show(row.trial.overrides[col])
    if col == "error":
        return row.error
    v = row.metrics.get(col, "")
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def write_table(rows: Sequence[TrialRow], path: Path) -> None:
    """``trials.csv``: one row per trial (its values, status, stability, figures, error)."""
    cols = _columns(rows)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r, c) for c in cols])


def format_table(rows: Sequence[TrialRow], metric: str, best: int | None) -> list[str]:
    """The table printed at the end: trial, values, status, stable, the metric (``*``: best)."""
    keys = list(rows[0].trial.overrides) if rows else []
    head = ["", "trial", *keys, "status", "stable", metric]
    body = []
    for r in rows:
        mark = "*" if r.trial.index == best else ""
        status = "error" if r.error else str(r.metrics.get("status", ""))
        stable = "" if r.error else ("yes" if r.metrics.get("stable") else "no")
        val = r.value(metric)
        body.append(
            [
                mark,
                str(r.trial.index),
                *(_show(r.trial.overrides[k]) for k in keys),
                status,
                stable,
                "" if math.isnan(val) else f"{val:.4g}",
            ]
        )
    widths = [max(len(x[i]) for x in [head, *body]) for i in range(len(head))]
    return [
        "  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip() for line in [head, *body]
    ]


def write_plot(rows: Sequence[TrialRow], metric: str, best: int | None, path: Path) -> None:
    """``trials.png``: the ranking metric per trial (green stable, red unstable, grey failed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    fig = Figure(figsize=(max(6.4, 0.45 * len(rows) + 3.0), 4.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    xs = [r.trial.index for r in rows]
    vals = [r.value(metric) for r in rows]
    finite = [v for v in vals if math.isfinite(v)]
    floor = min(finite) if finite else 1.0
    colors = [
        "0.6" if r.error or not math.isfinite(v) else ("tab:green" if r.metrics.get("stable") else "tab:red")
        for r, v in zip(rows, vals, strict=True)
    ]
    heights = [v if math.isfinite(v) else floor for v in vals]
    ax.bar(xs, heights, color=colors, edgecolor=["black" if x == best else "none" for x in xs], linewidth=2)
    if finite and min(finite) > 0 and max(finite) / min(finite) > 20:
        ax.set_yscale("log")
    if metric != "val_loss":
        ax.axhline(1.0, color="0.3", lw=0.8, ls="--")  # as far off as the demos from each other
    ax.set_xticks(xs)
    ax.set_xlabel("trial")
    ax.set_ylabel(metric)
    ax.set_title(f"{len(rows)} trials by {metric} (lower is better)", fontsize=10)
    legend = [
        Patch(color="tab:green", label="stable"),
        Patch(color="tab:red", label="unstable"),
        Patch(color="0.6", label="failed"),
        Patch(facecolor="white", edgecolor="black", linewidth=2, label="suggested"),
    ]
    ax.legend(handles=legend, fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path)


def write_suggestion(rows: Sequence[TrialRow], best: int, skill: str, metric: str, path: Path) -> None:
    """``suggestion.yaml``: the best trial's keys as a ``lieskill.yaml`` fragment (never applied)."""
    row = next(r for r in rows if r.trial.index == best)
    text = (
        f"# lieskill sweep of skill {skill!r}: the best of {len(rows)} trials by {metric} among the\n"
        f"# stable ones is trial {best} ({metric} {row.value(metric):.4g}, {row.metrics.get('status')}).\n"
        "# Not applied: to use it, set these keys of the skill in lieskill.yaml.\n"
    )
    body = {"skills": [{"name": skill, **_nest(row.trial.overrides)}]}
    path.write_text(text + yaml.safe_dump(body, sort_keys=False))


def _rows_from(grid: Any, trials: Sequence[Trial]) -> list[TrialRow]:
    by_index: dict[int, TrialRow] = {}
    for res in grid:
        metrics = dict(res.metrics or {})
        k = metrics.get("trial", (res.config or {}).get("trial"))
        if k is None:
            continue
        k = int(k)
        if res.error is not None and not metrics.get("status"):
            err = str(res.error).strip().splitlines()
            by_index[k] = TrialRow(trials[k], {}, f"Ray: {err[0][:300] if err else type(res.error).__name__}")
            continue
        error = str(metrics.get("error") or "")
        by_index[k] = TrialRow(trials[k], {} if error else metrics, error)
    return [by_index.get(t.index, TrialRow(t, {}, "no result (the trial did not run)")) for t in trials]


def _tune(
    ws: Workspace,
    cfg: WorkspaceConfig,
    skill: str,
    trials: list[Trial],
    data_hash: str,
    tmp: Path,
    threads: int,
) -> Any:
    """Ray Tune's grid over the trials (one per index, ``threads`` CPUs each); its result grid."""
    from ray import tune

    fn = tune.with_parameters(
        _trial_task,
        root=str(ws.root),
        skill=skill,
        trials=[{"index": t.index, "config": t.config} for t in trials],
        data_hash=data_hash,
        out_root=str(tmp),
        version=__version__,
    )
    tuner = tune.Tuner(
        tune.with_resources(fn, {"cpu": threads}),
        param_space={"trial": tune.grid_search(list(range(len(trials))))},
        tune_config=tune.TuneConfig(num_samples=1),
        run_config=tune.RunConfig(
            name="tune",
            storage_path=str(tmp / ".tune"),
            verbose=0,
            failure_config=tune.FailureConfig(max_failures=cfg.run.ray.max_retries),
        ),
    )
    return tuner.fit()


def run_sweep(
    ws: Workspace,
    cfg: WorkspaceConfig,
    sweep: SweepFile,
    skill: str,
    where: str,
    echo: Echo = print,
    address: str | None = None,
    trials: list[Trial] | None = None,
) -> SweepResult:
    """Run a planned sweep's trials with Ray Tune and write ``sweeps/<skill>/``.

    The skill's segmented data must exist (the caller runs the stages before ``train``).
    Ray is joined at ``address`` or started locally with ``run.ray.num_cpus`` and stopped
    afterwards, as for ``--executor ray``.

    Args:
        ws: The workspace.
        cfg: Its configuration.
        sweep: The sweep file.
        skill: The skill swept.
        where: The sweep file's name, for messages.
        echo: Where progress lines go.
        address: The Ray cluster to join (``None``: a local instance of this sweep's own).
        trials: The planned trials (``None``: :func:`plan_trials`).

    Raises:
        ConfigError: A bad trial (before anything runs) or Ray Tune not installed.
        PipelineError: Ray cannot start or join, or no trial produced a result.
    """
    from lieskill.pipeline.executor import connect_ray, disconnect_ray, max_node_cpus, require_ray

    require_ray("lieskill sweep")
    if trials is None:
        trials = plan_trials(sweep, cfg, skill, where)
    threads = max(parse_config(t.config).skill(skill).train.threads for t in trials)
    data_hash = content_hash(ws.skill_data(skill))
    out_dir = ws.root / "sweeps" / skill
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    echo(f"sweep: {len(trials)} trials of skill {skill} ({sweep.search}), {threads} CPU(s) each")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    os.environ.setdefault("TUNE_DISABLE_STRICT_METRIC_CHECKING", "1")  # a failed trial has no figures
    with atomic_dir(out_dir) as tmp:
        owns = connect_ray(address, cfg.run.ray.num_cpus, echo)
        t0 = time.perf_counter()
        try:
            if threads > max_node_cpus():
                raise PipelineError(
                    f"{where}: a trial needs {threads} CPUs (train.threads) but no Ray node has that "
                    "many; lower train.threads or join a cluster with larger nodes"
                )
            grid = _tune(ws, cfg, skill, trials, data_hash, tmp, threads)
            rows = _rows_from(grid, trials)
        finally:
            disconnect_ray(owns)
        took = time.perf_counter() - t0
        if not any(r.metrics for r in rows):
            raise PipelineError(f"{where}: no trial finished; the first: {rows[0].error}")
        shutil.rmtree(tmp / ".tune", ignore_errors=True)
        best = _best(rows, sweep.metric)
        write_table(rows, tmp / "trials.csv")
        write_plot(rows, sweep.metric, best, tmp / "trials.png")
        if best is not None:
            write_suggestion(rows, best, skill, sweep.metric, tmp / "suggestion.yaml")
    return SweepResult(rows, best, out_dir, took)

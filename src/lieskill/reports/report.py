"""The report stage's entry points: :func:`report_skill` (one skill) and :func:`report_task` (an index).

``report_skill`` regenerates a skill's report from its trained run without
retraining: it evaluates the model (:mod:`lieskill.reports.evaluate`), judges it
(:func:`assess`), draws the figures, and writes ``index.html``, the PNGs,
``metrics.json`` and ``rollouts.rrd`` into a temporary folder that then replaces
``out_dir`` (atomic: a reader sees the old report or the new one, never half).
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import logging
import math
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lieskill.errors import InputError
from lieskill.reports import figures as F
from lieskill.reports.evaluate import EvalSettings, Evaluation, evaluate_skill, split_from_summary
from lieskill.reports.html import FigureRef, SkillLink, skill_page, task_page
from lieskill.skill import StableVectorField
from lieskill.stages.skilldata import SkillData

__all__ = ["Verdict", "assess", "report_skill", "report_task"]

log = logging.getLogger(__name__)

METRICS_FILE = "metrics.json"
HTML_FILE = "index.html"
RRD_FILE = "rollouts.rrd"
VAL_TRAIN_RATIO = 3.0
MIN_DEMOS = 3
COARSE = 0.1
"""Position RMSE above this share of the demos' extent is reported as a coarse reproduction."""

Progress = Callable[[str], None]
"""A progress sink: called with a short message before each phase."""


def _progress_fn(progress: Any, name: str) -> Callable[[str], None]:
    """A message sink from ``None``, a callable, or a rich ``Progress`` (one task, described by phase)."""
    if progress is None:
        return lambda _m: None
    if hasattr(progress, "add_task") and hasattr(progress, "update"):
        task = progress.add_task(f"report {name}", total=None)

        def update(msg: str) -> None:
            progress.update(task, description=msg)

        return update
    fn: Callable[[str], None] = progress
    return fn


@dataclass
class Verdict:
    """The judgement of a skill.

    Attributes:
        ok: no failure (the skill is stable from every tested start and det J > 0 everywhere tested).
        text: the verdict in plain language.
        failures: what failed (each also makes ``ok`` false).
        warnings: what a reviewer should look at (does not fail the skill).
    """

    ok: bool
    text: str
    failures: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def _mm(v: float | None) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{1000 * v:.1f} mm"


def assess(
    metrics: dict[str, Any], checks: dict[str, Any], settings: dict[str, Any], context: dict[str, Any]
) -> Verdict:
    """Judge a skill from its metrics and checks.

    Failures: a failed stability check (a random, perturbed or pushed start that
    does not converge, a Lyapunov increase, a non-finite rollout) and det J ≤ 0
    anywhere tested. Warnings: velocity conflicts left in the data, fewer than 3
    demonstrations, validation loss more than 3× the training loss, a position RMSE
    above 10 % of the demos' extent (point primitives), and the training stage's
    own warnings.

    Args:
        metrics: the metrics (``convergence_rate``, ``min_det_jacobian``, losses, ...).
        checks: the evaluation's checks (counts, ``lyapunov_decrease_rate``, ...).
        settings: the evaluation settings (tolerances, N).
        context: ``n_demos``, ``conflicts``, ``is_cycle``, ``train_warnings``.
    """
    fail: list[str] = []
    warn: list[str] = []
    n = int(checks.get("n_random", 0))
    conv = metrics.get("convergence_rate")
    is_cycle = bool(context.get("is_cycle"))
    where = (
        f"to the limit cycle (latent orbital distance ≤ {settings['tol_cycle']})"
        if is_cycle
        else f"to the target within {settings['tol_pos_m']} m and {settings['tol_rot_rad']} rad"
    )
    horizon = f"{checks.get('horizon_s', 0):.3g} s"
    if conv is None or conv < 1.0:
        fail.append(
            f"Stability check failed: only {checks.get('n_converged', 0)} of {n} random starts in the "
            f"workspace converged {where} within {horizon}."
        )
    lyap = checks.get("lyapunov_decrease_rate")
    if lyap is not None and lyap < 1.0:
        fail.append(
            f"Stability check failed: the Lyapunov function V = ‖f(x)‖² increases at {1 - lyap:.0%} of the "
            "tested points (the primitive does not pull towards the target)."
        )
    for key, what in (("perturbed", "perturbed starts"), ("push", "pushed rollouts")):
        tot, ok = int(checks.get(f"{key}_total", 0)), int(checks.get(f"{key}_converged", 0))
        if tot and ok < tot:
            fail.append(f"Stability check failed: {tot - ok} of {tot} {what} did not converge {where}.")
    if not checks.get("rollouts_finite", True):
        fail.append("Stability check failed: a rollout from a demo start became non-finite.")
    mdet = metrics.get("min_det_jacobian")
    if mdet is None or not math.isfinite(mdet) or mdet <= 0:
        at = checks.get("min_det_at")
        at_s = "" if at is None else " at chart point [" + ", ".join(f"{a:.3g}" for a in at) + "]"
        fail.append(
            f"det J ≤ 0 somewhere: min det J = {mdet if mdet is None else f'{mdet:.3g}'}{at_s}; the flow "
            "folds there and is not a diffeomorphism, so stability is not guaranteed."
        )
    conflicts = int(context.get("conflicts", 0) or 0)
    if conflicts:
        warn.append(
            f"Velocity conflicts: segmentation left {conflicts} conflict(s) in this skill's data (the demos "
            "pass the same state with different velocities); consider cutting the demos (segments file)."
        )
    nd = int(context.get("n_demos", 0))
    if nd < MIN_DEMOS:
        warn.append(
            f"Too few demonstrations: {nd} (< {MIN_DEMOS}); there is no held-out validation demo and the "
            "field is unconstrained away from them."
        )
    tl, vl = metrics.get("train_loss"), metrics.get("val_loss")
    if tl is not None and vl is not None and tl > 0 and vl > VAL_TRAIN_RATIO * tl:
        warn.append(
            f"Validation loss far above training loss: {vl:.3g} is {vl / tl:.1f}× the training loss {tl:.3g} "
            f"(> {VAL_TRAIN_RATIO:g}×); the skill may not generalise to new starts."
        )
    rp, ext = metrics.get("rmse_pos_m"), checks.get("pos_extent_m")
    if not is_cycle and rp is not None and ext and math.isfinite(rp) and rp > COARSE * ext:
        warn.append(
            f"Coarse reproduction: the position RMSE {_mm(rp)} is {rp / ext:.0%} of the demos' extent "
            f"({_mm(ext)}; > {COARSE:.0%}); compare the rollouts with the demos below before using the skill."
        )
    warn += [f"Training: {w}" for w in context.get("train_warnings", [])]

    if fail:
        text = f"The skill failed {len(fail)} check(s): " + " ".join(fail)
    else:
        pert = checks.get("perturbed_total", 0)
        push = checks.get("push_total", 0)
        text = (
            f"The skill is stable from every tested start ({n} random starts, {pert} perturbed starts and "
            f"{push} pushes all converged {where})"
        )
        rp = metrics.get("rmse_pos_m")
        if is_cycle and metrics.get("cycle_radius_err_m") is not None:
            text += (
                f" and reproduces the demos' cycle: radius within {_mm(metrics.get('cycle_radius_err_m'))}, "
                f"{_mm(metrics.get('cycle_height_dev_m'))} from the demos' plane"
            )
            cp, dp = metrics.get("cycle_period_s"), metrics.get("demo_cycle_period_s")
            if cp is not None and dp is not None:
                text += f", period {cp:.2f} s (demos {dp:.2f} s)"
            text += f"; the path is within {_mm(metrics.get('dtw_pos_m'))} of the demos (DTW per sample)"
        elif rp is not None:
            text += f" and reproduces the demos within {_mm(rp)} on average (position RMSE"
            val = checks.get("val") or {}
            if val.get("rmse_pos_m") is not None and context.get("has_val"):
                text += f"; {_mm(val['rmse_pos_m'])} on the validation demos"
            text += f"; final error {_mm(metrics.get('final_pos_err_m'))})"
        rr = metrics.get("rmse_rot_rad")
        if rr is not None:
            text += f", orientation within {rr:.3g} rad (RMSE)"
        text += "."
        if warn:
            text += f" Read the {len(warn)} warning(s) below."
    return Verdict(ok=not fail, text=text, failures=fail, warnings=warn)


def _clean(x: Any) -> Any:
    """JSON-safe: numpy to Python, non-finite floats to ``None``."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _sha256(path: Path) -> str | None:
    if not path.is_file():
        return None
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _data_hash(data: SkillData) -> str | None:
    """The train stage's content hash of the skill data (``None`` if unavailable)."""
    try:
        from lieskill.stages.train.loop import data_hash
    except ImportError:  # pragma: no cover - the train stage is part of the package
        return None
    return data_hash(data)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read ({exc}); re-run `lieskill train`") from exc


def _loss_rows(train_dir: Path) -> list[dict[str, Any]]:
    p = train_dir / "metrics.jsonl"
    if not p.is_file():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def _figures(
    ev: Evaluation, rows: list[dict[str, Any]], summary: dict[str, Any], tmp: Path
) -> list[FigureRef]:
    s = ev.settings
    tol = (
        f"latent orbital distance ≤ {s['tol_cycle']} (cycle radius 1)"
        if ev.is_cycle
        else f"{s['tol_pos_m']} m and {s['tol_rot_rad']} rad from the target"
    )
    out = [
        FigureRef(
            F.fig_detj_slices(ev, tmp / "detj_slices.png"),
            "det J of the flow on slices through the target",
            "det J_f on each pair of position dims and of rotation dims, other chart coordinates at the "
            "target (0); blue < 1 < red, a red contour marks det J = 0 (a fold); the demos are overlaid "
            "(projected). Near the target and at the first cover's edge the flow constraint pins the map "
            "(det J ≈ 1).",
        ),
        FigureRef(
            F.fig_rollouts_3d(ev, tmp / "rollouts_3d.png"),
            "Rollouts from every demo start",
            "Euler rollouts of the skill (eq. 3.20) from each demo's first state, as long as the demo; blue "
            "from training demos, orange from validation demos; dashed grey: the demos.",
        ),
        FigureRef(
            F.fig_rollouts_time(ev, tmp / "rollouts_time.png"),
            "Rollouts per dimension over time",
            "Each chart dimension of the rollouts (solid) and the demos (dashed) over time.",
        ),
        FigureRef(
            F.fig_perturbed(ev, tmp / "perturbed_push.png"),
            "Perturbed starts and a push in the middle",
            f"Green: rollouts from demo starts offset by {s['perturb_pos_frac']:.0%} of the position extent "
            "and "
            f"{s['perturb_rot_rad']} rad in random directions; red: reactive rollouts (eq. 3.21) pushed by "
            f"{s['push_pos_frac']:.0%} and {s['push_rot_rad']} rad at t = {ev.push_step * ev.dt:.2f} s. "
            "Right: "
            f"how far they are from the target (cycle: from the demos' cycle) over time. Convergence: {tol} "
            f"within {ev.checks.get('horizon_s', 0):.3g} s.",
        ),
        FigureRef(
            F.fig_streamplot(ev, tmp / "streamplot.png"),
            "Vector field on slices",
            "Streamlines of the field's chart velocity on the position slices through the target, "
            "coloured by speed; red: the demos (projected).",
        ),
        FigureRef(
            F.fig_convergence(ev, tmp / "convergence.png"),
            "Convergence from random starts",
            f"{len(ev.random_starts)} random starts in the workspace box (projected on the first two "
            "position dims), green if they converged within the horizon of "
            f"{ev.checks.get('horizon_s', 0):.3g} s, red crosses otherwise. Tolerance: {tol}.",
        ),
    ]
    if rows:
        out.insert(
            1,
            FigureRef(
                F.fig_loss(rows, tmp / "loss.png", summary.get("best_epoch")),
                "Training and validation loss",
                "Loss per epoch (normalised chart-velocity MSE, thesis eq. 3.19); the dotted line marks the "
                "best validation epoch, whose weights were kept.",
            ),
        )
    return out


def _replace_dir(tmp: Path, out_dir: Path) -> None:
    old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}"
    if out_dir.exists():
        os.replace(out_dir, old)
    os.replace(tmp, out_dir)
    if old.exists():
        shutil.rmtree(old, ignore_errors=True)


def report_skill(
    train_dir: Path,
    data: SkillData,
    out_dir: Path,
    *,
    n_random: int = 1000,
    seed: int = 0,
    progress: Progress | Any | None = None,
    model: StableVectorField | None = None,
    settings: EvalSettings | None = None,
    provenance: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Write one skill's report (``index.html``, PNGs, ``metrics.json``, ``rollouts.rrd``) atomically.

    Args:
        train_dir: the train stage's output folder (model, field spec, loss log, summary).
        data: the skill's data (as the segment stage wrote it).
        out_dir: the report folder (replaced as a whole).
        n_random: random starts for ``convergence_rate``.
        seed: seed of every random draw of the evaluation.
        progress: called with a short message before each phase (e.g. the pipeline's echo),
            or a rich ``Progress`` (a task whose description follows the phases).
        model: evaluate this field instead of the trained one (tests, what-if reports).
        settings: all evaluation settings (``n_random`` and ``seed`` then come from it).
        provenance: extra provenance for the page and ``metrics.json`` (e.g. the pipeline's
            source files and their content hashes, the workspace config); merged in.

    Returns:
        The content of ``metrics.json``.

    Raises:
        InputError: the trained run is missing or unreadable.
    """
    from lieskill.stages.train import load_trained

    say = _progress_fn(progress, data.name)
    train_dir, out_dir = Path(train_dir), Path(out_dir)
    spec_d = _read_json(train_dir / "field_spec.json")
    summary: dict[str, Any] = _read_json(train_dir / "train_summary.json")
    if model is None:
        _, model = load_trained(train_dir)
    model.eval()
    s = settings or EvalSettings(n_random=n_random, seed=seed)
    split = split_from_summary(data, summary)
    ev = evaluate_skill(model, data, split, s, progress=lambda m: say(f"report {data.name}: {m}"))
    rows = _loss_rows(train_dir)

    metrics = dict(ev.metrics)
    metrics["train_loss"] = summary.get("best_train_loss")
    metrics["val_loss"] = summary.get("best_val_loss")
    metrics["train_seconds"] = summary.get("train_seconds")
    metrics["epochs"] = summary.get("epochs_run")
    checks = dict(ev.checks)
    checks["push_step"] = ev.push_step
    n_demos = len(ev.demo_chart)
    context = {
        "n_demos": n_demos,
        "conflicts": data.extra.get("conflicts", 0),
        "is_cycle": ev.is_cycle,
        "train_warnings": summary.get("warnings", []),
        "has_val": not summary.get("val_is_train", False) and bool(set(split[1]) - set(split[0])),
    }
    verdict = assess(metrics, checks, ev.settings, context)
    data_now = _data_hash(data)
    if summary.get("data_sha256") and data_now and data_now != summary["data_sha256"]:
        verdict.warnings.append(
            "Provenance: the skill data differs from the data the model was trained on "
            f"(sha256 {data_now[:12]}… now, {str(summary['data_sha256'])[:12]}… at training); "
            "re-run `lieskill train`."
        )

    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        say(f"report {data.name}: figures")
        figs = _figures(ev, rows, summary, tmp)
        say(f"report {data.name}: rerun recording")
        rrd_ok = True
        try:
            from lieskill.reports.rerun_rec import write_recording

            pose = np.asarray(data.target, dtype=np.float64) if data.group.startswith("se3") else None
            write_recording(ev, tmp / RRD_FILE, pose)
        except Exception as exc:  # a report without a recording is still a report
            rrd_ok = False
            verdict.warnings.append(f"Report: the rerun recording could not be written ({exc}).")
            log.warning("rerun recording failed: %s", exc)
        report: dict[str, Any] = {
            "skill": data.name,
            "group": data.group,
            "chart": data.chart,
            "primitive": spec_d.get("primitive"),
            "n_demos": n_demos,
            "verdict": {
                "ok": verdict.ok,
                "text": verdict.text,
                "failures": verdict.failures,
                "warnings": verdict.warnings,
            },
            **metrics,
            "metrics": metrics,
            "per_demo": ev.per_demo,
            "train": checks.get("train"),
            "val": checks.get("val"),
            "checks": checks,
            "settings": ev.settings,
            "split": {
                "train": [data.demo_names[i] for i in split[0]],
                "val": [data.demo_names[i] for i in split[1]],
            },
            "config": {"field_spec": spec_d, "train_summary": summary},
            "provenance": {
                "train_dir": str(train_dir.resolve()),
                "model_sha256": _sha256(train_dir / "model.safetensors"),
                "field_spec_sha256": _sha256(train_dir / "field_spec.json"),
                "data_sha256": summary.get("data_sha256"),
                "data_sha256_reported": data_now,
                "run_key": summary.get("run_key"),
                "lieskill_version": summary.get("lieskill_version"),
                "demos": data.demo_names,
                "dt": data.dt,
                "target": np.asarray(data.target).tolist(),
                "segment": {k: v for k, v in data.extra.items() if k != "bounds"},
                "sources": data.extra.get("sources"),
                **(provenance or {}),
            },
            "files": {
                "html": HTML_FILE,
                "metrics": METRICS_FILE,
                "rerun": RRD_FILE if rrd_ok else None,
                "figures": [f.path.name for f in figs],
            },
        }
        report = _clean(report)
        (tmp / METRICS_FILE).write_text(json.dumps(report, indent=2, sort_keys=False, allow_nan=False))
        skill_page(report, figs, tmp / HTML_FILE)
        _replace_dir(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    say(f"report {data.name}: {'PASS' if verdict.ok else 'FAIL'} -> {out_dir / HTML_FILE}")
    return report


def _timeline_rows(segments_dir: Path, skills: dict[str, SkillData]) -> list[F.DemoTimeline]:
    """Demo rows of a task timeline from ``cuts.json`` / ``proposals.yaml`` and the skills' data."""
    import yaml

    fps = 100.0
    cuts: dict[str, Any] = {}
    props: dict[str, Any] = {}
    try:
        doc = json.loads((segments_dir / "cuts.json").read_text())
        fps, cuts = float(doc.get("fps", fps)), doc.get("demos", {})
    except (OSError, ValueError):
        pass
    with contextlib.suppress(OSError, ValueError, yaml.YAMLError):
        props = yaml.safe_load((segments_dir / "proposals.yaml").read_text()) or {}
    names: list[str] = []
    for d in skills.values():
        names += [n for n in d.demo_names if n not in names]
    rows = []
    for name in names:
        row = F.DemoTimeline(name)
        for sk, d in skills.items():
            b = d.extra.get("bounds", {}).get(name)
            if b is not None:
                row.segments.append((sk, b[0] / fps, b[1] / fps))
            if d.gripper.shape[1] and name in d.demo_names:
                idx = np.flatnonzero(d.demo_index == d.demo_names.index(name))
                row.gripper += [
                    (float(f) / fps, float(g))
                    for f, g in zip(d.frame_index[idx], d.gripper[idx, 0], strict=True)
                ]
        row.gripper.sort()
        c = cuts.get(name, {})
        if c and not row.segments:
            edges = [c.get("start", 0), *c.get("cuts", [])]
            row.segments += [
                (f"segment {i}", a / fps, b / fps) for i, (a, b) in enumerate(itertools.pairwise(edges))
            ]
        demo_p = (props.get("demos") or {}).get(name, {})
        row.events += [
            (e.get("kind", "event"), float(e.get("t_cut", e.get("t_start", 0))))
            for e in demo_p.get("gripper_events", [])
        ]
        row.events += [("dwell", float(w.get("t_start", 0))) for w in demo_p.get("dwells", [])]
        for found in (props.get("velocity_conflicts") or {}).values():
            row.conflicts += [float(cd["t"]) for cd in found or [] if cd.get("demo") == name]
        rows.append(row)
    return rows


def report_task(
    task: str,
    skill_reports: dict[str, Path],
    out_dir: Path,
    *,
    segments_dir: Path | None = None,
    skills_data: dict[str, SkillData] | None = None,
) -> Path:
    """Write a task's ``index.html`` linking its skills' reports, with the task timeline.

    Args:
        task: task name.
        skill_reports: skill name → its report folder (with ``metrics.json``), in task order.
        out_dir: the task's folder (``index.html`` and ``timeline.png`` go here).
        segments_dir: the segment stage's folder (``cuts.json``, ``proposals.yaml``) for the timeline.
        skills_data: the skills' data (segment bounds, gripper signal) for the timeline.

    Returns:
        The path of the task's ``index.html``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    links: list[SkillLink] = []
    for name, folder in skill_reports.items():
        try:
            rep = json.loads((Path(folder) / METRICS_FILE).read_text())
            v = rep["verdict"]
            ok, text, nw = bool(v["ok"]), str(v["text"]), len(v["failures"]) + len(v["warnings"])
        except (OSError, ValueError, KeyError):
            ok, text, nw = False, "no report (run `lieskill report`)", 0
        href = os.path.relpath(Path(folder) / HTML_FILE, out_dir)
        links.append(SkillLink(name, href, ok, text, nw))
    timeline = None
    if skills_data:
        rows = (
            _timeline_rows(segments_dir, skills_data)
            if segments_dir
            else _timeline_rows(Path("/nonexistent"), skills_data)
        )
        if rows:
            timeline = F.fig_task_timeline(task, rows, out_dir / "timeline.png")
    tmp = out_dir / f".{HTML_FILE}.tmp"
    task_page(task, links, tmp, timeline)
    os.replace(tmp, out_dir / HTML_FILE)
    return out_dir / HTML_FILE

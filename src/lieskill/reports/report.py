"""The report stage's entry points: :func:`report_skill` (one skill) and :func:`report_task` (an index).

``report_skill`` regenerates a skill's report from its trained run without
retraining: it evaluates the model (:mod:`lieskill.reports.evaluate`), judges it
(:func:`assess`), draws the figures, and writes ``index.html``, the PNGs,
``metrics.json`` and ``rollouts.rrd`` into a temporary folder that then replaces
``out_dir`` (atomic: a reader sees the old report or the new one, never half). It
returns the report as a :class:`~lieskill.stages.reported.SkillReport`; the folder's
file names are :class:`~lieskill.stages.reported.SkillReportDir`'s.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import math
import os
import shutil
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rich.progress import Progress as RichProgress

from lieskill.atomic import atomic_directory, atomic_file
from lieskill.digest import file_sha256
from lieskill.errors import InputError
from lieskill.fidelity.judge import Comparison, Fidelity, Status, Thresholds
from lieskill.reports import figures as F
from lieskill.reports.evaluate import EvalSettings, Evaluation, evaluate_skill, split_from_summary
from lieskill.reports.html import FigureRef, SkillLink, skill_page, task_page
from lieskill.runtime.skill import VelocityLimits
from lieskill.skill import StableVectorField
from lieskill.stages.reported import (
    ReportFiles,
    SkillReport,
    SkillReportDir,
    TaskReportDir,
    VerdictRecord,
    VerdictStatus,
)
from lieskill.stages.skilldata import SkillData
from lieskill.stages.trained import TrainedSkillDir, TrainSummary

__all__ = ["Verdict", "assess", "report_skill", "report_task"]

log = logging.getLogger(__name__)

VAL_TRAIN_RATIO = 3.0
MIN_DEMOS = 3

Progress = Callable[[str], None]
"""A progress sink: called with a short message before each phase."""

Provenance = Mapping[str, str | Mapping[str, str]]
"""Extra provenance of a report (the pipeline's: ``workspace`` and the ``sources``' content hashes)."""


def _progress_fn(progress: Progress | RichProgress | None, name: str) -> Callable[[str], None]:
    """A message sink from ``None``, a callable, or a rich ``Progress`` (one task, described by phase)."""
    if progress is None:
        return lambda _m: None
    if isinstance(progress, RichProgress):
        bar = progress
        task = bar.add_task(f"report {name}", total=None)

        def update(msg: str) -> None:
            bar.update(task, description=msg)

        return update
    return progress


@dataclass
class Verdict:
    """The judgement of a skill: *stable* and *faithful*, judged separately (issue 12).

    Attributes:
        ok: no failure: stable from every tested start, det J > 0 everywhere tested, and no
            fidelity figure beyond ``Thresholds.fail`` × the demos' spread.
        text: the verdict in plain language.
        failures: what failed (each also makes ``ok`` false).
        warnings: what a reviewer should look at (does not fail the skill).
        stable: the stability judgement alone.
        faithful: the fidelity judgement alone (``good``, ``warn`` or ``fail``).
    """

    ok: bool
    text: str
    failures: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    stable: bool = True
    faithful: Status = "good"

    @property
    def status(self) -> VerdictStatus:
        """``PASS`` (stable, faithful), ``WARN`` (stable, a figure between 1× and 2× the spread), ``FAIL``."""
        if not self.ok:
            return "FAIL"
        return "WARN" if self.faithful == "warn" else "PASS"

    def record(self) -> VerdictRecord:
        """The verdict as ``metrics.json`` records it (``verdict``)."""
        return VerdictRecord(
            ok=self.ok,
            status=self.status,
            stable=self.stable,
            faithful=self.faithful,
            text=self.text,
            failures=list(self.failures),
            warnings=list(self.warnings),
        )

    def to_dict(self) -> dict[str, Any]:
        """The ``verdict`` section of ``metrics.json``."""
        return self.record().to_json()


_ADVICE = {
    "dtw": "the rollouts leave the demos' path: record more demos (from starts like the ones that fail), "
    "cut the demos where they pass one state with different velocities (segments file), or train longer",
    "end": "the rollouts are not at the demos' end when the demos are: the skill is too slow or stops "
    "elsewhere; try the tanh primitive (it keeps its speed near the target) or train longer",
    "duration": "the skill's timing is not the demos': the tanh primitive's speed floor sets the final "
    "approach; the linear primitive slows down exponentially near the target; or try another primitive",
    "period": "the cycle runs at another period than the demos': give more laps per demo or more demos, or "
    "train longer",
    "shape": "the cycle's loop is not the demos': give more laps per demo, cut the approach off (segments "
    "file), or train longer",
    "centre": "set the target inside the demonstrated loop",
    "dtw_worst": "one start's rollout goes elsewhere than its demo (the figure's note names the demo): where "
    "demos from nearby starts take different routes, the field can follow one route only, so make them "
    "separate skills (segments file) or record demos that agree; else record more demos from starts "
    "like that one",
}
_ADVICE["frechet"] = _ADVICE["dtw"]
_ADVICE["end_rot"] = _ADVICE["end"]
_ADVICE["amplitude"] = _ADVICE["tilt"] = _ADVICE["shape"]


def _stability(
    checks: dict[str, Any], metrics: dict[str, Any], settings: dict[str, Any], is_cycle: bool
) -> tuple[list[str], str]:
    """The stability failures and the condition checked ("to the target within …")."""
    fail: list[str] = []
    n = int(checks.get("n_random", 0))
    conv = metrics.get("convergence_rate")
    where = (
        f"to the limit cycle (latent orbital distance ≤ {settings['tol_cycle']})"
        if is_cycle
        else f"to the target within {settings['tol_pos_m']} m and {settings['tol_rot_rad']} rad"
    )
    if conv is None or conv < 1.0:
        fail.append(
            f"Stability check failed: only {checks.get('n_converged', 0)} of {n} random starts in the "
            f"workspace converged {where} within {checks.get('horizon_s', 0):.3g} s."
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
    refused = int(checks.get("runtime_refused", 0) or 0)
    if refused:
        fail.append(
            f"Stability check failed: the runtime refused to command at {refused} state(s) the rollouts "
            "reached (the field is not finite there)."
        )
    mdet = metrics.get("min_det_jacobian")
    if mdet is None or not math.isfinite(mdet) or mdet <= 0:
        at = checks.get("min_det_at")
        at_s = "" if at is None else " at chart point [" + ", ".join(f"{a:.3g}" for a in at) + "]"
        fail.append(
            f"det J ≤ 0 somewhere: min det J = {mdet if mdet is None else f'{mdet:.3g}'}{at_s}; the flow "
            "folds there and is not a diffeomorphism, so stability is not guaranteed."
        )
    return fail, where


def _context_warnings(metrics: dict[str, Any], context: dict[str, Any]) -> list[str]:
    warn: list[str] = []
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
    return warn + [f"Training: {w}" for w in context.get("train_warnings", [])]


def _fidelity_lines(fid: Fidelity | None) -> tuple[list[str], list[str]]:
    """Failures and warnings of the faithful judgement: which figure, and what to try."""
    if fid is None:
        return [], []
    fail = [f"Not faithful: {c.sentence()}. Try: {_ADVICE.get(c.name, 'more demos')}." for c in fid.failed()]
    warn = [
        f"Fidelity: {c.sentence()}. If it matters: {_ADVICE.get(c.name, 'more demos')}." for c in fid.warned()
    ]
    return fail, warn


def _stable_text(checks: dict[str, Any], where: str, stable: bool) -> str:
    if not stable:
        return "Stable: NO (see the failures)."
    return (
        f"Stable: yes: {checks.get('n_random', 0)} random starts, {checks.get('perturbed_total', 0)} "
        f"perturbed starts and {checks.get('push_total', 0)} pushes all converged {where}."
    )


def _figure_short(c: Comparison) -> str:
    """One figure in a few words: ``DTW per sample 1.4× the demos' spread``, ``cycle period +4.5 %``."""
    if not math.isfinite(c.ratio):
        return f"{c.label} not measurable"
    if c.kind == "relative":
        return f"{c.label} {c.ratio - 1:+.1%} off the demos'"
    return f"{c.label} {c.ratio:.2g}× the demos' spread"


def _faithful_text(fid: Fidelity | None) -> str:
    if fid is None:
        return "Faithful: not measured."
    figs = "; ".join(_figure_short(c) for c in fid.comparisons if c.kind != "check")
    if fid.status == "good":
        return f"Faithful: yes: every figure is within the demos' own spread ({figs})."
    bad = fid.failed() or fid.warned()
    names = ", ".join(c.label for c in bad)
    if fid.status == "fail":
        return f"Faithful: NO: {names} clearly outside the demos' own spread ({figs})."
    return f"Faithful: borderline: {names} between 1× and 2× the demos' spread ({figs})."


def assess(
    metrics: dict[str, Any],
    checks: dict[str, Any],
    settings: dict[str, Any],
    context: dict[str, Any],
    fidelity: Fidelity | None = None,
) -> Verdict:
    """Judge a skill: is it stable, and is it faithful to its demos (two judgements, issue 12).

    Stable fails on a failed stability check (a random, perturbed or pushed start that
    does not converge, a Lyapunov increase, a non-finite rollout) and on det J ≤ 0
    anywhere tested. Faithful fails on any fidelity figure beyond ``Thresholds.fail`` ×
    the demos' own spread (the period beyond ±10 %, a cycle centre outside the loop) and
    warns between; each failure says which figure and what to try. Warnings besides:
    velocity conflicts left in the data, fewer than 3 demonstrations, validation loss
    more than 3× the training loss, and the training stage's own warnings.

    Args:
        metrics: the metrics (``convergence_rate``, ``min_det_jacobian``, losses, ...).
        checks: the evaluation's checks (counts, ``lyapunov_decrease_rate``, ...).
        settings: the evaluation settings (tolerances, N).
        context: ``n_demos``, ``conflicts``, ``is_cycle``, ``train_warnings``.
        fidelity: the faithful figures (``None``: not judged).
    """
    stab_fail, where = _stability(checks, metrics, settings, bool(context.get("is_cycle")))
    fid_fail, fid_warn = _fidelity_lines(fidelity)
    warn = fid_warn + _context_warnings(metrics, context)
    stable = not stab_fail
    faithful: Status = fidelity.status if fidelity is not None else "good"
    text = _stable_text(checks, where, stable) + " " + _faithful_text(fidelity)
    n_fail = len(stab_fail) + len(fid_fail)
    if n_fail:
        text = f"The skill failed {n_fail} check(s). " + text
    if warn:
        text += f" Read the {len(warn)} warning(s) below."
    return Verdict(
        ok=not (stab_fail or fid_fail),
        text=text,
        failures=stab_fail + fid_fail,
        warnings=warn,
        stable=stable,
        faithful=faithful,
    )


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
    return file_sha256(path) if path.is_file() else None


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read ({exc}); re-run `lieskill train`") from exc


def _loss_rows(train_dir: Path) -> list[dict[str, Any]]:
    p = TrainedSkillDir(train_dir).metrics
    if not p.is_file():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def _figures(
    ev: Evaluation, rows: list[dict[str, Any]], summary: TrainSummary, tmp: Path
) -> list[FigureRef]:
    s = ev.settings
    tol = (
        f"latent orbital distance ≤ {s['tol_cycle']} (cycle radius 1)"
        if ev.is_cycle
        else f"{s['tol_pos_m']} m and {s['tol_rot_rad']} rad from the target"
    )
    out = [
        FigureRef(
            F.fig_fidelity(ev, tmp / "fidelity.png"),
            "Faithful: each rollout over its demo",
            f"One panel per demo ({ev.feature}, projected on the first two view dims): dashed grey the demo, "
            "solid the rollout from its first state at the demo's own time stamps"
            + (
                "; light grey: the rollout after the demo, where the cycle figures are measured"
                if ev.is_cycle
                else ""
            )
            + ". Last panel: every fidelity figure as a multiple of the demos' own spread (dashed: 1×, "
            "faithful; dotted: the failure threshold); green good, yellow warn, red fail.",
        ),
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
                F.fig_loss(rows, tmp / "loss.png", summary.best_epoch),
                "Training and validation loss",
                "Loss per epoch (normalised chart-velocity MSE, thesis eq. 3.19); the dotted line marks the "
                "best validation epoch, whose weights were kept.",
            ),
        )
    return out


def _report_doc(
    data: SkillData,
    ev: Evaluation,
    verdict: Verdict,
    parts: tuple[dict[str, Any], dict[str, Any], dict[str, Any], TrainSummary],
    split: tuple[list[int], list[int]],
    provenance: dict[str, Any],
) -> dict[str, Any]:
    """The content of ``metrics.json`` (before :func:`_clean`)."""
    metrics, checks, spec_d, summary = parts
    return {
        "skill": data.name,
        "group": data.group,
        "chart": data.chart,
        "primitive": spec_d.get("primitive"),
        "n_demos": len(ev.demo_chart),
        "verdict": verdict.to_dict(),
        **metrics,
        "metrics": metrics,
        "fidelity": {**ev.fidelity.to_dict(), "feature": ev.feature},
        "thresholds": asdict(ev.fidelity.thresholds),
        "per_demo": ev.per_demo,
        "train": checks.get("train"),
        "val": checks.get("val"),
        "checks": checks,
        "settings": ev.settings,
        "split": {
            "train": [data.demo_names[i] for i in split[0]],
            "val": [data.demo_names[i] for i in split[1]],
        },
        "config": {"field_spec": spec_d, "train_summary": summary.to_json()},
        "provenance": provenance,
    }


def _provenance(
    train_dir: Path, data: SkillData, summary: TrainSummary, data_now: str | None, extra: Provenance
) -> dict[str, Any]:
    return {
        "train_dir": str(train_dir.resolve()),
        "model_sha256": _sha256(TrainedSkillDir(train_dir).model),
        "field_spec_sha256": _sha256(TrainedSkillDir(train_dir).spec),
        "data_sha256": summary.data_sha256,
        "data_sha256_reported": data_now,
        "run_key": summary.run_key,
        "lieskill_version": summary.lieskill_version,
        "demos": data.demo_names,
        "dt": data.dt,
        "target": np.asarray(data.target).tolist(),
        "segment": {k: v for k, v in data.extra.items() if k != "bounds"},
        "sources": data.extra.get("sources"),
        **extra,
    }


def _headline(
    ev: Evaluation, summary: TrainSummary, verdict_parts: tuple[bool, Fidelity]
) -> dict[str, Any]:
    """The flat metrics (``metrics.json`` top level and ``metrics``; numbers go into the manifest)."""
    stable, fid = verdict_parts
    metrics = dict(ev.metrics)
    metrics["train_loss"] = summary.best_train_loss
    metrics["val_loss"] = summary.best_val_loss
    metrics["train_seconds"] = summary.train_seconds
    metrics["epochs"] = summary.epochs_run
    metrics["start_ramp_s"] = float(summary.start_ramp.tau_s)
    metrics["stable"] = stable
    metrics["faithful"] = fid.status != "fail"
    for c in fid.comparisons:
        metrics[f"fidelity_{c.name}_ratio"] = c.ratio if c.kind != "check" else float(c.status != "fail")
    th = fid.thresholds
    metrics["fidelity_threshold_faithful"] = th.faithful
    metrics["fidelity_threshold_fail"] = th.fail
    metrics["fidelity_threshold_period_good"] = th.period_good
    metrics["fidelity_threshold_period_fail"] = th.period_fail
    return metrics


def _write_files(
    ev: Evaluation,
    data: SkillData,
    doc: dict[str, Any],
    figs_in: tuple[list[dict[str, Any]], TrainSummary],
    verdict: Verdict,
    tmp: Path,
    say: Callable[[str], None],
    sim: Callable[[Path], list[str]] | None = None,
) -> SkillReport:
    """Figures, the rerun recording, ``metrics.json``, ``index.html`` (and the simulated arm) into ``tmp``.

    Returns:
        The report ``metrics.json`` holds (``doc`` completed and made JSON-safe).
    """
    rows, summary = figs_in
    folder = SkillReportDir(tmp)
    say(f"report {data.name}: figures")
    figs = _figures(ev, rows, summary, tmp)
    say(f"report {data.name}: rerun recording")
    rrd_ok = True
    try:
        from lieskill.reports.rerun_rec import write_recording

        pose = np.asarray(data.target, dtype=np.float64) if data.group.startswith("se3") else None
        write_recording(ev, folder.rerun, pose)
    except Exception as exc:  # a report without a recording is still a report
        rrd_ok = False
        verdict.warnings.append(f"Report: the rerun recording could not be written ({exc}).")
        log.warning("rerun recording failed: %s", exc)
    sections = sim(tmp) if sim is not None else []
    files = ReportFiles(
        html=folder.HTML,
        metrics=folder.METRICS,
        rerun=folder.RERUN if rrd_ok else None,
        figures=[f.path.name for f in figs],
        sim=folder.SIM_DOC if sim is not None else None,
    )
    report = SkillReport.from_document(
        _clean({**doc, "verdict": verdict.to_dict(), "files": files.to_json()})
    )
    folder.write(report)
    skill_page(report, figs, folder.html, sections)
    return report


def _sim_defaults(ev: Evaluation, checks: dict[str, Any], dt: float) -> dict[str, float]:
    """The report's push and perturbation, for the simulated arm (:mod:`lieskill.reports.sim_section`)."""
    extent = checks.get("pos_extent_m")
    st = ev.settings
    out = {"push_s": ev.push_step * dt, "perturb_rad": float(st["perturb_rot_rad"])}
    if isinstance(extent, (int, float)) and extent > 0:
        out["push_m"] = float(st["push_pos_frac"]) * float(extent)
        out["perturb_m"] = float(st["perturb_pos_frac"]) * float(extent)
    return out


def report_skill(
    train_dir: Path,
    data: SkillData,
    out_dir: Path,
    *,
    n_random: int = 1000,
    seed: int = 0,
    progress: Progress | RichProgress | None = None,
    model: StableVectorField | None = None,
    settings: EvalSettings | None = None,
    provenance: Provenance | None = None,
    thresholds: Thresholds | None = None,
    velocity_limits: VelocityLimits | None = None,
    sim: bool = False,
) -> SkillReport:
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
        thresholds: when a fidelity figure is good, warns or fails (DESIGN defaults;
            ``report.thresholds`` of ``lieskill.yaml``).
        velocity_limits: the command limits the artifact will record (the package stage's
            :func:`~lieskill.stages.package.velocity_limits`): the rollouts run with them.
        sim: also execute the skill on the simulated arm (``report.sim``; needs
            ``lieskill[sim]``): ``sim/`` and the "On a simulated arm" section.

    Returns:
        The report (:class:`~lieskill.stages.reported.SkillReport`: what ``metrics.json`` holds).

    Raises:
        InputError: the trained run is missing or unreadable.
        SimError: ``sim`` without PyBullet, or the arm cannot reach the skill's motion.
    """
    from lieskill.stages.train import load_trained

    say = _progress_fn(progress, data.name)
    train_dir, out_dir = Path(train_dir), Path(out_dir)
    spec_d = _read_json(TrainedSkillDir(train_dir).spec)
    summary = TrainedSkillDir(train_dir).read_summary()
    if model is None:
        _, model = load_trained(train_dir)
    model.eval()
    s = settings or EvalSettings(n_random=n_random, seed=seed)
    split = split_from_summary(data, summary)
    ev = evaluate_skill(
        model, data, split, s, lambda m: say(f"report {data.name}: {m}"), thresholds, velocity_limits
    )
    metrics, checks, verdict, data_now = _judge(ev, data, summary)
    prov = _provenance(train_dir, data, summary, data_now, provenance or {})
    doc = _report_doc(data, ev, verdict, (metrics, checks, spec_d, summary), split, prov)
    sim_fn = _sim_writer(model, data, ev, checks, velocity_limits, s.seed, say) if sim else None
    with atomic_directory(out_dir) as tmp:
        report = _write_files(ev, data, doc, (_loss_rows(train_dir), summary), verdict, tmp, say, sim_fn)
    say(f"report {data.name}: {report.verdict.status} -> {SkillReportDir(out_dir).html}")
    return report


def _judge(
    ev: Evaluation, data: SkillData, summary: TrainSummary
) -> tuple[dict[str, Any], dict[str, Any], Verdict, str | None]:
    """The headline metrics, the checks, the verdict and the data's hash now.

    A skill data hash that differs from the one recorded at training is a
    provenance warning of the verdict.
    """
    checks = dict(ev.checks)
    checks["push_step"] = ev.push_step
    metrics = _headline(ev, summary, (bool(checks.get("stable")), ev.fidelity))
    context = {
        "n_demos": len(ev.demo_chart),
        "conflicts": data.extra.get("conflicts", 0),
        "is_cycle": ev.is_cycle,
        "train_warnings": summary.warnings,
    }
    verdict = assess(metrics, checks, ev.settings, context, ev.fidelity)
    data_now = data.fingerprint()
    if summary.data_sha256 and data_now and data_now != summary.data_sha256:
        verdict.warnings.append(
            "Provenance: the skill data differs from the data the model was trained on "
            f"(sha256 {data_now[:12]}… now, {summary.data_sha256[:12]}… at training); "
            "re-run `lieskill train`."
        )
    return metrics, checks, verdict, data_now


def _sim_writer(
    model: StableVectorField,
    data: SkillData,
    ev: Evaluation,
    checks: dict[str, Any],
    velocity_limits: VelocityLimits | None,
    seed: int,
    say: Callable[[str], None],
) -> Callable[[Path], list[str]]:
    """What writes the simulated-arm section into the report folder being built (``report.sim``)."""
    from lieskill.reports.sim_section import section_html, simulate_into
    from lieskill.runtime import Skill

    manifest = {"kind": "skill", "name": data.name, "group": data.group, "chart": data.chart}
    dtype = next(model.parameters()).dtype
    policy = Skill(
        data.name, manifest, model, np.asarray(data.target), dtype=dtype, velocity_limits=velocity_limits
    )
    defaults = _sim_defaults(ev, checks, data.dt)

    def sim_fn(tmp: Path) -> list[str]:
        sim_dir = SkillReportDir(tmp).sim
        sim_doc = simulate_into(policy, sim_dir, defaults, seed, lambda m: say(f"report {data.name}: {m}"))
        return [section_html(sim_doc, sim_dir)]

    return sim_fn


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
    sim: Any = None,
    seed: int = 0,
) -> Path:
    """Write a task's ``index.html`` linking its skills' reports, with the task timeline.

    Args:
        task: task name.
        skill_reports: skill name → its report folder (with ``metrics.json``), in task order.
        out_dir: the task's folder (``index.html`` and ``timeline.png`` go here).
        segments_dir: the segment stage's folder (``cuts.json``, ``proposals.yaml``) for the timeline.
        skills_data: the skills' data (segment bounds, gripper signal) for the timeline.
        sim: a :class:`lieskill.runtime.Task` to execute on the simulated arm (``report.sim``):
            ``sim/`` and the "On a simulated arm" section (a door task opens a generated door).
        seed: the simulation's seed.

    Returns:
        The path of the task's ``index.html``.

    Raises:
        SimError: ``sim`` without PyBullet, or the arm cannot reach the task's motion.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    index = TaskReportDir(out_dir)
    links: list[SkillLink] = []
    reports: dict[str, SkillReport] = {}
    for name, folder in skill_reports.items():
        where = SkillReportDir(Path(folder))
        try:
            reports[name] = rep = where.read()
            v = rep.verdict
            ok, text, nw = v.ok, v.text, len(v.failures) + len(v.warnings)
        except InputError:
            ok, text, nw = False, "no report (run `lieskill report`)", 0
        links.append(SkillLink(name, os.path.relpath(where.html, out_dir), ok, text, nw))
    timeline = None
    if skills_data:
        rows = (
            _timeline_rows(segments_dir, skills_data)
            if segments_dir
            else _timeline_rows(Path("/nonexistent"), skills_data)
        )
        if rows:
            timeline = F.fig_task_timeline(task, rows, index.timeline)
    sections: list[str] = []
    if sim is not None:
        from lieskill.reports.sim_section import section_html, simulate_into

        first = reports.get(next(iter(skill_reports))) if skill_reports else None
        defaults = _report_sim_defaults(first) if first is not None else {}
        with atomic_directory(index.sim) as tmp:
            sim_doc = simulate_into(sim, tmp, defaults, seed)
        sections.append(section_html(sim_doc, index.sim))
    elif index.sim.is_dir():
        shutil.rmtree(index.sim)  # a simulation of an earlier run: not of these skills
    with atomic_file(index.html) as tmp:
        task_page(task, links, tmp, timeline, sections)
    return index.html


def _report_sim_defaults(report: SkillReport) -> dict[str, float]:
    """A written report's push and perturbation (its settings and checks), for a task's simulated arm."""
    try:
        rep = report.document
        st, ck = rep["settings"], rep["checks"]
        extent, dt = float(ck["pos_extent_m"]), float(rep["provenance"]["dt"])
        return {
            "push_s": float(ck["push_step"]) * dt,
            "push_m": float(st["push_pos_frac"]) * extent,
            "perturb_m": float(st["perturb_pos_frac"]) * extent,
            "perturb_rad": float(st["perturb_rot_rad"]),
        }
    except (ValueError, KeyError, TypeError):
        return {}

"""Self-contained HTML report pages (images as base64 data URIs: open from disk, no network).

:func:`skill_page` renders one skill's ``index.html``: the verdict in plain
language first, then the warnings, the headline metrics with the tolerances and
N used, the figures, the per-demo metrics table, the configuration and the data
provenance. :func:`task_page` renders a task's index linking its skills.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lieskill.fidelity.metrics import PER_DEMO_METRICS
from lieskill.stages.reported import SkillReport

__all__ = ["FigureRef", "SkillLink", "skill_page", "task_page"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0 auto;max-width:1200px;
padding:1em 2em;color:#222;line-height:1.45}
h1{margin-bottom:.2em} h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.6em}
.verdict{padding:1em 1.2em;border-radius:6px;font-size:1.15em;margin:1em 0}
.ok{background:#e6f4ea;border:2px solid #2e7d32} .fail{background:#fdecea;border:2px solid #c62828}
.warnv{background:#fff8e1;border:2px solid #f9a825}
td.good{background:#e6f4ea} td.warn{background:#fff8e1} td.fail{background:#fdecea}
.warn{background:#fff8e1;border-left:5px solid #f9a825;padding:.4em .8em;margin:.3em 0}
.bad{background:#fdecea;border-left:5px solid #c62828;padding:.4em .8em;margin:.3em 0}
table{border-collapse:collapse;font-size:.9em;margin:.5em 0} td,th{border:1px solid #ccc;padding:.25em .6em;
text-align:right} th{background:#f3f3f3} td.l,th.l{text-align:left}
figure{margin:1.2em 0} figure img{max-width:100%;border:1px solid #eee} figcaption{font-size:.9em;color:#555}
pre{background:#f7f7f7;padding:.8em;overflow:auto;font-size:.8em;max-height:30em}
.muted{color:#777;font-size:.9em}
"""


@dataclass
class FigureRef:
    """A figure of the page.

    Attributes:
        path: the PNG (embedded as a data URI).
        title: heading.
        caption: what it shows and how to read it.
    """

    path: Path
    title: str
    caption: str


@dataclass
class SkillLink:
    """A skill entry of a task index.

    Attributes:
        name: skill name.
        href: relative link to its ``index.html``.
        ok: verdict.
        verdict: verdict text.
        n_warnings: number of warnings.
    """

    name: str
    href: str
    ok: bool
    verdict: str
    n_warnings: int


def _e(x: object) -> str:
    return html.escape(str(x))


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _fmt(v: object) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return _e(v)


_CHECK_JS = (
    "<script>window.addEventListener('load',function(){var im=document.images,ok=0;"
    "for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0){ok++;}}"
    "document.body.setAttribute('data-images-total',im.length);"
    "document.body.setAttribute('data-images-loaded',ok);});</script>"
)
"""Marks on ``<body>`` how many images decoded (read back by the headless-browser test)."""


def _head(title: str) -> str:
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>"
    )


def _table(rows: Sequence[Sequence[object]], header: Sequence[str], left: int = 1) -> str:
    out = ["<table><tr>"]
    out += [f"<th class='{'l' if i < left else ''}'>{_e(h)}</th>" for i, h in enumerate(header)]
    out.append("</tr>")
    for r in rows:
        out.append("<tr>")
        out += [f"<td class='{'l' if i < left else ''}'>{_fmt(v)}</td>" for i, v in enumerate(r)]
        out.append("</tr>")
    out.append("</table>")
    return "".join(out)


_HEADLINE = [
    ("rmse_pos_m", "position RMSE vs the demos (m)"),
    ("demo_rmse_pos_m", "the demos' own position RMSE to their nearest other demo (m)"),
    (
        "rmse_floor_pos_m",
        "the least position RMSE any skill can have: demos that start together share one rollout (m)",
    ),
    ("rmse_rot_rad", "rotation RMSE vs the demos (rad)"),
    ("dtw_pos_m", "DTW distance / demo length (m)"),
    ("frechet_pos_m", "discrete Fréchet distance (m)"),
    ("final_pos_err_m", "final position error vs the demo end (m)"),
    ("final_rot_err_rad", "final rotation error vs the demo end (rad)"),
    ("convergence_rate", "share of random starts that converge"),
    ("min_det_jacobian", "min det J of the flow over the dense grid"),
    ("cycle_period_s", "rollout cycle period (s)"),
    ("demo_cycle_period_s", "demos' cycle period (s)"),
    ("cycle_radius_err_m", "cycle radius error (m)"),
    ("cycle_height_dev_m", "mean distance from the demos' cycle plane (m)"),
    ("stable", "stable (every tested start converged, det J > 0)"),
    ("faithful", "faithful (no fidelity figure fails)"),
    ("train_loss", "training loss (best epoch)"),
    ("val_loss", "validation loss (best epoch)"),
    ("epochs", "epochs run"),
    ("train_seconds", "training time (s)"),
    ("start_ramp_s", "start ramp τ (s): velocity × (1 − exp(−(t/τ)²)) after the start; 0: none"),
]


def _fig_value(f: dict[str, Any], key: str) -> str:
    v, unit = f.get(key), f.get("unit", "")
    if v is None:
        return "–"
    if unit == "m":
        return f"{1000 * float(v):.2f} mm"
    if unit == "s":
        return f"{float(v):.3f} s"
    return f"{float(v):.4g}{' ' + unit if unit else ''}"


def _faithful_section(report: dict[str, Any]) -> str:
    """The faithful judgement: every fidelity figure next to the demos' own, with its status."""
    fid = report.get("fidelity") or {}
    th = report.get("thresholds") or {}
    out = [
        "<h2 id='faithful'>Faithful: the skill against the demos' own spread</h2>",
        f"<p>Measured on {_e(fid.get('feature', 'positions'))} of a rollout from every demo's first state, "
        "at that demo's own time stamps (DESIGN \"Fidelity\"). The demos' spread of a figure: for each demo, "
        "its nearest other demo's value; the median over the demos. Good ≤ "
        f"{_e(th.get('faithful', 1.0))}× the spread, warn ≤ {_e(th.get('fail', 2.0))}×, fail beyond; "
        f"the cycle period good within ±{float(th.get('period_good', 0.05)):.0%}, fail beyond "
        f"±{float(th.get('period_fail', 0.1)):.0%} (thresholds: <code>report.thresholds</code> in "
        "lieskill.yaml).</p>",
        "<table id='fidelity'><tr><th class='l'>figure</th><th>skill</th><th>demos' own</th><th>ratio</th>"
        "<th class='l'>status</th><th class='l'>note</th></tr>",
    ]
    for f in fid.get("figures", []):
        ratio = f.get("ratio")
        rtxt = (
            "–"
            if ratio is None
            else (f"{ratio:.2f}×" if f.get("kind") == "distance" else f"{ratio - 1:+.1%}")
        )
        if f.get("kind") == "check":
            val, ref, rtxt = "–", "–", "–"
        else:
            val, ref = _fig_value(f, "value"), _fig_value(f, "reference")
        st = str(f.get("status"))
        out.append(
            f"<tr><td class='l'>{_e(f.get('label'))}</td><td>{val}</td><td>{ref}</td><td>{rtxt}</td>"
            f"<td class='l {st}'>{_e(st)}</td><td class='l'>{_e(f.get('note') or '')}</td></tr>"
        )
    out.append("</table>")
    return "".join(out)


def _ratio_text(v: object) -> str:
    return "–" if not isinstance(v, (int, float)) or not math.isfinite(v) else f"{float(v):.2f}×"


def _selection_section(doc: dict[str, Any]) -> str:
    """Model selection: every candidate trained, its validation figures, and the one kept ("" if none).

    The score is the number of figures the validation verdict fails (DTW, the worst start's DTW,
    Fréchet, end, arrival per block; a warning counts by how far into the warning band it is;
    one more when a workspace start has not converged in time); files of an earlier version
    scored the DTW ratios' sum.
    """
    summary = (doc.get("config") or {}).get("train_summary") or {}
    cands = summary.get("candidates") or []
    if not cands:
        return ""
    chosen = summary.get("selected_candidate")
    rows = []
    for c in cands:
        figs = c.get("figures") or {b: {"dtw": r} for b, r in (c.get("ratios") or {}).items()}
        per = "; ".join(
            f"{b}: " + ", ".join(f"{k} {_ratio_text(v)}" for k, v in f.items()) for b, f in figs.items()
        )
        over = ", ".join(f"{k}={v}" for k, v in (c.get("overrides") or {}).items())
        over = over or "the base configuration"
        mark = "kept" if c.get("index") == chosen else ""
        seconds = _fmt(c.get("train_seconds"))
        conv = c.get("converged")
        # rounded down: one start of 256 that did not converge is 99.6 %, not 100 %
        conv_text = "–" if not isinstance(conv, (int, float)) else f"{math.floor(1000 * conv) / 10:g} %"
        rows.append([c.get("index"), over, _fmt(c.get("score")), per, conv_text, seconds, mark])
    text = (
        "<h2 id='selection'>Model selection</h2><p>Every candidate was trained, rolled out from the "
        "validation demos' starts and judged as this report judges the skill: per block and figure, the "
        "ratio to the demos' spread. The one with the lowest score was kept: the number of figures that "
        "fail (beyond 2× the spread), a warning counted by how far into the warning band it is, "
        "and one more when a random start of the workspace box has not converged within twice the "
        "longest demo (ties: the lower sum of the DTW ratios).</p>"
    )
    header = ["candidate", "configuration", "score", "ratios per block", "converged", "train s", ""]
    return text + _table(rows, header, left=4)


def _stable_section(report: SkillReport) -> str:
    """The stable judgement's evidence: random, perturbed and pushed starts, Lyapunov, det J."""
    ck, mt = report.document.get("checks", {}), report.metrics
    lyap = ck.get("lyapunov_decrease_rate")
    rows = [
        ("random starts converged", f"{ck.get('n_converged')} of {ck.get('n_random')}"),
        ("perturbed starts converged", f"{ck.get('perturbed_converged')} of {ck.get('perturbed_total')}"),
        ("pushed rollouts converged", f"{ck.get('push_converged')} of {ck.get('push_total')}"),
        ("Lyapunov decrease (share of points)", "n/a (limit cycle)" if lyap is None else f"{lyap:.3f}"),
        ("rollouts from the demo starts finite", _fmt(ck.get("rollouts_finite"))),
        ("min det J (grid, slices, demo samples)", _fmt(mt.get("min_det_jacobian"))),
    ]
    stable = report.verdict.stable is not False
    return f"<h2 id='stable'>Stable: {'yes' if stable else 'NO'}</h2>" + _table(rows, ["check", "result"])


def _tolerances(report: dict[str, Any]) -> str:
    """The stability checks' tolerances and sizes, in one paragraph."""
    s = report["settings"]
    tol = (
        f"Tolerances: point primitives converge within {s['tol_pos_m']} m and {s['tol_rot_rad']} rad "
        f"of the target (extra dims {s['tol_lin']}× their scale); limit cycles within a latent "
        f"orbital distance of {s['tol_cycle']} (cycle radius 1). N = {s['n_random']} random starts "
        f"in the workspace box (the demos' bounding box enlarged by {s['box_margin']:.0%} of its range "
        f"per side), horizon {report['checks'].get('horizon_s', 0):.3g} s "
        f"({s['horizon_factor']}× the longest demo). det J on a grid of "
        f"{report['checks'].get('grid_per_dim')} points per chart dim, the slices and every demo sample "
        f"({report['checks'].get('det_points')} points). Perturbed starts: ±{s['perturb_pos_frac']:.0%} "
        f"of the position extent and {s['perturb_rot_rad']} rad; push: {s['push_pos_frac']:.0%} and "
        f"{s['push_rot_rad']} rad at step {report['checks'].get('push_step')}; seed {s['seed']}."
    )
    return f"<p id='tolerances' class='muted'>{_e(tol)}</p>"


def skill_page(
    report: SkillReport, figures: Sequence[FigureRef], out: Path, sections: Sequence[str] = ()
) -> Path:
    """Write a skill's ``index.html``.

    Args:
        report: the report (its verdict and metrics; from its document the fidelity figures,
            per demo, settings, checks, config and provenance).
        figures: the figures to embed, in order.
        out: the HTML file to write.
        sections: more sections (HTML) after the two judgements, e.g. "On a simulated arm"
            (:func:`lieskill.reports.sim_section.section_html`).

    Returns:
        ``out``.
    """
    v, doc = report.verdict, report.document
    parts = [_head(f"lieskill report: {report.skill}")]
    parts.append(f"<h1>Skill <code>{_e(report.skill)}</code></h1>")
    parts.append(
        f"<p class='muted'>group {_e(report.group)}, {_e(report.n_demos)} demos, "
        f"generated by lieskill {_e(doc.get('provenance', {}).get('lieskill_version', '?'))}</p>"
    )
    cls = {"PASS": "ok", "WARN": "warnv"}.get(v.status, "fail")
    parts.append(f"<div id='verdict' class='verdict {cls}'><b>Verdict: {v.status}.</b> {_e(v.text)}</div>")

    parts.append("<h2 id='warnings'>Warnings</h2>")
    if v.failures or v.warnings:
        parts += [f"<div class='bad'>{_e(w)}</div>" for w in v.failures]
        parts += [f"<div class='warn'>{_e(w)}</div>" for w in v.warnings]
    else:
        parts.append("<p>No warnings.</p>")
    parts.append(_faithful_section(doc))
    parts.append(_stable_section(report))
    parts.append(_selection_section(doc))
    parts.extend(sections)

    parts.append("<h2>Headline metrics</h2>")
    mt = report.metrics
    rows = [(label, key, mt.get(key)) for key, label in _HEADLINE if key in mt]
    parts.append(_table(rows, ["metric", f"name in {report.files.metrics}", "value"], left=2))
    parts.append(_tolerances(doc))

    split_rows = []
    for role in ("train", "val"):
        sec = doc.get(role)
        if sec:
            split_rows.append([role, *[sec.get(k) for k in PER_DEMO_METRICS]])
    if split_rows:
        parts.append("<p>Averages over the training and the validation demos:</p>")
        parts.append(_table(split_rows, ["demos", *PER_DEMO_METRICS]))

    parts.append("<h2>Figures</h2>")
    for f in figures:
        parts.append(
            f"<figure><h3>{_e(f.title)}</h3><img src='{_data_uri(f.path)}' alt='{_e(f.title)}'>"
            f"<figcaption>{_e(f.caption)} <span class='muted'>({_e(f.path.name)})</span>"
            "</figcaption></figure>"
        )

    parts.append("<h2>Metrics per demo</h2>")
    pd_rows = [
        [r["demo"], r["split"], r["samples"], *[r.get(k) for k in PER_DEMO_METRICS]] for r in doc["per_demo"]
    ]
    parts.append(_table(pd_rows, ["demo", "split", "samples", *PER_DEMO_METRICS], left=2))

    parts.append("<h2>Checks</h2>")
    ck = {k: val for k, val in doc["checks"].items() if not isinstance(val, (list, dict))}
    parts.append(_table(list(ck.items()), ["check", "value"]))
    parts.append("<h2>Configuration</h2><pre>" + _e(json.dumps(doc.get("config", {}), indent=2)) + "</pre>")
    parts.append(
        "<h2>Data provenance</h2><pre>" + _e(json.dumps(doc.get("provenance", {}), indent=2)) + "</pre>"
    )
    parts.append(_CHECK_JS + "</body></html>")
    out.write_text("\n".join(parts), encoding="utf-8")
    return out


def task_page(
    task: str,
    skills: Sequence[SkillLink],
    out: Path,
    timeline: Path | None = None,
    sections: Sequence[str] = (),
) -> Path:
    """Write a task's index page linking its skills' reports (the task timeline figure, more ``sections``)."""
    ok = all(s.ok for s in skills)
    parts = [_head(f"lieskill task: {task}")]
    parts.append(f"<h1>Task <code>{_e(task)}</code></h1>")
    n_ok = sum(s.ok for s in skills)
    text = (
        f"All {len(skills)} skills passed." if ok else f"{len(skills) - n_ok} of {len(skills)} skills failed."
    )
    parts.append(
        f"<div id='verdict' class='verdict {'ok' if ok else 'fail'}'><b>{'PASS' if ok else 'FAIL'}.</b> "
        f"{_e(text)}</div>"
    )
    rows = "".join(
        f"<tr><td class='l'><a href='{_e(s.href)}'>{_e(s.name)}</a></td>"
        f"<td class='l'>{'PASS' if s.ok else 'FAIL'}"
        f"</td><td>{s.n_warnings}</td><td class='l'>{_e(s.verdict)}</td></tr>"
        for s in skills
    )
    parts.append(
        "<table><tr><th class='l'>skill</th><th class='l'>verdict</th><th>warnings</th>"
        f"<th class='l'>summary</th></tr>{rows}</table>"
    )
    parts.extend(sections)
    if timeline is not None and timeline.exists():
        parts.append(
            f"<h2>Timeline</h2><figure><img src='{_data_uri(timeline)}' alt='task timeline'>"
            "<figcaption>Every demo with the skill segments (bars, cuts as black lines), the gripper "
            "signal, gripper events and dwells (triangles) and the velocity conflicts segmentation "
            "found (red crosses).</figcaption></figure>"
        )
    parts.append(_CHECK_JS + "</body></html>")
    out.write_text("\n".join(parts), encoding="utf-8")
    return out

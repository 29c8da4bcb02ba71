"""Shared helpers of the LASA and pouring benchmarks: machine notes, training, batched rollouts, output."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import subprocess
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from lieskill.schemas.skill import ModelConfig, TrainConfig
from lieskill.skill.fast import CompiledField
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import load_trained, train_skill
from lieskill.stages.trained import TrainSummary

__all__ = [
    "machine_info",
    "markdown_table",
    "rollout_chart",
    "rollout_group",
    "text_table",
    "train_field",
    "write_results",
]

BENCH_DIR = Path(__file__).resolve().parent
REPO = BENCH_DIR.parent


def machine_info() -> dict[str, Any]:
    """Platform, CPU count, torch version, load average, uptime line and the repo commit."""
    info: dict[str, Any] = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    try:
        info["loadavg"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover - not on every platform
        info["loadavg"] = None
    for key, cmd in (("uptime", ["uptime"]), ("git_commit", ["git", "-C", str(REPO), "rev-parse", "HEAD"])):
        try:
            info[key] = subprocess.run(cmd, capture_output=True, text=True, timeout=5).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            info[key] = None
    return info


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Torch on one thread (small ops: on the shared VM two threads ran several times slower)."""
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(prev)


def train_field(
    data: SkillData, model: ModelConfig, train: TrainConfig, out_dir: Path | None = None
) -> tuple[CompiledField, TrainSummary, float]:
    """Train ``data`` and return (the compiled field, the training summary, wall seconds).

    ``out_dir`` None: a temporary folder, removed afterwards.
    """
    t0 = time.perf_counter()
    if out_dir is None:
        with tempfile.TemporaryDirectory(prefix="lieskill-bench-") as tmp:
            res = train_skill(data, model, train, Path(tmp) / data.name)
            _, net = load_trained(res.out_dir)
    else:
        res = train_skill(data, model, train, out_dir / data.name)
        _, net = load_trained(res.out_dir)
    wall = time.perf_counter() - t0
    return CompiledField(net), res.summary, wall


def rollout_chart(
    fast: CompiledField, y0: NDArray[np.floating], dt: NDArray[np.floating] | float, steps: int
) -> NDArray[np.float64]:
    """Chart-space Euler rollouts ŷ ← ŷ + Δt·svf(ŷ) of all starts at once (exact on Rⁿ).

    With the field's start ramp, as the runtime executes it: step t integrates
    ``[tΔt, (t+1)Δt]`` with the warped step (:meth:`~lieskill.skill.ramp.StartRamp.step_dt`).

    Args:
        fast: the compiled field.
        y0: (N, m) chart starts.
        dt: the step, a scalar or (N,) per start.
        steps: number of steps.

    Returns:
        (steps + 1, N, m) chart states, starts first.
    """
    y = torch.as_tensor(np.asarray(y0), dtype=torch.float64)
    h = np.broadcast_to(np.asarray(dt, np.float64), (y.shape[0],)).copy()
    ramp = fast.model.ramp
    out = np.empty((steps + 1, *y.shape))
    out[0] = y.numpy()
    with torch.no_grad(), one_thread():
        for t in range(steps):
            ht = ramp.warped_array(h * (t + 1)) - ramp.warped_array(h * t) if ramp.active else h
            y = y + torch.from_numpy(ht)[:, None] * fast(y).to(torch.float64)
            out[t + 1] = y.numpy()
    return out


def rollout_group(
    fast: CompiledField,
    group: Any,
    target: torch.Tensor,
    x0: torch.Tensor,
    dt: float,
    steps: int,
    keep: int | None = None,
    tol: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """Group Euler rollouts x ← x·exp(Δt·ξ(x)) of all starts at once (thesis eq. 3.20).

    With the field's start ramp, as the runtime executes it (the warped step of
    :meth:`~lieskill.skill.ramp.StartRamp.step_dt`).

    Args:
        fast: the compiled field (chart velocities at chart points Log_{x_H}(x)).
        group: the lieskill group (its ``log_at``, ``chart_to_body``, ``compose``, ``exp``).
        target: x_H (rep,).
        x0: (N, rep) starts.
        dt: the step (s).
        steps: number of steps.
        keep: record the states of the first ``keep`` steps (None: all).
        tol: success threshold on ‖log(x_H⁻¹·x)‖ (None: no hit tracking).

    Returns:
        (recorded states (min(keep, steps) + 1, N, rep), first step with error < tol
        per start (−1: never), the error ‖log(x_H⁻¹·x)‖ at the end (N,)).
    """
    x = x0.to(torch.float64)
    tgt = target.to(torch.float64)
    keep = steps if keep is None else min(keep, steps)
    rec = np.empty((keep + 1, *x.shape))
    rec[0] = x.numpy()
    hit = np.full(x.shape[0], -1, dtype=np.int64)

    def err(x: torch.Tensor) -> torch.Tensor:
        return group.log(group.between(tgt.expand_as(x), x)).norm(dim=-1)  # type: ignore[no-any-return]

    if tol is not None:
        hit[(err(x) < tol).numpy()] = 0
    with torch.no_grad(), one_thread():
        for t in range(steps):
            y = group.log_at(x, tgt)
            yd = fast(y).to(torch.float64)
            h = fast.model.ramp.step_dt(t * dt, dt)
            x = group.normalize(group.compose(x, group.exp(h * group.chart_to_body(y, yd))))
            if t < keep:
                rec[t + 1] = x.numpy()
            if tol is not None:
                new = (hit < 0) & (err(x) < tol).numpy()
                hit[new] = t + 1
    return rec, hit, err(x).numpy()


def kept_model(summary: Any) -> str:
    """Which model selection kept (``train_summary``'s ``selected_candidate``), in words."""
    k = getattr(summary, "selected_candidate", None)
    cands = getattr(summary, "candidates", None) or []
    if k is None or not cands:
        return "single"
    over = cands[k].overrides if k < len(cands) else {}
    if not over:
        return "velocity"
    return "trajectory" if float(over.get("trajectory_weight", 0.0)) > 0 else f"candidate {k}"


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if not np.isfinite(v):
            return str(v)
        return f"{v:.{digits}g}" if abs(v) < 1e-2 and v != 0 else f"{v:.{digits}f}".rstrip("0").rstrip(".")
    return str(v)


def text_table(rows: Sequence[dict[str, Any]], cols: Sequence[str]) -> str:
    """A plain aligned table for the terminal."""
    cells = [[_fmt(r.get(c)) for c in cols] for r in rows]
    w = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    lines = ["  ".join(c.rjust(w[i]) for i, c in enumerate(cols))]
    lines += ["  ".join(row[i].rjust(w[i]) for i in range(len(cols))) for row in cells]
    return "\n".join(lines)


def markdown_table(rows: Sequence[dict[str, Any]], cols: Sequence[str]) -> str:
    """A GitHub Markdown table."""
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def machine_markdown(m: dict[str, Any]) -> str:
    """The machine notes as a Markdown list."""
    return "\n".join(
        [
            f"- platform: `{m.get('platform')}`, Python {m.get('python')}, torch {m.get('torch')}",
            f"- CPUs: {m.get('cpu_count')} (torch's default threads {m.get('torch_threads')}; "
            f"training uses its own `threads`); load average at start "
            f"{m.get('loadavg')} (`{m.get('uptime')}`) — the machine is shared with other jobs",
            f"- date: {m.get('date_utc')}, commit `{m.get('git_commit')}`",
        ]
    )


def write_results(out: Path, stem: str, payload: dict[str, Any], markdown: str) -> tuple[Path, Path]:
    """Write ``out/stem.json`` and ``out/stem.md``; return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    js, md = out / f"{stem}.json", out / f"{stem}.md"
    js.write_text(json.dumps(payload, indent=2, default=_json_default) + "\n")
    md.write_text(markdown.rstrip() + "\n")
    return js, md


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")

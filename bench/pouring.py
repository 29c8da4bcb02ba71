"""Pouring benchmark: real human SE(3) demonstrations, lieskill's default configuration on SE3.

Data: ``pouring/Pouring.npy`` in the data folder (``--data``, else ``$LIESKILL_DATA``, else
``../shared/data`` next to the repository; never copied into the repository): 63 demos of
x, y, z (m) and Euler angles (a, b, c) with R = Rz(c)·Ry(b)·Rx(a), sampled at 100 Hz.
The goal x_H is the Karcher mean of the 63 final poses on SE3. Chart states are the
decoupled chart at x_H (Savitzky–Golay smoothed, window 25, order 3, as in thesis §5.1),
chart velocities their SG derivative.

Protocol: train on the demos with index % 3 != 0 (42), hold out every third (21; the
held-out demos are never seen in training nor used for model selection: the validation
loss is the training demos' loss). Group Euler rollouts x ← x·exp(Δt·ξ(x)), Δt = 0.01 s:

- ``success_demo_starts``: share of the 63 demo starts with ‖log(x_H⁻¹·x)‖ < 0.01 within
  1500 steps; ``success_random_starts``: the same for 100 random starts around them (a
  random demo start, position + N(0, σ_p²) per axis, orientation · exp(N(0, σ_r²) per axis),
  σ_p = 3 cm, σ_r = 0.15 rad, seed 0);
- on the held-out demos (rollout from the demo's start for its length): ``dtw_pos_m``
  (DTW of the position paths / demo length), ``rmse_pos_m``, ``final_pos_err_m`` and
  ``final_rot_err_rad`` (last rollout sample vs the demo's last sample);
- ``end_pos_err_m`` / ``end_rot_err_rad``: distance to the goal after 1500 steps (median
  and max over all 163 starts); ``train_s``: training wall time; ``ramp_s``: the fitted start ramp τ (s);
- DESIGN's fidelity on the held-out demos (``fidelity.judge.judge_paths``): ``spread`` (each
  held-out demo's DTW per sample to its nearest other held-out demo, median), ``ratio`` (the
  rollouts' median DTW per sample over it) and the report's ``status``, for positions and for
  rotations (rotation vectors of the chart at the goal, rad).

The model is ``ModelConfig(group="se3", primitive=...)`` and the training ``TrainConfig()``
with the protocol's ``val_fraction = 0`` and one thread: nothing set for this data set.

    .venv/bin/python bench/pouring.py [--data DIR] [--quick] [--primitive tanh|linear]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation

from _common import (
    REPO,
    kept_model,
    machine_info,
    machine_markdown,
    markdown_table,
    rollout_group,
    text_table,
    train_field,
    write_results,
)
from lieskill.fidelity.judge import judge_paths
from lieskill.fidelity.metrics import dtw_distance, quat_angle
from lieskill.fidelity.metrics import final_pos_err as final_error
from lieskill.fidelity.metrics import rmse_pos as rmse
from lieskill.lie import SE3
from lieskill.schemas.skill import ModelConfig, PrimitiveConfig, TrainConfig
from lieskill.stages.skilldata import SkillData

DT = 0.01
SUCCESS_TOL = 0.01
SUCCESS_STEPS = 1500
N_RANDOM = 100
SIGMA_POS = 0.03
SIGMA_ROT = 0.15
SG_WINDOW, SG_ORDER = 25, 3
QUICK_SECONDS = 60.0
PRIMITIVE = "tanh"
GROUP = SE3(chart="decoupled")


def model_config(primitive: str = PRIMITIVE) -> ModelConfig:
    """The default model on SE3 with the given primitive kind (the user's only choices)."""
    return ModelConfig(group="se3", primitive=PrimitiveConfig(kind=primitive))  # type: ignore[arg-type]


def train_config(max_seconds: float | None = None) -> TrainConfig:
    """The default training; the protocol validates on the training demos (held-out ones stay unseen)."""
    cfg: dict[str, Any] = {"val_fraction": 0.0, "threads": 1}
    if max_seconds is not None:
        cfg["max_seconds"] = max_seconds
    return TrainConfig.model_validate(cfg)


def data_file(arg: Path | None) -> Path:
    """``pouring/Pouring.npy`` under --data, $LIESKILL_DATA or ../shared/data (not checked)."""
    if arg is not None:
        root = arg
    elif os.environ.get("LIESKILL_DATA"):
        root = Path(os.environ["LIESKILL_DATA"])
    else:
        root = REPO.parent / "shared" / "data"
    return root / "pouring" / "Pouring.npy"


def load_pouring(path: Path) -> list[np.ndarray]:
    """The demos as (T, 7) poses [x, y, z, qx, qy, qz, qw] (R = Rz(c)·Ry(b)·Rx(a))."""
    raw = np.load(path, allow_pickle=True)
    out = []
    for d in raw:
        d = np.asarray(d, np.float64)
        q = Rotation.from_euler("xyz", d[:, 3:6]).as_quat()  # extrinsic x, y, z: Rz·Ry·Rx; xyzw
        out.append(np.concatenate([d[:, :3], q], 1))
    return out


def goal_pose(demos: list[np.ndarray]) -> torch.Tensor:
    """Karcher mean of the final poses on SE3."""
    finals = torch.as_tensor(np.stack([d[-1] for d in demos]))
    return GROUP.karcher_mean(finals)


def skilldata(demos: list[np.ndarray], goal: torch.Tensor, idx: list[int]) -> SkillData:
    """The demos ``idx`` as SE3 skill data at the goal (decoupled chart, SG states and velocities)."""
    states, vels, poses, di, fi = [], [], [], [], []
    for k, i in enumerate(idx):
        x = demos[i]
        y = GROUP.log_at(torch.as_tensor(x), goal).numpy()
        w = min(SG_WINDOW, len(y) - (1 - len(y) % 2))
        states.append(savgol_filter(y, w, SG_ORDER, axis=0))
        vels.append(savgol_filter(y, w, SG_ORDER, deriv=1, delta=DT, axis=0))
        poses.append(x)
        di.append(np.full(len(x), k))
        fi.append(np.arange(len(x)))
    n = sum(len(p) for p in poses)
    return SkillData(
        name="pouring",
        group="se3",
        chart="decoupled",
        target=goal.numpy(),
        states=np.concatenate(states),
        velocities=np.concatenate(vels),
        poses=np.concatenate(poses),
        gripper=np.zeros((n, 0)),
        demo_index=np.concatenate(di).astype(np.int64),
        frame_index=np.concatenate(fi).astype(np.int64),
        demo_names=[f"pouring_{i}" for i in idx],
        dt=DT,
    )


def random_starts(starts: torch.Tensor, n: int, seed: int = 0) -> torch.Tensor:
    """n random poses around random demo starts (σ_p = 3 cm per axis, σ_r = 0.15 rad per axis)."""
    g = torch.Generator().manual_seed(seed)
    pick = torch.randint(0, starts.shape[0], (n,), generator=g)
    base = starts[pick]
    dp = torch.randn(n, 3, generator=g, dtype=torch.float64) * SIGMA_POS
    dw = torch.randn(n, 3, generator=g, dtype=torch.float64) * SIGMA_ROT
    x = GROUP.compose(base, GROUP.exp(torch.cat([torch.zeros(n, 3, dtype=torch.float64), dw], 1)))
    return torch.cat([x[:, :3] + dp, x[:, 3:]], 1)


def evaluate(
    demos: list[np.ndarray],
    model: ModelConfig,
    train: TrainConfig,
    n_random: int = N_RANDOM,
    steps: int = SUCCESS_STEPS,
) -> dict[str, Any]:
    """Train on the demos with index % 3 != 0 and compute the metrics."""
    goal = goal_pose(demos)
    tr = [i for i in range(len(demos)) if i % 3 != 0]
    ho = [i for i in range(len(demos)) if i % 3 == 0]
    data = skilldata(demos, goal, tr)
    fast, summary, wall = train_field(data, model, train)
    starts = torch.as_tensor(np.stack([d[0] for d in demos]))
    rnd = random_starts(starts, n_random)
    x0 = torch.cat([starts, rnd])
    keep = 3 * max(len(demos[i]) for i in ho)  # past the demos: a late arrival is measured
    t0 = time.perf_counter()
    rec, hit, end_err = rollout_group(fast, GROUP, goal, x0, DT, steps, keep=keep, tol=SUCCESS_TOL)
    held: list[dict[str, float]] = []
    for i in ho:
        T = len(demos[i])
        r = rec[: min(T, rec.shape[0]), i]
        d = demos[i][: len(r)]
        held.append(
            {
                "dtw_pos_m": dtw_distance(r[:, :3], d[:, :3], normalise=len(d)),
                "rmse_pos_m": rmse(r[:, :3], d[:, :3]),
                "final_pos_err_m": final_error(r[:, :3], d[:, :3]),
                "final_rot_err_rad": float(quat_angle(r[-1, 3:], d[-1, 3:])),
            }
        )
    fid = _fidelity(demos, rec, ho, goal)
    nd = len(demos)
    row: dict[str, Any] = {
        "primitive": model.primitive.kind,
        "success_demo_starts": float(np.mean(hit[:nd] >= 0)),
        "success_random_starts": float(np.mean(hit[nd:] >= 0)) if n_random else None,
        "median_steps_to_success": float(np.median(hit[hit >= 0])) if (hit >= 0).any() else None,
    }
    for k in held[0]:
        row[k] = float(np.mean([h[k] for h in held]))
    for part in ("pos", "rot"):
        d = fid[part].get("dtw")
        assert d is not None
        row[f"spread_{part}"] = float(d.reference)
        row[f"ratio_{part}"] = float(d.ratio)
        w = fid[part].get("dtw_worst")
        assert w is not None
        row[f"worst_{part}"] = float(w.ratio)  # the worst held-out start against the same spread
        row[f"status_{part}"] = fid[part].status
    row["end_log_err_median"] = float(np.median(end_err))
    row["end_log_err_max"] = float(np.max(end_err))
    row["train_s"] = wall
    row["eval_s"] = time.perf_counter() - t0
    row["epochs"] = summary.epochs_run
    row["best_loss"] = summary.best_val_loss
    row["stop"] = summary.stop_reason
    row["ramp_s"] = summary.start_ramp.tau_s  # the fitted start ramp τ
    row["kept"] = kept_model(summary)  # the model selection kept
    row["candidates"] = [c.model_dump() for c in summary.candidates or []]  # each one's figures
    return {
        "summary": row,
        "fidelity": {k: v.to_dict() for k, v in fid.items()},
        "held_out": [{"demo": i, **h} for i, h in zip(ho, held, strict=True)],
        "n_train_demos": len(tr),
        "n_held_out_demos": len(ho),
        "n_train_samples": len(data.states),
        "goal": goal.tolist(),
        "hit_step_demo_starts": hit[:nd].tolist(),
        "hit_step_random_starts": hit[nd:].tolist(),
    }


def _fidelity(
    demos: list[np.ndarray], rec: np.ndarray, ho: list[int], goal: torch.Tensor
) -> dict[str, Any]:
    """DESIGN's fidelity of the held-out rollouts: positions (m) and rotations (rad) in the goal's chart."""
    Yd = [GROUP.log_at(torch.as_tensor(demos[i]), goal).numpy() for i in ho]
    Yr = [GROUP.log_at(torch.as_tensor(rec[:, i]), goal).numpy() for i in ho]
    return {
        "pos": judge_paths([y[:, :3] for y in Yd], [y[:, :3] for y in Yr], dt=DT, unit="m"),
        "rot": judge_paths([y[:, 3:] for y in Yd], [y[:, 3:] for y in Yr], dt=DT, unit="rad", duration=False),
    }


COLS = (
    "primitive",
    "success_demo_starts",
    "success_random_starts",
    "dtw_pos_m",
    "spread_pos",
    "ratio_pos",
    "worst_pos",
    "status_pos",
    "ratio_rot",
    "worst_rot",
    "final_pos_err_m",
    "final_rot_err_rad",
    "end_log_err_median",
    "train_s",
    "epochs",
    "kept",
    "ramp_s",
)


def markdown(payload: dict[str, Any]) -> str:
    """The results as Markdown."""
    s = payload["result"]["summary"]
    f, t = payload["model"]["flow"], payload["train"]
    title = "Pouring, SE(3) (quick)" if payload["quick"] else "Pouring, SE(3)"
    r = payload["result"]
    return "\n\n".join(
        [
            f"# {title}",
            machine_markdown(payload["machine"]),
            f"Data: {r['n_train_demos']} training demos (index % 3 != 0, {r['n_train_samples']} samples), "
            f"{r['n_held_out_demos']} held out. Model: SE3 decoupled chart, length scale "
            f"{payload['model']['length_scale']} m, flow ψ {f['hidden']} "
            f"({f['activation']}), K = {f['steps']}, κ = {f['kappa']}, constraint "
            f"`{payload['model']['constraint']['kind']}`, primitive `{s['primitive']}`"
            + (f" (ε = {payload['model']['primitive']['eps']})" if s["primitive"] == "tanh" else "")
            + f", time scale `{payload['model']['time_scale']}` (the default configuration). Training: "
            f"Adamax lr {t['lr']}, batch {t['batch_size']}, model selection between the velocity "
            f"regression and {len(t.get('candidates') or [])} candidate(s) "
            f"({t.get('candidates')}), ≤ {t['epochs']} epochs, patience {t['patience']}, "
            f"time cap {t['max_seconds']} s per model, "
            f"{t['threads']} thread(s).",
            f"Success: ‖log(x_H⁻¹·x)‖ < {SUCCESS_TOL} within {SUCCESS_STEPS} steps of {DT} s, from the "
            f"63 demo starts and {N_RANDOM} random starts (σ_p {SIGMA_POS} m, σ_r {SIGMA_ROT} rad "
            "around demo starts). "
            "DTW (positions, / length), final errors: held-out demos; `spread_pos`: the held-out demos' "
            "own DTW per sample to their nearest other held-out demo (median), `ratio_pos` / `ratio_rot`: "
            "the rollouts' median DTW per sample over that spread (positions / rotations), "
            "`worst_pos` / `worst_rot`: the worst held-out start's over the same spread. "
            "`end_log_err_median`: "
            f"‖log(x_H⁻¹·x)‖ after {SUCCESS_STEPS} steps, median over all starts. `kept`: the model "
            "selection kept (the velocity regression, or with the trajectory term).",
            markdown_table([s], COLS),
        ]
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--data", type=Path, default=None, help="data folder (default $LIESKILL_DATA, ../shared/data)"
    )
    ap.add_argument("--quick", action="store_true", help="shorter training")
    ap.add_argument("--primitive", choices=("tanh", "linear"), default=PRIMITIVE)
    ap.add_argument("--max-seconds", type=float, default=None, help="cap the training time (s)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results")
    a = ap.parse_args(argv)
    path = data_file(a.data)
    if not path.is_file():
        print(
            f"pouring benchmark skipped: {path} not found (pass --data DIR or set LIESKILL_DATA "
            "to the folder holding pouring/Pouring.npy)"
        )
        return 0
    demos = load_pouring(path)
    cap = a.max_seconds if a.max_seconds is not None else (QUICK_SECONDS if a.quick else None)
    model = model_config(a.primitive)
    train = train_config(cap)
    budget = train.max_seconds
    limit = f"≤ {budget:.0f} s training" if budget else "no time cap"
    print(f"pouring: {len(demos)} demos from {path}, default configuration, {limit}", flush=True)
    machine = machine_info()
    t0 = time.perf_counter()
    result = evaluate(demos, model, train)
    payload = {
        "benchmark": "pouring",
        "quick": a.quick,
        "machine": machine,
        "data": str(path),
        "model": model.model_dump(mode="json"),
        "train": train.model_dump(mode="json"),
        "protocol": {
            "train": "demos with index % 3 != 0",
            "held_out": "index % 3 == 0",
            "success": f"||log(goal^-1 x)|| < {SUCCESS_TOL} within {SUCCESS_STEPS} steps, dt {DT}",
            "random_starts": f"{N_RANDOM}, sigma_pos {SIGMA_POS} m, sigma_rot {SIGMA_ROT} rad, seed 0",
        },
        "result": result,
        "total_seconds": time.perf_counter() - t0,
    }
    print(text_table([result["summary"]], COLS))
    stem = "pouring_quick" if a.quick else "pouring"
    if a.primitive != PRIMITIVE:
        stem += f"_{a.primitive}"
    js, md = write_results(a.out, stem, payload, markdown(payload))
    print(f"wrote {js} and {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

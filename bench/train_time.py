"""Training time of a swipe-like limit-cycle skill on this machine (issue 3, `bench/`).

Data: the embedded swipe generator (:func:`lieskill.datasets.examples.swipe.swipe_trajectories`,
50 demos, noisy, 100 Hz) converted here to the decoupled SE(3) chart at the oval centre
(target orientation: the nominal tool orientation) with ``SE3().log_at``; chart
velocities by Savitzky–Golay (window 25, order 3, thesis §5.1) — the same pairs the
prepare/segment stages produce, built without them. Trains a ``limit_cycle`` skill with
:func:`lieskill.stages.train.train_skill` and prints the per-epoch losses, seconds per
epoch, the epoch of the validation plateau (the best epoch when it stopped) and wall time.

    .venv/bin/python bench/train_time.py [--hidden 256 256] [--max-seconds 300] ...

Measured 2026-12-14 on the 2-core dev VM *shared with other jobs* (load average 4–6, so
expect about 2–3× faster on an idle machine): 48 521 samples, 33 train / 17 val demos,
limit_cycle, K = 5, batch 1024, Adamax lr 1e-3, float32, 2 threads.
hidden (256, 256): 3.8–9 s per 1000 training samples (one 1024 step ≈ 4–9 s);
hidden (512, 512): ≈ 17 s per 1000 samples (about 2× the 256 cost).
A full pass over the 31 761 training samples would be ≈ 2–4 min at 256.
With ``--epoch-samples 8192 --lr 1e-3 --max-seconds 420`` (256): val loss 0.406 → 0.107
after 7 epochs (57 k samples, 438 s), still falling — no plateau within that budget.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from scipy.signal import savgol_filter

from lieskill.datasets.examples.swipe import swipe_trajectories
from lieskill.lie import SE3
from lieskill.schemas.skill import FlowConfig, ModelConfig, PrimitiveConfig, TrainConfig
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import train_skill


def swipe_skill(n_demos: int, seed: int = 0) -> SkillData:
    """The swipe demos as a SkillData on SE3 (decoupled chart at the oval centre)."""
    demos, truth = swipe_trajectories(n_demos=n_demos, seed=seed)
    target = np.array([*truth.center, *truth.tool_quat_xyzw], dtype=np.float64)
    g = SE3(chart="decoupled")
    states, vels, poses = [], [], []
    for d in demos:
        x = np.concatenate([d.position, d.quat], 1)
        y = g.log_at(torch.from_numpy(x), torch.from_numpy(target)).numpy()
        dt = float(np.median(np.diff(d.stamps_ns))) * 1e-9
        states.append(savgol_filter(y, 25, 3, axis=0))
        vels.append(savgol_filter(y, 25, 3, deriv=1, delta=dt, axis=0))
        poses.append(x)
    return SkillData.from_demos(
        "swipe",
        "se3",
        target,
        states,
        vels,
        1.0 / truth.rate_hz,
        poses=poses,
        demo_names=[d.name for d in demos],
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demos", type=int, default=50)
    ap.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--batch-size", type=int, default=1024)
    ap.add_argument("--epoch-samples", type=int, default=None)
    ap.add_argument("--val-samples", type=int, default=4096)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--patience", type=int, default=10)
    ap.add_argument("--max-seconds", type=float, default=600.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()

    t0 = time.perf_counter()
    data = swipe_skill(a.demos)
    t_data = time.perf_counter() - t0
    model = ModelConfig(
        group="se3",
        flow=FlowConfig(hidden=a.hidden, steps=a.steps),
        primitive=PrimitiveConfig(kind="limit_cycle"),
    )
    train = TrainConfig(
        epochs=a.epochs,
        batch_size=a.batch_size,
        lr=a.lr,
        patience=a.patience,
        max_seconds=a.max_seconds,
        threads=a.threads,
        epoch_samples=a.epoch_samples,
        val_samples=a.val_samples,
    )
    out = a.out or Path(tempfile.mkdtemp(prefix="lieskill-bench-train-")) / "swipe"
    print(f"data: {len(data.states)} samples, {a.demos} demos, built in {t_data:.1f} s")
    print(f"model: hidden {a.hidden}, K={a.steps}, limit_cycle; train: {train.model_dump()}")

    def show(m: dict[str, float]) -> None:
        print(
            f"epoch {int(m['epoch']):4d}  train {m['train_loss']:.5f}  val {m['val_loss']:.5f}"
            f"  {m['seconds']:.1f} s",
            flush=True,
        )

    t1 = time.perf_counter()
    res = train_skill(data, model, train, out, callback=show)
    wall = time.perf_counter() - t1
    s = res.summary
    per_epoch = s["train_seconds"] / max(1, s["epochs_run"])
    print(json.dumps({k: s[k] for k in sorted(s) if k not in ("run_key", "data_sha256")}, indent=1))
    print(
        f"RESULT hidden={a.hidden} samples/epoch={s['samples_per_epoch']} "
        f"s/epoch={per_epoch:.1f} s/1k-samples={per_epoch / s['samples_per_epoch'] * 1000:.3f} "
        f"epochs_run={s['epochs_run']} best_epoch={s['best_epoch']} stop={s['stop_reason']} "
        f"initial_val={s['initial_val_loss']:.5f} best_val={s['best_val_loss']:.5f} "
        f"wall={wall:.1f} s (+{t_data:.1f} s data)"
    )


if __name__ == "__main__":
    main()

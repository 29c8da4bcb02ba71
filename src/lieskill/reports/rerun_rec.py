"""The report's rerun recording ``rollouts.rrd`` (rerun-sdk 0.41; written to a file, no viewer, no network).

Entities (positions in the skill's chart at the target, i.e. the target frame for
the decoupled SE3 chart, placed in the world by the target's pose):

- ``world/target``: the target frame (transform and axes);
- ``world/target/demos/<k>`` and ``world/target/rollouts/<k>``: the demos and the
  rollouts from their starts (static strips), and on the ``time`` timeline the
  rollouts' current points (``world/target/rollouts/heads``);
- ``world/target/push/<k>``: reactive rollouts with a push, on the timeline;
- ``world/target/field``: the vector field as arrows on the first position slice;
- ``world/target/detj`` and ``detj/image``: the det J slice (coloured points, image);
- ``plots/distance/<k>``: each rollout's chart distance to the target over time.

A blueprint lays out a 3-D view, the det J image and the time series.
"""

from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from matplotlib import colormaps
from matplotlib.colors import TwoSlopeNorm
from numpy.typing import NDArray

from lieskill.reports.evaluate import Evaluation

__all__ = ["write_recording"]

F64 = NDArray[np.float64]


def _pos3(ev: Evaluation, a: F64) -> F64:
    p = ev.view_dims
    out = np.zeros((len(a), 3))
    out[:, : len(p)] = a[:, p]
    return out


def _rgb(det: F64) -> NDArray[np.uint8]:
    finite = det[np.isfinite(det)]
    lo = float(min(finite.min(), 0.999)) if finite.size else 0.0
    hi = float(max(finite.max(), 1.001)) if finite.size else 2.0
    norm = TwoSlopeNorm(vcenter=1.0, vmin=lo, vmax=hi)
    rgba = colormaps["RdBu_r"](norm(np.nan_to_num(det, nan=lo)))
    out: NDArray[np.uint8] = (255 * rgba[..., :3]).astype(np.uint8)
    return out


def _blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="demos, rollouts, field"),
            rrb.Vertical(
                rrb.Spatial2DView(origin="detj", name="det J slice"),
                rrb.TimeSeriesView(origin="plots", name="distance to target"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def write_recording(ev: Evaluation, path: Path, target_pose: F64 | None = None) -> Path:
    """Write ``rollouts.rrd`` for an evaluation.

    Args:
        ev: the evaluation (demos, rollouts, pushes, slices).
        path: the file to write.
        target_pose: the target's ``[x, y, z, qx, qy, qz, qw]`` in the world (identity if ``None``).

    Returns:
        ``path``.
    """
    rid = uuid.uuid5(uuid.NAMESPACE_URL, f"lieskill/{ev.skill}")
    rec = rr.RecordingStream("lieskill", recording_id=rid)
    rec.save(str(path), default_blueprint=_blueprint())
    try:
        _log(rec, ev, target_pose)
        rec.flush()
    finally:
        rec.disconnect()
    return path


def _log_slices(rec: rr.RecordingStream, ev: Evaluation) -> None:
    """The field as arrows and det J as coloured points / an image on the first slice."""
    if ev.slices:
        s = ev.slices[0]
        i, j = s.dims
        step = max(1, len(s.xs) // 15)
        X, Y = np.meshgrid(s.xs[::step], s.ys[::step])
        V = s.vel[::step, ::step]
        spd = np.linalg.norm(np.nan_to_num(V), axis=-1)
        scale = 0.8 * (s.xs[step] - s.xs[0] if len(s.xs) > step else 1.0) / max(float(spd.max()), 1e-12)
        origins = np.zeros((X.size, 3))
        vecs = np.zeros((X.size, 3))
        ii, jj = (
            ev.view_dims.index(i) if i in ev.view_dims else 0,
            ev.view_dims.index(j) if j in ev.view_dims else 1,
        )
        if ii < 3 and jj < 3:
            origins[:, ii], origins[:, jj] = X.ravel(), Y.ravel()
            vecs[:, ii], vecs[:, jj] = (
                scale * np.nan_to_num(V[..., 0]).ravel(),
                scale * np.nan_to_num(V[..., 1]).ravel(),
            )
            rec.log(
                "world/target/field",
                rr.Arrows3D(vectors=vecs, origins=origins, colors=[[44, 160, 44]]),
                static=True,
            )
            Xd, Yd = np.meshgrid(s.xs, s.ys)
            pts = np.zeros((Xd.size, 3))
            pts[:, ii], pts[:, jj] = Xd.ravel(), Yd.ravel()
            rec.log(
                "world/target/detj",
                rr.Points3D(pts, colors=_rgb(s.det).reshape(-1, 3), radii=0.25 * (s.xs[1] - s.xs[0])),
                static=True,
            )
        for sl in ev.slices:
            rec.log(f"detj/{sl.names[0]}_{sl.names[1]}", rr.Image(_rgb(sl.det)[::-1]), static=True)


def _log(rec: rr.RecordingStream, ev: Evaluation, target_pose: F64 | None) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    if target_pose is not None and len(target_pose) >= 7:
        tp = np.asarray(target_pose, dtype=np.float64)
        rec.log(
            "world/target",
            rr.Transform3D(translation=tp[:3], quaternion=rr.Quaternion(xyzw=tp[3:7])),
            static=True,
        )
    else:
        rec.log("world/target", rr.Transform3D(translation=[0.0, 0.0, 0.0]), static=True)
    demo_ext = np.concatenate([_pos3(ev, d) for d in ev.demo_chart])
    ext = float(np.max(np.ptp(demo_ext, axis=0))) if len(demo_ext) > 1 else 1.0
    ext = max(ext, 1e-3)
    rec.log("world/target", rr.TransformAxes3D(0.15 * ext), static=True)
    rad = 0.004 * ext
    train_c, val_c, demo_c = [31, 119, 180], [255, 127, 14], [120, 120, 120]
    for k, (d, r) in enumerate(zip(ev.demo_chart, ev.rollout_chart, strict=True)):
        c = val_c if k in ev.val_demos and k not in ev.train_demos else train_c
        name = ev.demo_names[k]
        rec.log(
            f"world/target/demos/{k}",
            rr.LineStrips3D([_pos3(ev, d)], colors=[demo_c], radii=rad, labels=[name]),
            static=True,
        )
        rec.log(
            f"world/target/rollouts/{k}", rr.LineStrips3D([_pos3(ev, r)], colors=[c], radii=rad), static=True
        )

    _log_slices(rec, ev)

    # the timeline: rollout heads, pushed rollouts, distances
    T = max(len(r) for r in ev.rollout_chart)
    times = np.arange(T) * ev.dt
    heads = np.stack(
        [_pos3(ev, np.concatenate([r, np.repeat(r[-1:], T - len(r), 0)])) for r in ev.rollout_chart], 1
    )
    for t in range(T):
        rec.set_time("time", duration=float(times[t]))
        rec.log("world/target/rollouts/heads", rr.Points3D(heads[t], radii=3 * rad, colors=[[31, 119, 180]]))
    for k, r in enumerate(ev.push_chart):
        p = _pos3(ev, r)
        tt = np.arange(len(p)) * ev.dt
        for t in range(0, len(p), max(1, len(p) // 400)):
            rec.set_time("time", duration=float(tt[t]))
            rec.log(
                f"world/target/push/{k}", rr.LineStrips3D([p[: t + 1]], colors=[[214, 39, 40]], radii=rad)
            )
    pd = ev.pos_dims if ev.pos_dims else list(range(ev.rollout_chart[0].shape[1]))
    for k, r in enumerate(ev.rollout_chart):
        dist = np.linalg.norm(np.nan_to_num(r[:, pd]), axis=1)
        rec.send_columns(
            f"plots/distance/{k}",
            indexes=[rr.TimeColumn("time", duration=np.arange(len(r)) * ev.dt)],
            columns=rr.Scalars.columns(scalars=dist),
        )

"""The ``prepare`` stage: Savitzky–Golay smoothing and velocities in a chart (thesis §5.1).

Each demo is filtered whole (so later segment boundaries see no filter edge
effects) in the decoupled SE(3) chart at a per-demo reference pose x_ref (its
Karcher mean, or its last pose): ŷ_t = [R_refᵀ(p_t − p_ref), log(R_refᵀ R_t)].
The chart trajectory is smoothed with ``scipy.signal.savgol_filter`` and
differentiated with the same filter (``deriv=1, delta=1/fps``), the smoothed
coordinates are mapped back onto the group, and the chart velocity is turned
into the body twist ξ = [Rᵀ ṗ, ω_body] (``SE3.chart_to_body``), which does not
depend on the chart, so the segment stage can re-express it in any skill's
chart. Rotations are never filtered as raw quaternions. Gripper values are
filtered (and differentiated) in Rᵏ.

On disk (``prepared/``): ``prepared.safetensors`` with the concatenated arrays
``poses`` (N, 7), ``twists`` (N, 6), ``gripper`` (N, k), ``gripper_rate`` (N, k),
``raw_poses`` (N, 7), ``references`` (D, 7), ``offsets`` (D + 1,), and
``prepared.json`` with the demo names, fps, gripper names and options.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from safetensors.numpy import load_file, save_file
from scipy.signal import savgol_filter

from lieskill.datasets.demo import Demo
from lieskill.errors import DataError, InputError
from lieskill.lie import SE3, quat_continuous
from lieskill.schemas.config import PrepareConfig

__all__ = [
    "PreparedDemo",
    "PreparedSet",
    "load_prepared",
    "prepare_demos",
    "save_prepared",
    "sg_chart",
]

_DATA = "prepared.safetensors"
_META = "prepared.json"


@dataclass(frozen=True, eq=False)
class PreparedDemo:
    """One filtered demonstration.

    Attributes:
        name: Demo name (as in the store).
        poses: (T, 7) smoothed poses [x, y, z, qx, qy, qz, qw] (hemisphere-continuous).
        twists: (T, 6) body twists [Rᵀ ṗ, ω_body] (m/s, rad/s).
        gripper: (T, k) smoothed gripper values.
        gripper_rate: (T, k) their time derivatives (per second).
        raw_poses: (T, 7) the unfiltered poses.
        reference: (7,) the chart centre used for filtering.
    """

    name: str
    poses: NDArray[np.float64]
    twists: NDArray[np.float64]
    gripper: NDArray[np.float64]
    gripper_rate: NDArray[np.float64]
    raw_poses: NDArray[np.float64]
    reference: NDArray[np.float64]

    def __len__(self) -> int:
        """Number of frames."""
        return int(self.poses.shape[0])


@dataclass(frozen=True, eq=False)
class PreparedSet:
    """All filtered demonstrations of a workspace.

    Attributes:
        demos: The demos in store order.
        fps: Sample rate.
        gripper_names: Names of the gripper columns.
        options: The prepare options used (JSON-able).
    """

    demos: list[PreparedDemo]
    fps: int
    gripper_names: tuple[str, ...]
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """Sample period (s)."""
        return 1.0 / self.fps

    def save(self, folder: Path) -> None:
        """Write the set into ``folder`` (created): :func:`save_prepared`."""
        save_prepared(self, folder)

    @classmethod
    def load(cls, folder: Path) -> PreparedSet:
        """Read a folder the set was saved to: :func:`load_prepared`.

        Raises:
            InputError: The folder is missing or unreadable.
        """
        return load_prepared(folder)


def sg_chart(
    values: NDArray[np.float64], window: int, order: int, fps: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Savitzky–Golay smoothing and first derivative along axis 0.

    Args:
        values: (T, d) chart coordinates (T ≥ window).
        window: Odd window length.
        order: Polynomial order.
        fps: Sample rate (the derivative is per second).

    Returns:
        Smoothed values and their time derivative, both (T, d).
    """
    smooth = savgol_filter(values, window, order, axis=0, mode="interp")
    rate = savgol_filter(values, window, order, deriv=1, delta=1.0 / fps, axis=0, mode="interp")
    return np.asarray(smooth, dtype=np.float64), np.asarray(rate, dtype=np.float64)


def _prepare_one(demo: Demo, cfg: PrepareConfig, group: SE3) -> PreparedDemo:
    n = len(demo)
    if n < cfg.window:
        raise DataError(
            f"demo {demo.name!r} has {n} frames ({demo.duration:.2f} s at {demo.fps} fps), "
            "fewer than "
            f"the Savitzky-Golay window of {cfg.window}; drop the demo, record a longer one or "
            "lower prepare.window"
        )
    x = torch.from_numpy(np.array(demo.poses, dtype=np.float64))
    ref = group.karcher_mean(x) if cfg.reference == "mean" else x[-1]
    chart = group.log_at(x, ref)
    if not bool(group.chart_radius_ok(chart).all()):
        bad = int(torch.nonzero(~group.chart_radius_ok(chart))[0, 0])
        raise DataError(
            f"demo {demo.name!r}: frame {bad} is rotated by π or more from the demo's reference "
            "orientation; split the demo (sources.ingest.time_window) or use "
            "prepare.reference: last"
        )
    smooth, rate = sg_chart(chart.numpy(), cfg.window, cfg.order, demo.fps)
    s_t = torch.from_numpy(smooth)
    poses = group.exp_at(s_t, ref)
    twists = group.chart_to_body(s_t, torch.from_numpy(rate))
    pose_np = poses.numpy().copy()
    pose_np[:, 3:] = quat_continuous(poses[:, 3:]).numpy()  # as the Demo convention
    g = np.array(demo.gripper, dtype=np.float64)
    if g.shape[1]:
        g_s, g_r = sg_chart(g, cfg.window, cfg.order, demo.fps)
        if not cfg.gripper:
            g_s = g
    else:
        g_s, g_r = g, np.zeros_like(g)
    return PreparedDemo(
        name=demo.name,
        poses=pose_np,
        twists=twists.numpy().copy(),
        gripper=g_s,
        gripper_rate=g_r,
        raw_poses=np.array(demo.poses, dtype=np.float64),
        reference=ref.numpy().copy(),
    )


def prepare_demos(demos: Sequence[Demo], cfg: PrepareConfig) -> PreparedSet:
    """Filter every demo (see the module docstring).

    Args:
        demos: Demos of one store (same fps and gripper columns).
        cfg: Filter options.

    Returns:
        The filtered set.

    Raises:
        DataError: No demos, or a demo shorter than the filter window (named), or
            rotated by π or more from its reference.
    """
    if not demos:
        raise DataError("the demo store holds no demonstrations; run `lieskill ingest` with sources")
    group = SE3(chart="decoupled")
    out = [_prepare_one(d, cfg, group) for d in demos]
    return PreparedSet(out, demos[0].fps, tuple(demos[0].gripper_names), cfg.model_dump(mode="json"))


def save_prepared(prep: PreparedSet, folder: Path) -> None:
    """Write a prepared set into ``folder`` (created)."""
    folder.mkdir(parents=True, exist_ok=True)
    lens = [len(d) for d in prep.demos]
    offsets = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
    arrays = {
        k: np.ascontiguousarray(np.concatenate([getattr(d, k) for d in prep.demos], axis=0))
        for k in ("poses", "twists", "gripper", "gripper_rate", "raw_poses")
    }
    arrays["references"] = np.stack([d.reference for d in prep.demos])
    arrays["offsets"] = offsets
    save_file(arrays, str(folder / _DATA))
    meta = {
        "names": [d.name for d in prep.demos],
        "fps": prep.fps,
        "gripper_names": list(prep.gripper_names),
        "options": prep.options,
    }
    (folder / _META).write_text(json.dumps(meta, indent=2, sort_keys=True))


def load_prepared(folder: Path) -> PreparedSet:
    """Read a folder written by :func:`save_prepared`.

    Raises:
        InputError: The folder is missing or unreadable.
    """
    try:
        arrays = load_file(str(folder / _DATA))
        meta = json.loads((folder / _META).read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{folder}: cannot read prepared demos ({exc}); run `lieskill prepare`") from None
    off = arrays["offsets"]
    demos = []
    for i, name in enumerate(meta["names"]):
        a, b = int(off[i]), int(off[i + 1])
        demos.append(
            PreparedDemo(
                name=name,
                poses=arrays["poses"][a:b],
                twists=arrays["twists"][a:b],
                gripper=arrays["gripper"][a:b],
                gripper_rate=arrays["gripper_rate"][a:b],
                raw_poses=arrays["raw_poses"][a:b],
                reference=arrays["references"][i],
            )
        )
    return PreparedSet(demos, int(meta["fps"]), tuple(meta["gripper_names"]), dict(meta["options"]))

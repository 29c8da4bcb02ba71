"""Automatic cut proposals of the ``segment`` stage (thesis §3.3.4).

* gripper events: runs of frames whose gripper speed exceeds a share of the
  gripper range per second (sign: open or close);
* dwell phases: linear and angular speed below thresholds for a minimum time;
* velocity conflicts: samples close in normalised chart coordinates, visited by
  different demos (or by one demo at clearly different times), whose velocity
  directions differ by more than an angle — a single vector field cannot
  represent both, so the demos must be cut there.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from lieskill.schemas.config import AutoSegmentConfig

__all__ = ["Conflict", "Dwell", "GripperEvent", "dwell_phases", "find_conflicts", "gripper_events"]


@dataclass(frozen=True)
class GripperEvent:
    """A gripper opening or closing.

    Attributes:
        kind: ``"gripper_open"`` or ``"gripper_close"``.
        start: First frame of the motion.
        end: Last frame of the motion.
        cut: Proposed cut frame (the start of the dwell the event happens in, else ``start``).
    """

    kind: str
    start: int
    end: int
    cut: int

    def as_dict(self, fps: float) -> dict[str, Any]:
        """JSON-able form with times in seconds."""
        d: dict[str, Any] = asdict(self)
        d.update(
            t_start=round(self.start / fps, 4),
            t_end=round(self.end / fps, 4),
            t_cut=round(self.cut / fps, 4),
        )
        return d


@dataclass(frozen=True)
class Dwell:
    """A phase in which the hand (nearly) stands still: frames ``start..end`` inclusive."""

    start: int
    end: int

    def as_dict(self, fps: float) -> dict[str, Any]:
        """JSON-able form with times in seconds."""
        return {
            "start": self.start,
            "end": self.end,
            "t_start": round(self.start / fps, 4),
            "t_end": round(self.end / fps, 4),
        }


@dataclass(frozen=True)
class Conflict:
    """Two samples with nearly the same state and clearly different velocities.

    Attributes:
        demo: Demo (index) of the first sample.
        frame: Its frame.
        other_demo: Demo of the second sample.
        other_frame: Its frame.
        angle_deg: Angle between the two velocity directions.
        distance: Their distance in normalised chart coordinates.
        cut_demo: Demo the suggested cut applies to.
        cut_frame: Suggested cut frame (the later pass of the state).
    """

    demo: int
    frame: int
    other_demo: int
    other_frame: int
    angle_deg: float
    distance: float
    cut_demo: int
    cut_frame: int


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive (start, end) of the True runs of ``mask``."""
    if mask.size == 0:
        return []
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def dwell_phases(twists: NDArray[np.float64], fps: float, cfg: AutoSegmentConfig) -> list[Dwell]:
    """Phases where linear speed < ``dwell_speed`` and angular speed < ``dwell_angular_speed``.

    Args:
        twists: (T, 6) body twists.
        fps: Sample rate.
        cfg: Thresholds.

    Returns:
        The dwell phases at least ``dwell_min_s`` long, in time order.
    """
    lin = np.linalg.norm(twists[:, :3], axis=1)
    ang = np.linalg.norm(twists[:, 3:6], axis=1)
    still = (lin < cfg.dwell_speed) & (ang < cfg.dwell_angular_speed)
    min_len = max(1, round(cfg.dwell_min_s * fps))
    gap = max(1, round(0.1 * fps))  # noise breaks a dwell for a few frames: merge short gaps
    merged: list[list[int]] = []
    for a, b in _runs(still):
        if merged and a - merged[-1][1] - 1 <= gap:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    return [Dwell(a, b) for a, b in merged if b - a + 1 >= min_len]


def gripper_events(
    gripper_rate: NDArray[np.float64],
    gripper_range: NDArray[np.float64],
    fps: float,
    cfg: AutoSegmentConfig,
    dwells: list[Dwell],
    positions: NDArray[np.float64] | None = None,
    arrive_m: float = 0.001,
) -> list[GripperEvent]:
    """Openings and closings of the gripper (any column).

    Args:
        gripper_rate: (T, k) gripper velocities.
        gripper_range: (k,) range of each column over all demos.
        fps: Sample rate.
        cfg: Thresholds (``gripper_threshold`` × range per second).
        dwells: Dwell phases of the demo; an event starting inside one (or up to
            ``dwell_min_s`` after its end) is cut where the hand arrived.
        positions: (T, 3) positions; with them the cut is the first dwell frame
            within ``arrive_m`` of the position at the event's onset (else the
            dwell's start: the speed falls below the threshold before arrival).
        arrive_m: Arrival tolerance (m).

    Returns:
        Events in time order (runs shorter than 3 frames are ignored as noise).
    """
    events: list[GripperEvent] = []
    if gripper_rate.shape[1] == 0:
        return events
    scale = np.maximum(gripper_range, 1e-9)
    slack = max(1, round(cfg.dwell_min_s * fps))
    rel = gripper_rate / scale  # range per second
    idx = np.argmax(np.abs(rel), axis=1)
    r = rel[np.arange(rel.shape[0]), idx]
    for sign, kind in ((1.0, "gripper_open"), (-1.0, "gripper_close")):
        for a, b in _runs(sign * r > cfg.gripper_threshold):
            if b - a + 1 < 3:
                continue
            cut = a
            for dw in dwells:  # the hand arrived, dwelt, then moved the gripper
                if dw.start <= a <= dw.end + slack:
                    cut = dw.start
                    if positions is not None:  # arrival: first dwell frame near the pose at onset
                        near = np.linalg.norm(positions[dw.start : a + 1] - positions[a], axis=1)
                        cut = dw.start + int(np.argmax(near < arrive_m))
            events.append(GripperEvent(kind, a, b, cut))
    events.sort(key=lambda e: e.start)
    return events


def find_conflicts(
    states: NDArray[np.float64],
    velocities: NDArray[np.float64],
    demo_index: NDArray[np.int64],
    frame_index: NDArray[np.int64],
    scale: NDArray[np.float64],
    cfg: AutoSegmentConfig,
    min_gap_frames: int = 50,
    max_reports: int = 20,
    mask: NDArray[np.bool_] | None = None,
) -> list[Conflict]:
    """Velocity conflicts among samples (see the module docstring).

    States and velocities are divided by ``scale``; samples slower than
    ``conflict_min_speed`` × the median speed are ignored (a dwell's direction is
    noise). Samples of one demo less than ``min_gap_frames`` apart are never
    compared. Conflicts within ``min_gap_frames`` of an already reported one (same
    demo) are merged into it.

    Args:
        states: (N, m) chart states.
        velocities: (N, m) chart velocities.
        demo_index: (N,) demo of each sample.
        frame_index: (N,) frame of each sample in its demo.
        scale: (m,) normalisation of each chart dimension.
        cfg: Radius, angle and sample budget.
        min_gap_frames: Same-demo exclusion window.
        max_reports: Most conflicts returned (largest angles first).
        mask: (N,) samples that may conflict (e.g. moving ones away from the
            target, where a stable field converges anyway); ``None``: all.

    Returns:
        The conflicts, largest angle first.
    """
    n = states.shape[0]
    if n < 2:
        return []
    stride = max(1, int(np.ceil(n / cfg.conflict_max_points)))
    sel = np.arange(0, n, stride)
    if mask is not None:
        sel = sel[mask[sel]]
    z = states[sel] / scale
    v = velocities[sel] / scale
    speed = np.linalg.norm(v, axis=1)
    fast = speed > cfg.conflict_min_speed * float(np.median(speed))
    sel, z, v, speed = sel[fast], z[fast], v[fast], speed[fast]
    if sel.size < 2:
        return []
    u = v / speed[:, None]
    tree = cKDTree(z)
    pairs = tree.query_pairs(cfg.conflict_radius, output_type="ndarray")
    if pairs.size == 0:
        return []
    i, j = pairs[:, 0], pairs[:, 1]
    di, dj = demo_index[sel[i]], demo_index[sel[j]]
    fi, fj = frame_index[sel[i]], frame_index[sel[j]]
    keep = (di != dj) | (np.abs(fi - fj) >= min_gap_frames)
    cos = (u[i] * u[j]).sum(1)
    keep &= cos < np.cos(np.deg2rad(cfg.conflict_angle_deg))
    i, j, cos = i[keep], j[keep], cos[keep]
    order = np.argsort(cos)  # most opposite first
    found: list[Conflict] = []
    for k in order.tolist():
        a, b = int(sel[i[k]]), int(sel[j[k]])
        da, db = int(demo_index[a]), int(demo_index[b])
        fa, fb = int(frame_index[a]), int(frame_index[b])
        if da == db:
            cut_demo, cut_frame = da, max(fa, fb)
        else:
            cut_demo, cut_frame = da, fa
        if any(c.cut_demo == cut_demo and abs(c.cut_frame - cut_frame) < min_gap_frames for c in found):
            continue
        dist = float(np.linalg.norm(z[i[k]] - z[j[k]]))
        angle = float(np.degrees(np.arccos(np.clip(cos[k], -1.0, 1.0))))
        found.append(Conflict(da, fa, db, fb, round(angle, 2), round(dist, 4), cut_demo, cut_frame))
        if len(found) >= max_reports:
            break
    return found

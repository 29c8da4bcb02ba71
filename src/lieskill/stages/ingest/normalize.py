"""Normalisation of a raw track: time order, unit quaternions, gaps, uniform resampling.

The steps, in order (each repair is recorded as a human-readable fix):

1. non-finite values are an error naming the row;
2. time: samples out of order by at most ``max_reorder_s`` are sorted, a larger
   backward jump is an error naming the row; exact duplicate stamps are dropped
   (the first is kept);
3. the optional time window (seconds after the first sample) is applied;
4. quaternions: norms off by more than ``quat_tolerance`` are an error naming the
   row, the others are renormalised; signs are made hemisphere-continuous;
5. gaps longer than ``gap_s`` split the track or fail;
6. each piece is resampled to a uniform integer ``fps`` (lerp for positions, slerp
   for rotations), the gripper signal is interpolated linearly at the same times.

Resampling is by time, never by index: frame ``k`` is the source motion at
``t_0 + k / fps`` (interpolated between the two samples around it), so a source
at a non-integer rate (333.33 Hz) keeps its true timing in a store at an integer
``fps`` (333): the duration is preserved and the demo has ⌊duration · fps⌋ + 1
frames. The store's rate is an integer because LeRobotDataset v3.0 records one
integer ``fps`` in ``meta/info.json`` and ``timestamp = frame_index / fps``; the
fix "resampled by time from 333.33 Hz to 333 fps" says so in the summary.
:func:`frame_count` gives the number of frames before anything is allocated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from numpy.typing import NDArray

from lieskill.errors import DataError, IngestError
from lieskill.lie.quaternion import quat_continuous, quat_slerp
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest.reading import Samples
from lieskill.stages.ingest.track import RawTrack

__all__ = [
    "MAX_FRAMES_PER_SOURCE",
    "CleanTrack",
    "Piece",
    "clean_track",
    "frame_count",
    "resample_piece",
]

# deviations below this are text rounding (Motive writes 6 decimals): renormalised silently
_RENORM_COUNT_THRESHOLD = 1e-5
#: Most output frames one source track may produce (fps × duration, all pieces):
#: 5·10⁶ frames are 3.9 h at 360 Hz and 280 MB of poses.
MAX_FRAMES_PER_SOURCE = 5_000_000
# a rate within this relative distance of the fps is the fps (stamps rounded to ns)
_SAME_RATE = 1e-5


@dataclass
class CleanTrack:
    """A track with sorted unique times and unit, continuous quaternions.

    Attributes:
        track: The raw track it came from.
        t_ns: ``(N,)`` strictly increasing int64 times.
        poses: ``(N, 7)`` poses with unit, hemisphere-continuous quaternions.
        rows: ``(N,)`` source rows of the samples.
        rate_hz: Median sample rate.
        pieces: ``[lo, hi)`` index ranges, split at gaps.
        fixes: Repairs applied (reader's and normalisation's).
    """

    track: RawTrack
    t_ns: NDArray[np.int64]
    poses: NDArray[np.float64]
    rows: NDArray[np.int64]
    rate_hz: float
    pieces: list[tuple[int, int]]
    fixes: list[str] = field(default_factory=list)


@dataclass
class Piece:
    """One resampled demo's worth of data.

    Attributes:
        poses: ``(T, 7)`` uniformly sampled poses.
        gripper: ``(T, k)`` gripper values.
        start_ns: Source time of frame 0.
        fixes: Repairs applied to this piece (including the track's).
    """

    poses: NDArray[np.float64]
    gripper: NDArray[np.float64]
    start_ns: int
    fixes: list[str]


def _row(track: RawTrack, rows: NDArray[np.int64], i: int) -> str:
    return f"{track.where}: {track.row_label} {int(rows[i])}"


def _order(
    track: RawTrack, t: NDArray[np.int64], rows: NDArray[np.int64], opts: IngestOptions
) -> tuple[NDArray[np.intp], int]:
    """Indices sorting the samples by time; error on a backward jump beyond tolerance."""
    running = np.maximum.accumulate(t)
    back = running[:-1] - t[1:]  # > 0 where a sample is earlier than one before it
    if back.size and back.max() > 0:
        limit = round(opts.max_reorder_s * 1e9)
        worst = np.flatnonzero(back > limit)
        if worst.size:
            i = int(worst[0]) + 1
            raise DataError(
                f"{_row(track, rows, i)}: time goes back by {back[i - 1] / 1e9:.6f} s; "
                f"out-of-order samples are only sorted within {opts.max_reorder_s} s "
                "(fix the recording's clock, cut it with --time-window, or raise --max-reorder)"
            )
        order = np.argsort(t, kind="stable")
        return order, int((back > 0).sum())
    return np.arange(t.size), 0


def _check_finite(track: RawTrack) -> None:
    finite = np.isfinite(track.poses).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        raise DataError(
            f"{_row(track, track.rows, i)}: pose has NaN or infinite values; fix or drop that sample"
        )


def _time_ordered(track: RawTrack, samples: Samples, opts: IngestOptions, fixes: list[str]) -> Samples:
    """Step 2: the samples sorted by time, exact duplicate stamps dropped (fixes noted)."""
    t, poses, rows = samples
    order, n_sorted = _order(track, t, rows, opts)
    if n_sorted:
        t, poses, rows = t[order], poses[order], rows[order]
        fixes.append(f"sorted {n_sorted} out-of-order samples")
    dup = np.concatenate([[False], t[1:] == t[:-1]])
    if dup.any():
        keep = ~dup
        t, poses, rows = t[keep], poses[keep], rows[keep]
        fixes.append(f"dropped {int(dup.sum())} duplicate stamps")
    return t, poses, rows


def _windowed(track: RawTrack, samples: Samples, opts: IngestOptions, fixes: list[str]) -> Samples:
    """Step 3: the samples inside ``opts.time_window`` (all of them without one)."""
    if opts.time_window is None:
        return samples
    t, poses, rows = samples
    a, b = opts.time_window
    rel = (t - t[0]) / 1e9
    keep = (rel >= a) & (rel <= b)
    if not keep.any():
        raise DataError(
            f"{track.where}: no samples inside --time-window {a} {b} (the track spans {rel[-1]:.3f} s)"
        )
    fixes.append(f"kept time window [{a:g}, {b:g}] s ({int((~keep).sum())} samples cut)")
    return t[keep], poses[keep], rows[keep]


def _continuous(q: NDArray[np.float64]) -> tuple[NDArray[np.float64], int]:
    """``q`` made hemisphere-continuous (:func:`~lieskill.lie.quat_continuous`), and how many flipped."""
    out = quat_continuous(torch.from_numpy(q)).numpy()
    return out, int((out != q).any(axis=1).sum())


def _unit_quaternions(
    track: RawTrack,
    poses: NDArray[np.float64],
    rows: NDArray[np.int64],
    opts: IngestOptions,
    fixes: list[str],
) -> NDArray[np.float64]:
    """Step 4: a copy of ``poses`` with unit, hemisphere-continuous quaternions."""
    poses = poses.copy()
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    off = np.abs(norms - 1.0)
    bad = np.flatnonzero(off > opts.quat_tolerance)
    if bad.size:
        i = int(bad[0])
        raise DataError(
            f"{_row(track, rows, i)}: quaternion norm {norms[i]:.6g} is off 1 by more than "
            f"{opts.quat_tolerance:g}; the orientation is not a unit quaternion (check the "
            "column order or the source)"
        )
    n_renorm = int((off > _RENORM_COUNT_THRESHOLD).sum())
    poses[:, 3:] /= norms[:, None]
    if n_renorm:
        fixes.append(f"renormalised {n_renorm} quaternions")
    poses[:, 3:], n_flipped = _continuous(poses[:, 3:])
    if n_flipped:
        fixes.append(f"flipped {n_flipped} quaternion signs for hemisphere continuity")
    return poses


def _pieces(
    track: RawTrack, t: NDArray[np.int64], rows: NDArray[np.int64], opts: IngestOptions, fixes: list[str]
) -> tuple[float, list[tuple[int, int]]]:
    """Step 5: the median rate and the ``[lo, hi)`` pieces between gaps."""
    if t.size < 2:
        raise DataError(f"{track.where}: only {t.size} sample; a demo needs many more")
    dt = np.diff(t)
    median_dt = float(np.median(dt))
    rate = 1e9 / median_dt
    gap = opts.gap_s if opts.gap_s is not None else max(10 * median_dt / 1e9, 0.1)
    gaps = np.flatnonzero(dt > gap * 1e9)
    if gaps.size and opts.on_gap == "fail":
        i = int(gaps[0])
        raise DataError(
            f"{_row(track, rows, i)}: {dt[i] / 1e9:.3f} s gap to the next sample (limit "
            f"{gap:.3f} s); pass --on-gap split to split the demo there, or --gap SECONDS"
        )
    bounds = [0, *(int(g) + 1 for g in gaps), t.size]
    if gaps.size:
        fixes.append(f"split at {gaps.size} gaps longer than {gap:.3f} s")
    return rate, [(bounds[k], bounds[k + 1]) for k in range(len(bounds) - 1)]


def clean_track(track: RawTrack, opts: IngestOptions) -> CleanTrack:
    """Apply steps 1–5 of the module docstring to a raw track.

    Args:
        track: Samples as read.
        opts: Ingest options (tolerances, window, gap handling).

    Returns:
        The cleaned track with its pieces.

    Raises:
        IngestError: The track has no samples.
        DataError: NaN values, a non-unit quaternion, time going back, a gap with
            ``on_gap="fail"`` or fewer than two samples; the message names the row.
    """
    if track.t_ns.size == 0:
        raise IngestError(f"{track.where}: no samples; check the topic, frame or columns")
    _check_finite(track)
    fixes = list(track.fixes)
    samples = _time_ordered(track, (track.t_ns, track.poses, track.rows), opts, fixes)
    t, poses, rows = _windowed(track, samples, opts, fixes)
    poses = _unit_quaternions(track, poses, rows, opts, fixes)
    rate, pieces = _pieces(track, t, rows, opts, fixes)
    return CleanTrack(track, t, poses, rows, rate, pieces, fixes)


_BLOCK = 1 << 16  # grid points interpolated at once: bounds the temporaries


def _slerp_lerp(
    t: NDArray[np.float64], poses: NDArray[np.float64], tk: NDArray[np.float64]
) -> NDArray[np.float64]:
    n = t.size
    if n == 1:
        return np.repeat(poses, tk.size, axis=0)
    out = np.empty((tk.size, 7))
    for start in range(0, tk.size, _BLOCK):
        g = tk[start : start + _BLOCK]
        idx = np.clip(np.searchsorted(t, g, side="right") - 1, 0, n - 2)
        w = np.clip((g - t[idx]) / (t[idx + 1] - t[idx]), 0.0, 1.0)
        p0, p1 = poses[idx], poses[idx + 1]
        blk = out[start : start + g.size]
        blk[:, :3] = p0[:, :3] + w[:, None] * (p1[:, :3] - p0[:, :3])
        q = quat_slerp(torch.from_numpy(p0[:, 3:]), torch.from_numpy(p1[:, 3:]), torch.from_numpy(w))
        blk[:, 3:] = q.numpy()
        exact0, exact1 = w == 0.0, w == 1.0  # keep exact samples bit-identical
        blk[exact0] = p0[exact0]
        blk[exact1] = p1[exact1]
    # slerp stays on the short arc of continuous inputs; enforce continuity anyway
    out[:, 3:] = quat_continuous(torch.from_numpy(out[:, 3:])).numpy()
    return out


def frame_count(clean: CleanTrack, piece: tuple[int, int], fps: int) -> int:
    """Number of frames :func:`resample_piece` makes of a piece (nothing is allocated).

    Args:
        clean: The cleaned track.
        piece: ``[lo, hi)`` index range into ``clean``.
        fps: Output rate.

    Returns:
        ⌊(t_last − t_first) · fps⌋ + 1.
    """
    lo, hi = piece
    span = (int(clean.t_ns[hi - 1]) - int(clean.t_ns[lo])) / 1e9
    # a last sample within 1e-3 frame of a grid point (float32 times) still counts
    return math.floor(span * fps + 1e-3) + 1


def resample_piece(clean: CleanTrack, piece: tuple[int, int], fps: int) -> Piece:
    """Resample one piece of a cleaned track onto the grid ``k / fps``.

    The grid starts at the piece's first sample and ends at or before its last;
    frames are interpolated at their times (not taken by index).

    Args:
        clean: The cleaned track.
        piece: ``[lo, hi)`` index range into ``clean``.
        fps: Output rate.

    Returns:
        The resampled poses and gripper values.

    Raises:
        DataError: The gripper signal has non-finite values or no samples.
    """
    lo, hi = piece
    t_ns = clean.t_ns[lo:hi]
    start = int(t_ns[0])
    t = (t_ns - start) / 1e9
    n_out = frame_count(clean, piece, fps)
    tk = np.arange(n_out, dtype=np.float64) / fps
    poses = _slerp_lerp(t, clean.poses[lo:hi], tk)
    fixes = list(clean.fixes)
    if abs(clean.rate_hz - fps) > _SAME_RATE * fps:
        fixes.append(
            f"resampled by time from {clean.rate_hz:.6g} Hz ({hi - lo} samples) to {fps} fps ({n_out} frames)"
        )
    sig = clean.track.gripper
    if sig is None:
        return Piece(poses, np.zeros((n_out, 0)), start, fixes)
    where = f"{clean.track.source}: {sig.source}"
    if sig.t_ns.size == 0:
        raise DataError(f"{where}: the gripper signal has no samples")
    if not np.isfinite(sig.values).all():
        i = int(np.argmin(np.isfinite(sig.values).all(axis=1)))
        raise DataError(f"{where}: sample {i}: gripper value is NaN or infinite")
    order = np.argsort(sig.t_ns, kind="stable")
    st = (sig.t_ns[order] - start) / 1e9
    sv = sig.values[order]
    grip = np.stack([np.interp(tk, st, sv[:, j]) for j in range(sv.shape[1])], axis=1)
    outside = int(((tk < st[0]) | (tk > st[-1])).sum())
    if outside:
        fixes.append(f"held the gripper value for {outside} frames outside its samples")
    return Piece(poses, grip.reshape(n_out, sv.shape[1]), start, fixes)

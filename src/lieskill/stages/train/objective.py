"""Training objectives: the velocity regression and a trajectory term over demo windows.

Velocity term (thesis Algorithm 1, eq. 3.19): ``‖û̇ − svf(û)‖²`` at demo samples, with
``svf(û) = J_f(û)⁻¹ g(f_θ(û))`` (eq. 3.9) in normalised chart coordinates.

Trajectory term: the learned field's exact flow is ``Φ_t = f⁻¹ ∘ φ^g_t ∘ f`` (f a
diffeomorphism, φ^g the latent primitive's flow). From a demo sample û_a the field
therefore predicts the demo's later samples û_b (t_b − t_a = τ) as
``f⁻¹(φ^g_τ(f(û_a)))``; the term penalises the first-order chart error of that
prediction, ``e_b = J_f(û_b)⁻¹ (φ^g_τ(f(û_a)) − f(û_b))`` (the latent miss pulled back
through the flow's Jacobian at the demo sample), divided by τ so that it has the
velocity term's units (a constant velocity error δ gives ‖e_b‖/τ ≈ ‖δ‖). φ^g is
integrated in the latent space with classical Runge–Kutta (a few small-network
evaluations; no Jacobian solve, no inverse), so a window costs about one flow
evaluation per target sample — the velocity term's cost — and the velocity term is
evaluated at the same samples for free.

Where the velocity term only asks each sample's local velocity to be right, the
trajectory term asks the field's integral curves to stay on the demos over a horizon:
drift that accumulates from small velocity errors (corners cut, late or early
arrival) is penalised directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from lieskill.skill import StableVectorField
from lieskill.skill.primitives import Primitive

__all__ = ["Objective", "Windows", "build_windows", "demo_time_scale", "latent_flow", "window_losses"]

MAX_LATENT_STEP = 0.25
"""Largest latent RK4 step (time units) of the trajectory term, below :data:`MAX_SUBSTEPS`."""
MAX_SUBSTEPS = 4
"""RK4 sub-steps per target interval at most: the latent integration costs ≤ 4·4·H primitive
evaluations per window (with 16 a trajectory epoch cost 7× a velocity epoch, 2× with 4)."""


def demo_time_scale(lengths: list[int], dt: float) -> float:
    """The median demo duration (s): the time unit of the data-derived choices."""
    if not lengths:
        return 1.0
    return max(float(np.median(np.asarray(lengths, dtype=np.float64))) * dt, dt)


@dataclass
class Windows:
    """Demo windows: a start sample and H later samples of the same demo.

    Attributes:
        start: (W,) sample index of each window's start.
        targets: (W, H) sample indices of the targets (clamped to the demo's end).
        mask: (W, H) 1 where the target is a sample of the demo after the start.
        tau: (W, H) time offsets of the targets from the start (s), increasing along H.
        weight: (W, H) each target's weight in the trajectory term (0 where masked).
    """

    start: Tensor
    targets: Tensor
    mask: Tensor
    tau: Tensor
    weight: Tensor


def build_windows(
    slices: list[NDArray[np.int64]],
    dt: float,
    horizon_s: float,
    n_targets: int,
    mode: str = "horizon",
    rate: float = 1.0,
) -> Windows:
    """Every sample but a demo's last as a window start, with ``n_targets`` later samples.

    Args:
        slices: per demo, its sample indices in time order.
        dt: sample period (s).
        horizon_s: ``horizon`` mode: the horizon of the last target (s).
        n_targets: targets per window, evenly spaced in time.
        mode: ``horizon``: targets every ``horizon_s / n_targets`` up to ``horizon_s``
            (past the demo's end masked), weighted 1/τ² — a drift δ·τ counts as a
            velocity error δ; ``to_end``: targets evenly spaced from the start to the
            demo's last sample, weighted ``rate²`` (errors in units of the skill's time
            unit), so every window asks for the rest of its demo, arrival included.
        rate: the skill's time unit (1/s), for ``to_end``.
    """
    if mode not in ("horizon", "to_end"):
        raise ValueError(f"window mode must be 'horizon' or 'to_end', got {mode!r}")
    H = n_targets
    starts: list[NDArray[np.int64]] = []
    targets: list[NDArray[np.int64]] = []
    masks: list[NDArray[np.float64]] = []
    taus: list[NDArray[np.float64]] = []
    stride = max(1, round(horizon_s / H / dt))
    for sl in slices:
        T = len(sl)
        if T < 2:
            continue
        a = np.arange(T - 1)
        if mode == "horizon":
            off = np.broadcast_to(stride * np.arange(1, H + 1), (T - 1, H))
            b = a[:, None] + off
            m = (b < T).astype(np.float64)
        else:
            rem = (T - 1 - a)[:, None]
            off = np.maximum(1, np.round(rem * np.arange(1, H + 1)[None, :] / H)).astype(np.int64)
            b = a[:, None] + off
            m = np.ones_like(off, dtype=np.float64)
            m[:, 1:] *= np.diff(off, axis=1) > 0  # a repeated target counts once
        starts.append(sl[a])
        targets.append(sl[np.minimum(b, T - 1)])
        masks.append(m)
        taus.append(np.asarray(off, dtype=np.float64) * dt)
    if not starts:
        z = torch.zeros(0, dtype=torch.long)
        e = torch.zeros(0, H)
        return Windows(z, z.reshape(0, H), e, e, e)
    mask = torch.from_numpy(np.concatenate(masks)).float()
    tau = torch.from_numpy(np.concatenate(taus)).float()
    weight = mask / tau**2 if mode == "horizon" else mask * float(rate) ** 2
    return Windows(
        torch.from_numpy(np.concatenate(starts)),
        torch.from_numpy(np.concatenate(targets)),
        mask,
        tau,
        weight,
    )


def latent_flow(prim: Primitive, z0: Tensor, tau: Tensor, substeps: int = 1) -> Tensor:
    """φ^g(τ_k) from z0 (B, m) at increasing times tau (B, n) by classical RK4: (B, n, m).

    Each interval τ_k − τ_{k−1} (τ_0 = 0) is one RK4 step (or ``substeps``), row by row.
    """
    z = z0
    out = []
    prev = torch.zeros_like(tau[:, :1])
    for k in range(tau.shape[1]):
        h = ((tau[:, k : k + 1] - prev) / substeps).to(z.dtype)
        prev = tau[:, k : k + 1]
        for _ in range(substeps):
            k1 = prim(z)
            k2 = prim(z + 0.5 * h * k1)
            k3 = prim(z + 0.5 * h * k2)
            k4 = prim(z + h * k3)
            z = z + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(z)
    return torch.stack(out, 1)


def window_losses(
    model: StableVectorField,
    u: Tensor,
    udot: Tensor,
    win: Windows,
    sel: Tensor,
    substeps: int = 1,
) -> tuple[Tensor, Tensor]:
    """(velocity term, trajectory term) on the windows ``sel`` (normalised coordinates).

    Args:
        model: the field.
        u: (N, m) normalised chart states of all samples.
        udot: (N, m) their normalised chart velocities.
        win: the windows.
        sel: indices of the windows of this batch.
        substeps: RK4 sub-steps per target interval.
    """
    st = win.start[sel]
    tg = win.targets[sel]
    mask = win.mask[sel].to(u.dtype)
    B, H = tg.shape
    pts = torch.cat([st, tg.reshape(-1)])
    z, J = model.flow.forward_with_jacobian(u[pts])
    g = model.primitive(z)
    v = torch.linalg.solve(J, g[..., None])[..., 0]
    verr = v - udot[pts]
    w = torch.cat([torch.ones(B, dtype=u.dtype), mask.reshape(-1)])  # targets past a demo's end repeat it
    vel = ((verr * verr).sum(-1) * w).sum() / w.sum()
    z_pred = latent_flow(model.primitive, z[:B], win.tau[sel].to(u.dtype), substeps)  # (B, H, m)
    z_t = z[B:].reshape(B * H, -1)
    e = torch.linalg.solve(J[B:], (z_pred.reshape(B * H, -1) - z_t)[..., None])[..., 0]
    per = (e * e).sum(-1).reshape(B, H) * win.weight[sel].to(u.dtype)
    traj = per.sum() / mask.sum().clamp(min=1.0)
    return vel, traj



def _velocity_loss(model: StableVectorField, y: Tensor, ydot: Tensor, inv_scale: Tensor) -> Tensor:
    """Mean ‖(ẏ̂ − svf(ŷ)) / scale‖² (Algorithm 1 in normalised coordinates)."""
    err = (ydot - model(y)) * inv_scale
    out: Tensor = (err * err).sum(-1).mean()
    return out


class Objective:
    """The training objective of one skill over a set of demos: batches, loss, evaluation.

    With ``weight == 0`` it is the velocity regression alone over shuffled samples
    (batches of ``batch_size`` samples, the thesis's Algorithm 1). Otherwise every
    sample starts a window (:func:`build_windows`) with ``n_targets`` later samples up
    to ``horizon_s``; a batch holds ``batch_size // (1 + n_targets)`` windows (about
    ``batch_size`` field evaluations, the velocity regression's cost) and its loss is
    the velocity term at the windows' samples plus ``weight`` × the trajectory term
    (:func:`window_losses`).

    Args:
        model: the field (its normalisation is applied to the data).
        states: (N, m) chart states of all samples (not normalised).
        velocities: (N, m) their chart velocities.
        samples: the set's sample indices (in time order within each demo).
        demo_index: (N,) the demo of every sample.
        dt: sample period (s).
        weight: the trajectory term's weight (0: velocity regression only).
        horizon_s: the last target's horizon (s), ``horizon`` mode.
        n_targets: targets per window.
        batch_size: field evaluations per batch.
        mode: the windows' targets (:func:`build_windows`).
        rate: the skill's time unit (1/s): ``to_end`` weights, and the latent RK4 step
            (at most :data:`MAX_LATENT_STEP` time units, :data:`MAX_SUBSTEPS` per interval).
    """

    def __init__(
        self,
        model: StableVectorField,
        states: Tensor,
        velocities: Tensor,
        samples: NDArray[np.int64],
        demo_index: NDArray[np.int64],
        dt: float,
        weight: float,
        horizon_s: float,
        n_targets: int,
        batch_size: int,
        mode: str = "horizon",
        rate: float = 1.0,
    ) -> None:
        self.inv_scale = 1.0 / model.scale.detach().to(states.dtype)
        self.y, self.ydot = states, velocities
        self.u = states * self.inv_scale
        self.udot = velocities * self.inv_scale
        self.weight = float(weight)
        self.samples = torch.from_numpy(np.asarray(samples, dtype=np.int64))
        self.windows: Windows | None = None
        self.substeps = 1
        if self.weight > 0:
            di = demo_index[samples]
            slices = [samples[di == d] for d in np.unique(di)]
            self.windows = build_windows(slices, dt, horizon_s, n_targets, mode, rate)
            self.batch = max(1, batch_size // (1 + n_targets))
            tau = self.windows.tau
            prev = torch.cat([torch.zeros_like(tau[:, :1]), tau[:, :-1]], 1)
            inc = float((tau - prev).max()) if tau.numel() else 0.0
            self.substeps = min(MAX_SUBSTEPS, max(1, math.ceil(inc * rate / MAX_LATENT_STEP)))
        else:
            self.batch = batch_size

    @property
    def size(self) -> int:
        """Items (samples, or windows) per full pass."""
        return int(self.windows.start.shape[0]) if self.windows is not None else int(self.samples.shape[0])

    def epoch_items(self, samples: int | None = None) -> int:
        """Items per epoch: ``samples`` (default: the set's size) field evaluations' worth.

        A window evaluates the field at 1 + H samples, so an epoch of windows draws
        ``samples / (1 + H)`` random windows: an epoch costs about the same whatever the objective.
        """
        n = int(self.samples.shape[0]) if samples is None else samples
        if self.windows is None:
            return n
        per = 1 + int(self.windows.targets.shape[1])
        return max(1, math.ceil(n / per))

    def batches(self, gen: torch.Generator, limit: int | None = None) -> list[Tensor]:
        """One epoch's shuffled batches (item indices): ``limit`` items (default: each item once).

        More items than the set has take several shuffled passes (small data sets get as
        many optimiser steps per epoch as large ones).
        """
        n = self.size if limit is None else limit
        perms = [torch.randperm(self.size, generator=gen) for _ in range(max(1, math.ceil(n / self.size)))]
        perm = torch.cat(perms)[:n] if len(perms) > 1 else perms[0][:n]
        return [perm[i : i + self.batch] for i in range(0, perm.shape[0], self.batch)]

    def loss(self, model: StableVectorField, sel: Tensor) -> Tensor:
        """The batch's loss (with gradient)."""
        if self.windows is None:
            idx = self.samples[sel]
            return _velocity_loss(model, self.y[idx], self.ydot[idx], self.inv_scale)
        vel, traj = window_losses(model, self.u, self.udot, self.windows, sel, self.substeps)
        return vel + self.weight * traj

    def evaluate(self, model: StableVectorField, limit: int | None = None, chunk: int = 4096) -> float:
        """The mean loss over (the first ``limit`` evenly spread items of) the set, no gradient."""
        n = self.size
        if n == 0:
            return math.nan
        items = torch.arange(n)
        if limit is not None and n > limit:
            items = torch.from_numpy(np.unique(np.linspace(0, n - 1, limit).round().astype(np.int64)))
        step = chunk if self.windows is None else max(1, chunk // self.batch) * self.batch
        total = 0.0
        with torch.no_grad():
            for s in range(0, items.shape[0], step):
                sel = items[s : s + step]
                total += float(self.loss(model, sel)) * sel.shape[0]
        return total / items.shape[0]

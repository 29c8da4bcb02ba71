"""The bounded diffeomorphism f_θ: K explicit Euler steps of α ⊙ ψ_θ (thesis eq. 3.14, 4.5).

One step is ``y ← y + h·v(y)`` with ``h = 1/K`` and, blockwise,
``v_b(y) = α_b(y_b)·(ψ_b(y) − ψ_b(a_b(y)))`` where the *anchor* ``a_b(y)`` is
``y`` with block b set to 0 for a block pinned at the target (poly constraint),
or the origin for an unpinned block (lieflows constraint). Either way
``v(0) = 0``: f_θ(0) = 0 and Φ(x_H) = x_H hold exactly, for every θ.

Invertibility for every θ (by construction): with ``Lψ = Lip(ψ)`` certified by
:class:`~lieskill.skill.networks.LipschitzMLP`,

    Lip(v) ≤ Lψ·(1 + √P + Σ_b q_b) + Σ_b s_b·C_b,

P the number of pinned blocks, ``q_b`` the pin's ``sup ‖∇pin‖·‖y_b‖`` (< 1 for every δ),
``s_b`` the slope of a block's boundary factor (π side, workspace box) and
``C_b = 2·B_b·√n_b`` the bound on ``‖ψ_b(y) − ψ_b(a_b(y))‖`` given by ψ's output bound
``B_b``. ``Lψ`` and ``B_b`` are chosen so that this is ``κ/h`` with κ < 1 (default
0.95): each step is then a bi-Lipschitz homeomorphism (Banach fixed point), its
Jacobian ``I + h·Dv`` has ``‖h·Dv‖ < 1`` so ``det > 0``, and the inverse is the
fixed-point iteration ``y ← y_{k+1} − h·v(y)``, a contraction with factor κ.

The exact Jacobian is propagated through the steps in forward mode,
``J_{k+1} = (I + h·Dv(y_k))·J_k``, with ψ's value and its tangents in the same GEMMs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from lieskill.errors import ModelError
from lieskill.skill.constraints import Constraint
from lieskill.skill.layout import ChartLayout
from lieskill.skill.networks import LipschitzMLP

__all__ = ["LIPSCHITZ_SHARE", "EulerFlow"]

LIPSCHITZ_SHARE = 0.8
"""Share of the step budget κ/h given to Lip(ψ) when some block's outputs are bounded."""


class EulerFlow(nn.Module):
    """f_θ on normalised chart coordinates ``R^m`` (batch shape (N, m)).

    Args:
        layout: the chart's blocks.
        constraint: the flow constraint α.
        hidden: ψ's hidden widths (thesis: (512, 512)).
        activation: ψ's activation (thesis: relu; tanh, elu, softplus are smooth).
        steps: K, the number of Euler steps (thesis: 5).
        kappa: per-step contraction target κ = h·Lip(v) < 1.
        lipschitz_share: the share of the budget κ/h given to ψ's Lipschitz constant
            when some block needs an output bound (the rest bounds the outputs).
    """

    def __init__(
        self,
        layout: ChartLayout,
        constraint: Constraint,
        hidden: Sequence[int] = (512, 512),
        activation: str = "relu",
        steps: int = 5,
        kappa: float = 0.95,
        lipschitz_share: float = LIPSCHITZ_SHARE,
    ) -> None:
        super().__init__()
        if steps < 1:
            raise ModelError(f"the flow needs at least 1 Euler step, got steps={steps}")
        if not 0 < kappa < 1:
            raise ModelError(f"kappa must be in (0, 1) for an invertible step, got {kappa}")
        if not 0 < lipschitz_share <= 1:
            raise ModelError(f"lipschitz_share must be in (0, 1], got {lipschitz_share}")
        self.layout = layout
        self.constraint = constraint
        self.steps = int(steps)
        self.h = 1.0 / steps
        self.kappa = float(kappa)
        m = layout.dim
        budget = kappa / self.h
        pinned = [b for b in layout.blocks if constraint.pinned(b)]
        q = sum(constraint.pin_slope_distance(b) for b in layout.blocks)
        denom = 1.0 + math.sqrt(len(pinned)) + q
        bounded = [b for b in layout.blocks if constraint.bounded(b)]
        share = lipschitz_share if bounded else 1.0
        self.psi_lipschitz = share * budget / denom
        bound = torch.full((m,), math.inf)
        rest = (1.0 - share) * budget
        for b in bounded:
            c_b = rest / (len(bounded) * constraint.boundary_slope(b))
            bound[b.slice] = c_b / (2 * math.sqrt(b.size))
        self.psi = LipschitzMLP(m, m, hidden, activation, self.psi_lipschitz, bound)
        self._denom = denom

    # ---- certificate ---------------------------------------------------------------
    def step_lipschitz_bound(self) -> float:
        """The certified bound on ``h·Lip(v)`` of one step, from the current weights (< 1)."""
        lpsi = self.psi.certified_lipschitz()
        total = lpsi * self._denom
        bound = self.psi.out_bound
        for b in self.layout.blocks:
            if self.constraint.bounded(b):
                c_b = 2 * float(bound[b.start]) * math.sqrt(b.size)
                total += self.constraint.boundary_slope(b) * c_b
        return self.h * total

    # ---- helpers -------------------------------------------------------------------------
    def _anchor_points(self, x: Tensor) -> list[Tensor]:
        """Copies of ``x`` (…, m) with each pinned block zeroed (features on the last axis)."""
        out = []
        for b in self.layout.blocks:
            if self.constraint.pinned(b):
                xb = x.clone()
                xb[..., b.slice] = 0
                out.append(xb)
        return out

    def _needs_origin(self) -> bool:
        return not all(self.constraint.pinned(b) for b in self.layout.blocks)

    def _origin_value(self, like: Tensor) -> Tensor | None:
        """ψ(0) (1, m), cached with ψ's weights when no gradient is recorded; else ``None``.

        ``None`` tells the caller to evaluate ψ(0) inside its own batched call
        (training), which keeps v(0) = 0 bit-exact; the cached value agrees with
        it to rounding (~1e-16 relative).
        """
        if torch.is_grad_enabled():
            return None
        key = (self.psi.weights_key(), like.dtype)
        if getattr(self, "_origin_key", None) != key:
            self._origin_cache = self.psi(torch.zeros(1, self.layout.dim, dtype=like.dtype))
            self._origin_key = key
        cached: Tensor = self._origin_cache
        return cached

    def velocity(self, y: Tensor, layers: list[tuple[Tensor, Tensor]] | None = None) -> Tensor:
        """The step's vector field ``v(y) = α(y) ⊙ (ψ(y) − ψ(a(y)))`` for y (N, m).

        The anchors go through ψ in the same call as y, so that v(0) is exactly 0.
        """
        n = y.shape[0]
        pts = [y, *self._anchor_points(y)]
        if self._needs_origin():
            pts.append(torch.zeros_like(y[:1]))
        out = self.psi(torch.cat(pts, 0), layers)
        psi_y = out[:n]
        cols = []
        k = 1
        for b in self.layout.blocks:
            if self.constraint.pinned(b):
                ref = out[k * n : (k + 1) * n, b.slice]
                k += 1
            else:
                ref = out[-1:, b.slice]
            a, _ = self.constraint.factor(b, y[:, b.slice])
            cols.append(a[:, None] * (psi_y[:, b.slice] - ref))
        return torch.cat(cols, -1)

    def _velocity_tangent(self, x: Tensor, layers: list[tuple[Tensor, Tensor]]) -> Tensor:
        """Value and tangents of v: x (N, c+1, m) → (N, c+1, m) (row 0 value)."""
        n = x.shape[0]
        pts = [x, *self._anchor_points(x)]
        origin = self._origin_value(x) if self._needs_origin() else None
        if self._needs_origin() and origin is None:
            pts.append(torch.zeros_like(x[:1]))  # ψ(0): zero value and zero tangents
        out = self.psi.forward_tangent(torch.cat(pts, 0) if len(pts) > 1 else x, layers)
        psi_x = out[:n]
        y, tang = x[:, 0], x[:, 1:]
        cols = []
        k = 1
        for b in self.layout.blocks:
            if self.constraint.pinned(b):
                d = psi_x[:, :, b.slice] - out[k * n : (k + 1) * n, :, b.slice]
                k += 1
            elif origin is not None:
                d = psi_x[:, :, b.slice].clone()
                d[:, 0] -= origin[:, b.slice]
            else:
                d = psi_x[:, :, b.slice] - out[-1:, :, b.slice]
            if self.constraint.is_identity(b):  # α ≡ 1: v_b = δψ_b, no product-rule term
                cols.append(d)
                continue
            a, g = self.constraint.factor(b, y[:, b.slice])
            da = tang[:, :, b.slice] @ g[:, :, None]  # (N, c, 1) = ∇α_b · tangent
            upd = d * a[:, None, None]
            upd[:, 1:] += da * d[:, :1]
            cols.append(upd)
        return torch.cat(cols, -1) if len(cols) > 1 else cols[0]

    # ---- public maps --------------------------------------------------------------------
    def forward(self, u: Tensor) -> Tensor:
        """The latent points z = f_θ(u) for u (N, m)."""
        y = u
        layers = self.psi.layer_weights()
        for _ in range(self.steps):
            y = y + self.h * self.velocity(y, layers)
        return y

    def forward_with_jacobian(self, u: Tensor) -> tuple[Tensor, Tensor]:
        """The latent points z = f_θ(u) and the exact ``J[n, i, j] = ∂z_i/∂u_j`` (N, m, m)."""
        n, m = u.shape
        eye = torch.eye(m, dtype=u.dtype, device=u.device).expand(n, m, m)
        x = torch.cat([u[:, None], eye], 1)  # rows: value, then ∂y/∂u_j for each j
        layers = self.psi.layer_weights()  # once per evaluation (exact spectral norms)
        for _ in range(self.steps):
            x = x + self.h * self._velocity_tangent(x, layers)
        return x[:, 0], x[:, 1:].transpose(1, 2)

    def inverse(self, z: Tensor, tol: float = 1e-12, max_iter: int = 2000) -> Tensor:
        """The preimage u = f_θ⁻¹(z), stepping back with the fixed point ``y ← y_{k+1} − h·v(y)``.

        Each iteration contracts the error by at least κ (usually far more). Stops
        when an iteration moves no coordinate by more than ``tol``.
        """
        y_next = z
        with torch.no_grad():
            layers = self.psi.layer_weights()
            for _ in range(self.steps):
                y = y_next.clone()
                for _ in range(max_iter):
                    y_new = y_next - self.h * self.velocity(y, layers)
                    done = bool((y_new - y).abs().max() <= tol)
                    y = y_new
                    if done:
                        break
                y_next = y
        return y_next

    def log_abs_det_jacobian(self, u: Tensor) -> Tensor:
        """``log |det J_f(u)|`` (N,) from the exact Jacobian."""
        _, J = self.forward_with_jacobian(u)
        out: Tensor = torch.linalg.slogdet(J).logabsdet
        return out

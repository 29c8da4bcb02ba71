"""Flow constraints α(ŷ) ∈ [0, 1], applied blockwise (thesis eq. 3.17, 4.4, 4.5).

A constraint gives, for every block of the chart layout, a scalar factor
``α_b(ŷ_b)`` that multiplies that block's components of the flow's vector field.
Each factor is a product ``pin_b · bnd_b``:

- ``pin_b`` vanishes at the target (ŷ_b = 0) so the flow cannot move it
  (f_θ(0) = 0, Φ(x_H) = x_H exactly). It is the thesis's polynomial
  ``α_pos(s) = min(1, 1 + (s − 1)^(2δ+1))`` with ``s = ‖ŷ_b‖₁`` for positions and
  extra dims, and the target side of ``α_ori = min(1, 1 − (2‖ω‖/π − 1)^(2δ))`` for
  rotations (``‖ω‖ < π/2``).
- ``bnd_b`` vanishes on a boundary where Φ must be the identity: the first
  cover's boundary ‖ω‖ = π (``1 − (‖ω‖/π)²``, eq. 3.17) and optionally the faces
  of a workspace box. On the π side we use the gentle factor of eq. 3.17 for
  *both* constraints: the thesis's poly α_ori is as steep at π as at the
  target, which buys nothing (demonstrations are not near π) and would cost
  the rotation block most of its Lipschitz budget.

The flow pairs each pinned block with an anchor (``ψ_b(ŷ) − ψ_b(ŷ with ŷ_b = 0)``),
so the steepness of ``pin_b`` does not enter the step's Lipschitz bound beyond
``sup ‖∇pin_b(ŷ_b)‖·‖ŷ_b‖`` (see :meth:`Constraint.pin_slope_distance`), which is
below 1 for every δ. Coordinates here are the *normalised* chart coordinates of
the model (positions divided by the position length scale).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from lieskill.errors import ModelError
from lieskill.skill.layout import Block, ChartLayout

__all__ = ["Constraint", "WorkspaceBox", "make_constraint"]


@dataclass(frozen=True)
class WorkspaceBox:
    """An axis-aligned box of the position block (normalised chart coordinates).

    α is multiplied by ``∏ᵢ max(0, 1 − ((p_i − c_i)/w_i)²)``, zero on the faces and
    outside: f_θ maps the box onto itself and is the identity outside it.
    """

    center: tuple[float, float, float]
    half_width: tuple[float, float, float]

    def __post_init__(self) -> None:
        if any(w <= 0 for w in self.half_width):
            raise ModelError(f"workspace box half-widths must be > 0, got {self.half_width}")

    def factor(self, p: Tensor) -> tuple[Tensor, Tensor]:
        """Return the box factor (N,) and its gradient (N, 3) at positions ``p`` (N, 3)."""
        c = p.new_tensor(self.center)
        w = p.new_tensor(self.half_width)
        u = (p - c) / w
        one_d = (1 - u * u).clamp(min=0.0)  # (N, 3)
        dd = torch.where(one_d > 0, -2 * u / w, torch.zeros_like(u))
        prod = one_d.prod(-1)
        # d/dp_i ∏_j b_j = b_i' ∏_{j≠i} b_j (three factors: no division by zero)
        others = torch.stack(
            [one_d[:, 1] * one_d[:, 2], one_d[:, 0] * one_d[:, 2], one_d[:, 0] * one_d[:, 1]], -1
        )
        return prod, dd * others

    def slope_bound(self) -> float:
        """``sup ‖∇ factor‖₂ ≤ ‖(2/w_i)_i‖₂``."""
        return math.sqrt(sum((2.0 / w) ** 2 for w in self.half_width))


@dataclass(frozen=True)
class Constraint:
    """A blockwise flow constraint (see the module docstring).

    Attributes:
        kind: ``"lieflows"`` (only the first-cover boundary ‖ω‖ = π; the target is
            pinned by the flow's ψ(0) anchor instead) or ``"poly"`` (thesis eq. 4.4:
            every block pinned at the target with steepness δ).
        delta: the integer δ ≥ 1 of the poly constraint.
        box: an optional workspace box on the position block.
    """

    kind: str = "poly"
    delta: int = 5
    box: WorkspaceBox | None = field(default=None)

    def __post_init__(self) -> None:
        if self.kind not in ("lieflows", "poly"):
            raise ModelError(f"constraint must be 'lieflows' or 'poly', got {self.kind!r}")
        if self.kind == "poly" and (not isinstance(self.delta, int) or self.delta < 1):
            raise ModelError(f"poly constraint needs an integer delta >= 1, got {self.delta!r}")

    # ---- which blocks carry what -------------------------------------------------
    def pinned(self, block: Block) -> bool:
        """Whether the block's factor vanishes at the target (needs a projection anchor)."""
        return self.kind == "poly"

    def bounded(self, block: Block) -> bool:
        """Whether the block's factor has a boundary part (its ψ output must be bounded)."""
        return block.kind == "rot" or (block.kind == "pos" and self.box is not None)

    def is_identity(self, block: Block) -> bool:
        """Whether α_b ≡ 1 (neither pinned nor bounded)."""
        return not self.pinned(block) and not self.bounded(block)

    # ---- values and gradients ----------------------------------------------------
    def factor(self, block: Block, yb: Tensor) -> tuple[Tensor, Tensor]:
        """α_b and ∇α_b at block coordinates ``yb`` (N, n_b) → ((N,), (N, n_b))."""
        one = torch.ones(yb.shape[0], dtype=yb.dtype, device=yb.device)
        a, g = one, torch.zeros_like(yb)
        if self.pinned(block):
            p, gp = self._pin(block, yb)
            a, g = p, gp
        if block.kind == "rot":
            b, gb = _pi_factor(yb)
            a, g = a * b, g * b[:, None] + a[:, None] * gb
        if block.kind == "pos" and self.box is not None:
            b, gb = self.box.factor(yb)
            a, g = a * b, g * b[:, None] + a[:, None] * gb
        return a, g

    def _pin(self, block: Block, yb: Tensor) -> tuple[Tensor, Tensor]:
        d = self.delta
        if block.kind == "rot":
            r = torch.linalg.vector_norm(yb, dim=-1)
            t = (1 - 2 * r / math.pi).clamp(min=0.0)
            pin = 1 - t ** (2 * d)
            dpin_dr = (4 * d / math.pi) * t ** (2 * d - 1)
            safe_r = torch.where(r > 0, r, torch.ones_like(r))
            unit = torch.where((r > 0)[:, None], yb / safe_r[:, None], torch.zeros_like(yb))
            return pin, dpin_dr[:, None] * unit
        s = yb.abs().sum(-1)
        t = (1 - s).clamp(min=0.0)
        pin = 1 - t ** (2 * d + 1)
        dpin_ds = (2 * d + 1) * t ** (2 * d)
        return pin, dpin_ds[:, None] * torch.sign(yb)

    def alpha(self, layout: ChartLayout, y: Tensor) -> Tensor:
        """The full α vector (N, m): each block's factor broadcast over its dims (eq. 4.5)."""
        cols = []
        for b in layout.blocks:
            a, _ = self.factor(b, y[:, b.slice])
            cols.append(a[:, None].expand(-1, b.size))
        return torch.cat(cols, dim=-1)

    # ---- constants of the Lipschitz certificate -----------------------------------
    def pin_slope_distance(self, block: Block) -> float:
        """``q_b = sup ‖∇pin_b(y)‖₂·‖y‖₂`` (0 for unpinned blocks).

        Positions (L1 pin): ‖∇pin‖ = (2δ+1)(1−s)^{2δ}·‖sign y‖ ≤ (2δ+1)(1−s)^{2δ}√n and
        ‖y‖₂ ≤ s, so q ≤ √n·max_s (2δ+1)(1−s)^{2δ}s = √n·(2δ/(2δ+1))^{2δ}.
        Rotations: with t = 2r/π, q = max_t 2δ(1−t)^{2δ−1}t = (1 − 1/(2δ))^{2δ−1}.
        The poly pin's bnd part (≤ 1) only shrinks these.
        """
        if not self.pinned(block):
            return 0.0
        d = self.delta
        if block.kind == "rot":
            return (1 - 1 / (2 * d)) ** (2 * d - 1)
        return math.sqrt(block.size) * (2 * d / (2 * d + 1)) ** (2 * d)

    def boundary_slope(self, block: Block) -> float:
        """``s_b = sup ‖∇bnd_b‖₂``: 2/π for the π factor, the box's slope for positions."""
        s = 0.0
        if block.kind == "rot":
            s += 2 / math.pi
        if block.kind == "pos" and self.box is not None:
            s += self.box.slope_bound()
        return s

    def to_dict(self) -> dict[str, object]:
        """Serialisable description (inverse of :func:`make_constraint`)."""
        box = None
        if self.box is not None:
            box = {"center": list(self.box.center), "half_width": list(self.box.half_width)}
        return {"kind": self.kind, "delta": self.delta, "box": box}


def _pi_factor(w: Tensor) -> tuple[Tensor, Tensor]:
    """``max(0, 1 − (‖ω‖/π)²)`` and its gradient ``−2ω/π²`` (zero beyond π), eq. 3.17."""
    r2 = (w * w).sum(-1)
    inside = r2 < math.pi**2
    a = torch.where(inside, 1 - r2 / math.pi**2, torch.zeros_like(r2))
    g = torch.where(inside[:, None], -2 * w / math.pi**2, torch.zeros_like(w))
    return a, g


def make_constraint(spec: dict[str, object]) -> Constraint:
    """Build a :class:`Constraint` from its :meth:`Constraint.to_dict` form."""
    box = spec.get("box")
    wbox = None
    if box is not None:
        if not isinstance(box, dict):
            raise ModelError(f"constraint box must be a mapping, got {box!r}")
        c = [float(v) for v in box["center"]]
        w = [float(v) for v in box["half_width"]]
        wbox = WorkspaceBox((c[0], c[1], c[2]), (w[0], w[1], w[2]))
    delta = spec.get("delta", 5)
    if not isinstance(delta, int):
        raise ModelError(f"constraint delta must be an integer, got {delta!r}")
    return Constraint(kind=str(spec.get("kind", "poly")), delta=delta, box=wbox)

"""Latent primitives g(z): dynamical systems stable for every network output (DESIGN §4).

- ``linear``: g = −z.
- ``tanh``: g = −β(z) ⊙ tanh(z), β = exp(nn(z)) + ε (thesis eq. 4.6–4.7 with the
  stabilising minus sign the printed eq. 4.6 lacks). V = ‖z‖² decreases strictly
  away from 0 whatever nn outputs, since β > 0 and z·tanh(z) > 0. With ``rotation``
  it adds a turn about the origin, ``σ(‖z‖)·Ω(z)·z`` with Ω(z) skew-symmetric and
  block-diagonal over the chart's blocks (its n(n−1)/2 entries per block of n coordinates
  a bounded network's outputs) and σ(r) = tanh(r)/r: z·Ω(z)z = 0
  for every Ω, so V̇ = −2 z·(β ⊙ tanh z) is unchanged and still < 0 for z ≠ 0; the
  only equilibrium is 0 (z·g(z) = 0 forces z = 0) and the linearisation there,
  −diag(β(0)) + Ω(0), has every eigenvalue's real part ≤ −min β(0) < 0. Paths can
  then curl or spiral into the target in the latent space (a G's hook, a turn about
  the goal) instead of the flow having to unwind them into monotone ones.
- ``limit_cycle``: in plane coordinates w = A z (a fixed rotation and scale that
  map the demonstrations' cycle plane onto (u, v)), with d = ‖(u, v)‖:
  ``g_uv = −e^{β}·tanh(d − 1)·(u, v) + s·e^{ω}·(−v, u)`` and ``g_rest = −e^{γ} ⊙ tanh(w_rest)``,
  then ż = A⁻¹ g(w). Radially ḋ = −e^{β}·tanh(d − 1)·d, so every orbit with d > 0
  converges to the unit circle, the origin is a source, and the field is continuous
  there (the printed eq. 4.9 has sign errors and is discontinuous at the origin).
  s = ±1 is the demonstrations' direction of travel.

All speed networks have outputs squashed to [−b, b] (``speed_bound`` b, default 3), so
speeds stay within rate·[e^{−b}, e^{b}] (+ε): bounded, so fixed-step rollouts stay stable.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from lieskill.errors import ModelError
from lieskill.skill.layout import ChartLayout
from lieskill.skill.networks import MLP

__all__ = [
    "NATIVE_MAX_SKEW",
    "CyclePlane",
    "KernelForm",
    "LimitCyclePrimitive",
    "LinearPrimitive",
    "Primitive",
    "TanhPrimitive",
    "fit_cycle_plane",
]


def _bound(b: float) -> float:
    if not 0 < b <= 10:
        raise ModelError(f"primitive speed_bound must be in (0, 10] (speeds within e^±bound), got {b}")
    return float(b)


@dataclass(frozen=True)
class KernelForm:
    """A primitive's part of the native kernel's flat parameters (:func:`lieskill.skill.native.pack`).

    Attributes:
        kind: the kernel's name of the primitive's formula (``linear``, ``tanh`` or ``limit_cycle``).
        rate: the constant speed factor (1/s), folded into the kernel's output scale
            (it commutes with J⁻¹).
        eps: β's floor ε (0 for formulas without one).
        direction: the direction of travel s = ±1 (1 for formulas without one).
        nets: the speed networks, in the kernel's reading order.
        extras: the tensors the kernel reads after the networks, in order.
    """

    kind: str
    rate: float
    eps: float = 0.0
    direction: float = 1.0
    nets: tuple[MLP, ...] = ()
    extras: tuple[Tensor, ...] = ()


class Primitive(nn.Module):
    """Base of the latent primitives: ``forward(z) -> ż`` for z (N, m).

    Every primitive's speeds are multiplied by a fixed ``rate`` (1/s, > 0): the time
    unit of the data (the inverse of the demos' duration, or 2π over their period for
    cycles), so that the speed networks' bounded range e^{±3} sits around the
    demonstrated time scale whatever it is. A positive constant factor changes no
    trajectory's path or stability, only its timing.
    """

    kind: str = "base"
    is_cycle: bool = False
    rate: float = 1.0

    def _set_rate(self, rate: float) -> None:
        if not rate > 0 or rate == float("inf"):
            raise ModelError(f"primitive rate must be a positive finite number (1/s), got {rate}")
        self.rate = float(rate)

    def forward(self, z: Tensor) -> Tensor:
        """The latent velocity ż = g(z)."""
        raise NotImplementedError

    def kernel_form(self) -> KernelForm:
        """What the native kernel needs of this primitive (its formula, constants and networks).

        Raises:
            ValueError: the kernel has no formula for this primitive (callers then use torch).
        """
        raise ValueError(f"no native kernel for primitive {self.kind!r}")


class LinearPrimitive(Primitive):
    """g(z) = −z: the exponentially stable linear attractor at the origin."""

    kind = "linear"

    def __init__(self, rate: float = 1.0) -> None:
        super().__init__()
        self._set_rate(rate)

    def forward(self, z: Tensor) -> Tensor:
        """g(z) = −rate·z."""
        return -self.rate * z

    def kernel_form(self) -> KernelForm:
        """The kernel's ``linear`` formula: no networks, only the rate."""
        return KernelForm("linear", self.rate)


class TanhPrimitive(Primitive):
    """g(z) = −β(z) ⊙ tanh(z) [+ σ(‖z‖)·Ω(z)·z] with β = exp(nn(z)) + ε (thesis eq. 4.6, 4.7, signed).

    Args:
        dim: latent dimension m.
        hidden: β-net hidden widths (thesis: 2×100); the Ω-net has the same.
        activation: β-net (and Ω-net) activation.
        eps: the floor ε > 0 of β, so that no region crawls (in units of ``rate``).
        rate: the time unit (1/s): ż = rate·g(z).
        speed_bound: b, the β-net's output bound: β ∈ [e^{−b}, e^{b}] + ε; the Ω-net's
            k = Σ n(n−1)/2 entries (n over the ``blocks``) lie in (−e^{b}/√k, e^{b}/√k),
            so ‖Ω‖₂ < √2·e^{b}.
        rotation: add the skew-symmetric turn ``σ(‖z‖)·Ω(z)·z``, σ(r) = tanh(r)/r, which
            leaves V = ‖z‖² and its decrease unchanged (module docstring). Its network's
            last layer starts small, so an untrained primitive barely turns.
        blocks: the sizes of the consecutive coordinate groups that turn (the chart's
            blocks: position, rotation, gripper); Ω is block-diagonal, a turn within a
            group only (a position does not turn into an angle or a gripper opening).
            None: one group of all m coordinates. Groups of one coordinate do not turn;
            with none of two or more ``rotation`` is ignored.
    """

    kind = "tanh"

    def __init__(
        self,
        dim: int,
        hidden: Sequence[int],
        activation: str,
        eps: float = 0.05,
        rate: float = 1.0,
        speed_bound: float = 3.0,
        rotation: bool = False,
        blocks: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        if eps <= 0:
            raise ModelError(f"tanh primitive needs eps > 0 (no spurious equilibria), got {eps}")
        b = _bound(speed_bound)
        self.beta_net = MLP(dim, dim, hidden, activation, bound=b)
        self.eps = float(eps)
        self._set_rate(rate)
        sizes = [dim] if blocks is None else [int(n) for n in blocks]
        if sum(sizes) != dim or min(sizes, default=0) < 1:
            raise ModelError(f"turn blocks {sizes} do not partition the {dim} latent coordinates")
        pairs = [
            (start + i, start + j)
            for start, n in zip(itertools.accumulate([0, *sizes[:-1]]), sizes, strict=True)
            for i in range(n)
            for j in range(i + 1, n)
        ]
        self.rotation = bool(rotation) and bool(pairs)
        self.skew_net: MLP | None = None
        if self.rotation:
            # Ω's upper-triangle entries, block by block, row-major within a block
            self._skew_rows = torch.tensor([i for i, _ in pairs], dtype=torch.long)
            self._skew_cols = torch.tensor([j for _, j in pairs], dtype=torch.long)
            # each entry within e^b/√k: ‖w‖ < e^b, so ‖Ω‖₂ ≤ ‖Ω‖_F < √2·e^b (β's range)
            k = len(pairs)
            self.skew_net = MLP(dim, k, hidden, activation, bound=math.exp(b) / math.sqrt(k))

    def turn(self, z: Tensor) -> Tensor:
        """The rotational part ``σ(‖z‖)·Ω(z)·z`` (N, m) (zero without ``rotation``).

        ``(Ω z)_i = Σ_{j>i} w_ij z_j − Σ_{j<i} w_ji z_j`` over the pairs (i, j) of one block,
        w the network's entries; σ(r) = tanh(r)/r (→ 1 − r²/3 as r → 0) bounds its speed by ‖Ω‖·tanh(r).
        """
        if self.skew_net is None:
            return torch.zeros_like(z)
        w = self.skew_net(z)
        i, j = self._skew_rows, self._skew_cols
        out = torch.zeros_like(z).index_add(1, i, w * z[:, j]).index_add(1, j, -w * z[:, i])
        r = torch.linalg.vector_norm(z, dim=-1, keepdim=True)
        small = r < 1e-4
        sigma = torch.where(small, 1 - r * r / 3, torch.tanh(r) / torch.where(small, 1.0, r))
        return sigma * out

    def forward(self, z: Tensor) -> Tensor:
        """ż = rate·(−(exp(nn(z)) + ε) ⊙ tanh(z) + σ(‖z‖)·Ω(z)·z)."""
        beta = torch.exp(self.beta_net(z)) + self.eps
        zdot = -beta * torch.tanh(z)
        if self.skew_net is not None:
            zdot = zdot + self.turn(z)
        if self.rate != 1.0:
            zdot = zdot * self.rate
        return zdot

    def kernel_form(self) -> KernelForm:
        """The kernel's ``tanh`` formula (eq. 4.6–4.7): ε, the β-net and the Ω-net if any.

        Raises:
            ValueError: Ω has more entries than the kernel's buffers hold (then torch).
        """
        nets: tuple[MLP, ...] = (self.beta_net,)
        if self.skew_net is not None:
            if self._skew_rows.numel() > NATIVE_MAX_SKEW:
                raise ValueError(f"no native kernel for a rotation of {self._skew_rows.numel()} entries")
            nets = (self.beta_net, self.skew_net)
        return KernelForm("tanh", self.rate, eps=self.eps, nets=nets)


NATIVE_MAX_SKEW = 32
"""The most Ω entries the native kernel evaluates (``LS_MAX_DIM``)."""


@dataclass(frozen=True)
class CyclePlane:
    """A cycle plane in normalised position coordinates.

    Attributes:
        axes: 3×3 rows (e₁, e₂, n): the in-plane axes along the cycle's major and
            minor extent and the plane normal (right-handed).
        radii: the cycle's semi-axes (a, b) along e₁, e₂ (normalised units).
        center: the cycle's centre (the target should sit here).
        direction: +1 if the cycle runs from e₁ towards e₂ (counter-clockwise about n), else −1.
    """

    axes: tuple[tuple[float, float, float], ...]
    radii: tuple[float, float]
    center: tuple[float, float, float]
    direction: int

    def to_dict(self) -> dict[str, object]:
        """Serialisable form."""
        return {
            "axes": [list(r) for r in self.axes],
            "radii": list(self.radii),
            "center": list(self.center),
            "direction": self.direction,
        }

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> CyclePlane:
        """Inverse of :meth:`to_dict`."""
        axes = tuple(tuple(float(v) for v in row) for row in d["axes"])  # type: ignore[attr-defined]
        radii = tuple(float(v) for v in d["radii"])  # type: ignore[attr-defined]
        center = tuple(float(v) for v in d["center"])  # type: ignore[attr-defined]
        direction = int(d["direction"])  # type: ignore[call-overload]
        if len(radii) != 2 or min(radii) <= 0 or direction not in (-1, 1):
            raise ModelError(f"invalid cycle plane {d!r}: radii must be 2 positive numbers, direction ±1")
        return cls(axes, (radii[0], radii[1]), (center[0], center[1], center[2]), direction)  # type: ignore[arg-type]


def fit_cycle_plane(points: Tensor, velocities: Tensor) -> CyclePlane:
    """Fit the cycle plane, semi-axes and direction from points on (or near) the cycle.

    Principal axes of the centred points give the plane (the two largest) and its
    normal (the smallest); an ellipse of semi-axes (a, b) has variances a²/2 and
    b²/2 along them. The direction is the sign of the mean angular momentum
    ``u·v̇ − v·u̇`` in plane coordinates.

    Args:
        points: (N, 3) positions on the cycle (normalised chart coordinates).
        velocities: (N, 3) their velocities.
    """
    if points.ndim != 2 or points.shape[-1] != 3 or points.shape[0] < 3:
        raise ModelError(f"fit_cycle_plane needs (N>=3, 3) points, got {tuple(points.shape)}")
    p = points.double()
    c = p.mean(0)
    cov = (p - c).T @ (p - c) / p.shape[0]
    evals, evecs = torch.linalg.eigh(cov)  # ascending
    e1, e2 = evecs[:, 2], evecs[:, 1]
    n = torch.linalg.cross(e1, e2, dim=0)
    a = float(torch.sqrt(2 * evals[2].clamp(min=1e-18)))
    b = float(torch.sqrt(2 * evals[1].clamp(min=1e-18)))
    if b < 1e-9:
        raise ModelError("the cycle points lie on a line: no plane can be fitted")
    w = (p - c) @ torch.stack([e1, e2], 1)
    wd = velocities.double() @ torch.stack([e1, e2], 1)
    mom = float((w[:, 0] * wd[:, 1] - w[:, 1] * wd[:, 0]).mean())
    rows = tuple((float(r[0]), float(r[1]), float(r[2])) for r in (e1, e2, n))
    return CyclePlane(rows, (a, b), (float(c[0]), float(c[1]), float(c[2])), 1 if mom >= 0 else -1)


class LimitCyclePrimitive(Primitive):
    """The limit-cycle primitive of DESIGN §4 (thesis eq. 4.9, corrected).

    Args:
        layout: chart layout; the cycle lies in its first ``pos`` block.
        plane: the cycle plane (rotation, semi-axes, direction).
        hidden_beta: β/γ-net widths (thesis: 2×100).
        hidden_omega: ω-net widths (thesis: 2×200).
        activation: speed-net activation.
        rate: the time unit (1/s) of every speed (ω, β, γ): ż = rate·A⁻¹ g(A z).
        speed_bound: b, the speed nets' output bound: e^{β}, e^{γ}, e^{ω} ∈ [e^{−b}, e^{b}].
    """

    kind = "limit_cycle"
    is_cycle = True
    A: Tensor
    A_inv: Tensor

    def __init__(
        self,
        layout: ChartLayout,
        plane: CyclePlane,
        hidden_beta: Sequence[int],
        hidden_omega: Sequence[int],
        activation: str,
        rate: float = 1.0,
        speed_bound: float = 3.0,
    ) -> None:
        super().__init__()
        self._set_rate(rate)
        pos = layout.first("pos")
        if pos is None or pos.size < 2:
            raise ModelError("a limit cycle needs a position block of at least 2 dims")
        m = layout.dim
        self.plane = plane
        A = torch.eye(m, dtype=torch.float64)
        axes = torch.tensor(plane.axes, dtype=torch.float64)
        scale = torch.tensor([1 / plane.radii[0], 1 / plane.radii[1], 1.0], dtype=torch.float64)
        if pos.size == 2:  # planar (R²): axes' xy part, no normal
            axes2 = axes[:2, :2]
            A[pos.slice, pos.slice] = torch.diag(scale[:2]) @ axes2
        else:
            A[pos.start : pos.start + 3, pos.start : pos.start + 3] = torch.diag(scale) @ axes
        # reorder so that the plane coordinates (u, v) come first
        order = [pos.start, pos.start + 1, *[i for i in range(m) if i not in (pos.start, pos.start + 1)]]
        A = A[order]
        self.register_buffer("A", A.to(torch.get_default_dtype()))
        self.register_buffer("A_inv", torch.linalg.inv(A).to(torch.get_default_dtype()))
        self.direction = int(plane.direction)
        b = _bound(speed_bound)
        self.beta_net = MLP(m, 1 + (m - 2), hidden_beta, activation, bound=b)  # β and γ (thesis: one net)
        self.omega_net = MLP(m, 1, hidden_omega, activation, bound=b)

    def forward(self, z: Tensor) -> Tensor:
        """ż = A⁻¹ g(A z) with g of DESIGN §4."""
        w = z @ self.A.t()
        u, v = w[:, 0], w[:, 1]
        d = torch.sqrt(u * u + v * v)
        bg = self.beta_net(z)
        beta, gamma = torch.exp(bg[:, 0]), torch.exp(bg[:, 1:])
        omega = torch.exp(self.omega_net(z)[:, 0])
        radial = -beta * torch.tanh(d - 1)
        s = float(self.direction)
        gu = radial * u - s * omega * v
        gv = radial * v + s * omega * u
        rest = -gamma * torch.tanh(w[:, 2:])
        gw = torch.cat([gu[:, None], gv[:, None], rest], -1)
        if self.rate != 1.0:
            gw = gw * self.rate
        return gw @ self.A_inv.t()

    def kernel_form(self) -> KernelForm:
        """The kernel's ``limit_cycle`` formula: s, the β/γ- and ω-nets, then A and A⁻¹."""
        return KernelForm(
            "limit_cycle",
            self.rate,
            direction=float(self.direction),
            nets=(self.beta_net, self.omega_net),
            extras=(self.A, self.A_inv),
        )

    def orbital_distance(self, z: Tensor) -> Tensor:
        """Distance in plane coordinates from the limit set {d = 1, w_rest = 0} (N,)."""
        w = z @ self.A.t()
        d = torch.linalg.vector_norm(w[:, :2], dim=-1)
        return torch.sqrt((d - 1) ** 2 + (w[:, 2:] ** 2).sum(-1))

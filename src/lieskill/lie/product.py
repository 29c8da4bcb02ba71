"""Direct products of Lie groups, e.g. SE(3) × Rᵏ for gripper dims (thesis §4.1.1).

Everything is blockwise: storage is the concatenation of the factors' storages,
tangent vectors the concatenation of their tangents, and adjoints, Jacobians
and matrix representations are block-diagonal. The chart is the product of the
factors' charts (for an Rⁿ factor: ``r − r_H``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from lieskill.lie.base import LieGroup, broadcast_shape
from lieskill.lie.rn import Rn
from lieskill.lie.se3 import SE3

__all__ = ["ProductGroup", "se3_rk"]


def _block_diag(blocks: Sequence[Tensor]) -> Tensor:
    """Batched block-diagonal matrix of ``(..., mᵢ, nᵢ)`` blocks (batch shapes broadcast)."""
    shape = broadcast_shape(*(b.shape[:-2] for b in blocks))
    rows = sum(b.shape[-2] for b in blocks)
    cols = sum(b.shape[-1] for b in blocks)
    ref = blocks[0]
    out = torch.zeros((*shape, rows, cols), dtype=ref.dtype, device=ref.device)
    r = c = 0
    for b in blocks:
        out[..., r : r + b.shape[-2], c : c + b.shape[-1]] = b
        r += b.shape[-2]
        c += b.shape[-1]
    return out


class ProductGroup(LieGroup):
    """The direct product ``G₁ × … × G_k``.

    ``to_matrix`` returns the block-diagonal matrix of the factors' matrices
    (a faithful representation); ``from_matrix`` reads those blocks back.
    ``act`` applies the *first* factor's action (to 3-D points for SE3/SO3).

    Args:
        factors: The factor groups (at least one; products are flattened).
        name: Optional spec name; defaults to the factors' names joined by ``"x"``.

    Raises:
        ValueError: If ``factors`` is empty.
    """

    def __init__(self, factors: Sequence[LieGroup], name: str | None = None) -> None:
        flat: list[LieGroup] = []
        for f in factors:
            flat.extend(f.factors if isinstance(f, ProductGroup) else [f])
        if not flat:
            raise ValueError("ProductGroup needs at least one factor")
        self.factors: tuple[LieGroup, ...] = tuple(flat)
        self.dim = sum(f.dim for f in flat)
        self.rep_dim = sum(f.rep_dim for f in flat)
        self.name = name if name is not None else "x".join(f.name for f in flat)
        self._rep_slices = self._slices([f.rep_dim for f in flat])
        self._tan_slices = self._slices([f.dim for f in flat])

    def __repr__(self) -> str:
        return f"ProductGroup({list(self.factors)!r}, name={self.name!r})"

    @staticmethod
    def _slices(sizes: Sequence[int]) -> tuple[slice, ...]:
        """Return consecutive slices of the given sizes."""
        out, start = [], 0
        for s in sizes:
            out.append(slice(start, start + s))
            start += s
        return tuple(out)

    def split(self, x: Tensor) -> list[Tensor]:
        """Split elements into the factors' elements.

        Args:
            x: Elements ``(..., rep_dim)``.

        Returns:
            One tensor per factor, ``(..., factor.rep_dim)``.
        """
        return [x[..., s] for s in self._rep_slices]

    def split_tangent(self, v: Tensor) -> list[Tensor]:
        """Split tangent vectors into the factors' tangents.

        Args:
            v: Tangent vectors ``(..., dim)``.

        Returns:
            One tensor per factor, ``(..., factor.dim)``.
        """
        return [v[..., s] for s in self._tan_slices]

    @staticmethod
    def join(parts: Sequence[Tensor]) -> Tensor:
        """Concatenate factor tensors (elements or tangents) along the last axis, broadcasting.

        Args:
            parts: One tensor per factor.

        Returns:
            The concatenation ``(..., Σ sizes)``.
        """
        shape = broadcast_shape(*(p.shape[:-1] for p in parts))
        return torch.cat([p.expand((*shape, p.shape[-1])) for p in parts], dim=-1)

    def _map1(self, fn: Callable[[LieGroup, Tensor], Tensor], x: Tensor, tangent: bool) -> Tensor:
        """Apply ``fn`` factorwise to one argument and concatenate."""
        parts = self.split_tangent(x) if tangent else self.split(x)
        return self.join([fn(f, p) for f, p in zip(self.factors, parts, strict=True)])

    def _blocks1(
        self, fn: Callable[[LieGroup, Tensor], Tensor], x: Tensor, tangent: bool
    ) -> Tensor:
        """Apply a matrix-valued ``fn`` factorwise and assemble block-diagonally."""
        parts = self.split_tangent(x) if tangent else self.split(x)
        return _block_diag([fn(f, p) for f, p in zip(self.factors, parts, strict=True)])

    # ------------------------------------------------------------ structure
    def identity(
        self, batch_shape: Sequence[int] = (), dtype: torch.dtype = torch.float64
    ) -> Tensor:
        """See :meth:`LieGroup.identity`."""
        return torch.cat([f.identity(batch_shape, dtype) for f in self.factors], dim=-1)

    def compose(self, a: Tensor, b: Tensor) -> Tensor:
        """See :meth:`LieGroup.compose`."""
        pairs = zip(self.factors, self.split(a), self.split(b), strict=True)
        return self.join([f.compose(x, y) for f, x, y in pairs])

    def inverse(self, a: Tensor) -> Tensor:
        """See :meth:`LieGroup.inverse`."""
        return self._map1(lambda f, x: f.inverse(x), a, tangent=False)

    def act(self, a: Tensor, points: Tensor) -> Tensor:
        """Action of the first factor on points. See :meth:`LieGroup.act`."""
        return self.factors[0].act(self.split(a)[0], points)

    def exp(self, v: Tensor) -> Tensor:
        """See :meth:`LieGroup.exp`."""
        return self._map1(lambda f, x: f.exp(x), v, tangent=True)

    def log(self, x: Tensor) -> Tensor:
        """See :meth:`LieGroup.log`."""
        return self._map1(lambda f, y: f.log(y), x, tangent=False)

    def adjoint(self, x: Tensor) -> Tensor:
        """Block-diagonal adjoint. See :meth:`LieGroup.adjoint`."""
        return self._blocks1(lambda f, y: f.adjoint(y), x, tangent=False)

    def jl(self, v: Tensor) -> Tensor:
        """Block-diagonal ``J_l``. See :meth:`LieGroup.jl`."""
        return self._blocks1(lambda f, y: f.jl(y), v, tangent=True)

    def jr(self, v: Tensor) -> Tensor:
        """Block-diagonal ``J_r``. See :meth:`LieGroup.jr`."""
        return self._blocks1(lambda f, y: f.jr(y), v, tangent=True)

    def jl_inv(self, v: Tensor) -> Tensor:
        """Block-diagonal ``J_l⁻¹``. See :meth:`LieGroup.jl_inv`."""
        return self._blocks1(lambda f, y: f.jl_inv(y), v, tangent=True)

    def jr_inv(self, v: Tensor) -> Tensor:
        """Block-diagonal ``J_r⁻¹``. See :meth:`LieGroup.jr_inv`."""
        return self._blocks1(lambda f, y: f.jr_inv(y), v, tangent=True)

    def to_matrix(self, x: Tensor) -> Tensor:
        """Block-diagonal matrix of the factors' matrices. See :meth:`LieGroup.to_matrix`."""
        return self._blocks1(lambda f, y: f.to_matrix(y), x, tangent=False)

    def from_matrix(self, M: Tensor) -> Tensor:
        """Read the factors' diagonal blocks. See :meth:`LieGroup.from_matrix`."""
        parts, start = [], 0
        for f in self.factors:
            k = f.to_matrix(f.identity(dtype=M.dtype)).shape[-1]
            parts.append(f.from_matrix(M[..., start : start + k, start : start + k]))
            start += k
        if start != M.shape[-1] or start != M.shape[-2]:
            raise ValueError(
                f"{self.name}.from_matrix expects ({start}, {start}) block-diagonal matrices, "
                f"got {tuple(M.shape[-2:])}"
            )
        return self.join(parts)

    def random(
        self,
        batch_shape: Sequence[int] = (),
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> Tensor:
        """Independent samples of each factor. See :meth:`LieGroup.random`."""
        return torch.cat([f.random(batch_shape, generator, dtype) for f in self.factors], dim=-1)

    def normalize(self, x: Tensor) -> Tensor:
        """See :meth:`LieGroup.normalize`."""
        return self._map1(lambda f, y: f.normalize(y), x, tangent=False)

    # ------------------------------------------------------------ charts
    def log_at(self, x: Tensor, x_H: Tensor) -> Tensor:
        """Product of the factors' charts. See :meth:`LieGroup.log_at`."""
        pairs = zip(self.factors, self.split(x), self.split(x_H), strict=True)
        return self.join([f.log_at(a, h) for f, a, h in pairs])

    def exp_at(self, v: Tensor, x_H: Tensor) -> Tensor:
        """Product of the factors' inverse charts. See :meth:`LieGroup.exp_at`."""
        pairs = zip(self.factors, self.split_tangent(v), self.split(x_H), strict=True)
        return self.join([f.exp_at(a, h) for f, a, h in pairs])

    def chart_to_body(self, v: Tensor, v_dot: Tensor) -> Tensor:
        """Blockwise. See :meth:`LieGroup.chart_to_body`."""
        pairs = zip(self.factors, self.split_tangent(v), self.split_tangent(v_dot), strict=True)
        return self.join([f.chart_to_body(a, d) for f, a, d in pairs])

    def body_to_chart(self, v: Tensor, twist: Tensor) -> Tensor:
        """Blockwise. See :meth:`LieGroup.body_to_chart`."""
        pairs = zip(self.factors, self.split_tangent(v), self.split_tangent(twist), strict=True)
        return self.join([f.body_to_chart(a, d) for f, a, d in pairs])

    def chart_radius_ok(self, v: Tensor) -> Tensor:
        """All factors in their first cover. See :meth:`LieGroup.chart_radius_ok`."""
        out = torch.ones(v.shape[:-1], dtype=torch.bool, device=v.device)
        for f, p in zip(self.factors, self.split_tangent(v), strict=True):
            out = out & f.chart_radius_ok(p)
        return out


def se3_rk(k: int, chart: str = "decoupled") -> ProductGroup:
    """Return ``SE(3) × Rᵏ`` (pose plus ``k`` gripper dims, thesis §4.1.1), named ``"se3xr{k}"``.

    Storage ``[x, y, z, qx, qy, qz, qw, r₁ … r_k]``, tangent ``[ρ, ω, r]``.

    Args:
        k: Number of gripper dims (``k ≥ 1``).
        chart: SE3 chart, ``"decoupled"`` or ``"se3"``.

    Returns:
        The product group.
    """
    return ProductGroup([SE3(chart=chart), Rn(k)], name=f"se3xr{k}")

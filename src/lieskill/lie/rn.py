"""The translation group Rⁿ (vector addition).

Exp and log are the identity, the adjoint and all Jacobians are ``I``; the
chart at ``r_H`` is ``r − r_H`` (DESIGN.md, "The method" 1, gripper dims).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from lieskill.lie.base import LieGroup

__all__ = ["Rn"]


class Rn(LieGroup):
    """The additive group Rⁿ; storage and tangent are both ``(..., n)``.

    Args:
        n: Dimension (``n ≥ 1``).

    Raises:
        ValueError: If ``n < 1``.
    """

    def __init__(self, n: int) -> None:
        if n < 1:
            raise ValueError(f"Rn needs n >= 1, got n={n}")
        self.n = n
        self.dim = n
        self.rep_dim = n
        self.name = f"r{n}"

    def _eye(self, x: Tensor) -> Tensor:
        """Return ``I_n`` broadcast over the batch of ``x``."""
        eye = torch.eye(self.n, dtype=x.dtype, device=x.device)
        return eye.expand((*x.shape[:-1], self.n, self.n))

    def identity(
        self, batch_shape: Sequence[int] = (), dtype: torch.dtype = torch.float64
    ) -> Tensor:
        """See :meth:`LieGroup.identity` (zeros)."""
        return torch.zeros((*batch_shape, self.n), dtype=dtype)

    def compose(self, a: Tensor, b: Tensor) -> Tensor:
        """See :meth:`LieGroup.compose` (``a + b``)."""
        return a + b

    def inverse(self, a: Tensor) -> Tensor:
        """See :meth:`LieGroup.inverse` (``−a``)."""
        return -a

    def act(self, a: Tensor, points: Tensor) -> Tensor:
        """Translate n-D points: ``p + a``. See :meth:`LieGroup.act`."""
        return points + a

    def exp(self, v: Tensor) -> Tensor:
        """See :meth:`LieGroup.exp` (identity map)."""
        return v.clone()

    def log(self, x: Tensor) -> Tensor:
        """See :meth:`LieGroup.log` (identity map)."""
        return x.clone()

    def adjoint(self, x: Tensor) -> Tensor:
        """See :meth:`LieGroup.adjoint` (``I``)."""
        return self._eye(x)

    def jl(self, v: Tensor) -> Tensor:
        """See :meth:`LieGroup.jl` (``I``)."""
        return self._eye(v)

    def jl_inv(self, v: Tensor) -> Tensor:
        """See :meth:`LieGroup.jl_inv` (``I``)."""
        return self._eye(v)

    def to_matrix(self, x: Tensor) -> Tensor:
        """Homogeneous translation matrices ``[[I, x], [0, 1]]`` of size ``(n+1)×(n+1)``."""
        M = torch.eye(self.n + 1, dtype=x.dtype, device=x.device)
        M = M.expand((*x.shape[:-1], self.n + 1, self.n + 1)).clone()
        M[..., : self.n, self.n] = x
        return M

    def from_matrix(self, M: Tensor) -> Tensor:
        """Translation column of homogeneous matrices. See :meth:`LieGroup.from_matrix`."""
        return M[..., : self.n, self.n].clone()

    def random(
        self,
        batch_shape: Sequence[int] = (),
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> Tensor:
        """Standard normal vectors. See :meth:`LieGroup.random`."""
        return torch.randn((*batch_shape, self.n), generator=generator, dtype=dtype)

    def log_at(self, x: Tensor, x_H: Tensor) -> Tensor:
        """``r − r_H``. See :meth:`LieGroup.log_at`."""
        return x - x_H

    def exp_at(self, v: Tensor, x_H: Tensor) -> Tensor:
        """``r_H + v``. See :meth:`LieGroup.exp_at`."""
        return x_H + v

    def chart_to_body(self, v: Tensor, v_dot: Tensor) -> Tensor:
        """Identity (``ξ = v̇``). See :meth:`LieGroup.chart_to_body`."""
        return v_dot + torch.zeros_like(v)

    def body_to_chart(self, v: Tensor, twist: Tensor) -> Tensor:
        """Identity (``v̇ = ξ``). See :meth:`LieGroup.body_to_chart`."""
        return twist + torch.zeros_like(v)

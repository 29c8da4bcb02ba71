"""Abstract batched matrix Lie group with the chart at a target.

Conventions (Solà et al., *A micro Lie theory*, 2018; Barfoot, *State
Estimation for Robotics*, 2017, ch. 7):

* Elements are stored as flat tensors ``(..., rep_dim)``; tangent vectors as
  ``(..., dim)``. Every method accepts any leading batch shape (broadcasting
  where two arguments meet), float32 or float64, and is differentiable.
* ``exp``/``log`` map between the Lie algebra (in coordinates) and the group.
* Left/right Jacobians of ``exp``: ``exp(v + δ) ≈ exp(J_l(v) δ)·exp(v)
  = exp(v)·exp(J_r(v) δ)``; ``J_r(v) = J_l(−v)``.
* Adjoint: ``x·exp(ξ)·x⁻¹ = exp(Ad_x ξ)``.
* Chart at a target ``x_H`` (DESIGN.md, "The method" 1): by default
  ``v = log(x_H⁻¹ x)`` and ``x = x_H·exp(v)``; velocities are converted between
  chart coordinates ``v̇`` and the *body* twist ``ξ`` with ``ẋ = x·ξ^``. For the
  default chart ``ξ = J_r(v) v̇``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import torch
from torch import Tensor

__all__ = ["LieGroup", "broadcast_shape", "broadcast_tensors", "matvec"]


def broadcast_shape(*shapes: Sequence[int]) -> tuple[int, ...]:
    """Typed wrapper of :func:`torch.broadcast_shapes`."""
    out: torch.Size = torch.broadcast_shapes(*shapes)  # type: ignore[no-untyped-call]
    return tuple(out)


def broadcast_tensors(*tensors: Tensor) -> list[Tensor]:
    """Typed wrapper of :func:`torch.broadcast_tensors`."""
    out: list[Tensor] = list(torch.broadcast_tensors(*tensors))  # type: ignore[no-untyped-call]
    return out


def matvec(M: Tensor, v: Tensor) -> Tensor:
    """Batched matrix–vector product ``M v`` with broadcasting: ``(..., m, n) × (..., n)``."""
    return (M @ v.unsqueeze(-1)).squeeze(-1)


class LieGroup(ABC):
    """A Lie group G of tangent dimension ``dim`` stored in ``rep_dim`` numbers.

    Attributes:
        dim: Tangent (Lie algebra) dimension ``m``.
        rep_dim: Number of storage entries of one element.
        name: Short spec name (``"so3"``, ``"se3"``, ``"r3"``, ``"se3xr1"`` …),
            accepted by :func:`lieskill.lie.group_from_spec`.
    """

    dim: int
    rep_dim: int
    name: str

    # ----------------------------------------------------------------- structure
    @abstractmethod
    def identity(
        self, batch_shape: Sequence[int] = (), dtype: torch.dtype = torch.float64
    ) -> Tensor:
        """Return identity elements of shape ``(*batch_shape, rep_dim)``.

        Args:
            batch_shape: Leading batch shape.
            dtype: Floating dtype of the result.

        Returns:
            The identity element, repeated over the batch.
        """

    @abstractmethod
    def compose(self, a: Tensor, b: Tensor) -> Tensor:
        """Return the group product ``a·b`` (batch shapes broadcast).

        Args:
            a: Left factor ``(..., rep_dim)``.
            b: Right factor ``(..., rep_dim)``.

        Returns:
            ``a·b`` of shape ``(..., rep_dim)``.
        """

    @abstractmethod
    def inverse(self, a: Tensor) -> Tensor:
        """Return the group inverse ``a⁻¹``.

        Args:
            a: Elements ``(..., rep_dim)``.

        Returns:
            ``a⁻¹`` of the same shape.
        """

    @abstractmethod
    def act(self, a: Tensor, points: Tensor) -> Tensor:
        """Apply the group action on points.

        SO3 rotates 3-vectors, SE3 maps ``p ↦ R p + t``, Rⁿ translates
        n-vectors; a product group applies its first factor's action to
        3-D points.

        Args:
            a: Elements ``(..., rep_dim)``.
            points: Points ``(..., d)`` (batch shapes broadcast).

        Returns:
            Transformed points ``(..., d)``.
        """

    @abstractmethod
    def exp(self, v: Tensor) -> Tensor:
        """Return the exponential map of tangent coordinates.

        Args:
            v: Tangent vectors ``(..., dim)``.

        Returns:
            Group elements ``(..., rep_dim)``.
        """

    @abstractmethod
    def log(self, x: Tensor) -> Tensor:
        """Return the logarithm (principal branch, rotation angle in ``[0, π]``).

        Args:
            x: Group elements ``(..., rep_dim)``.

        Returns:
            Tangent vectors ``(..., dim)``.
        """

    @abstractmethod
    def adjoint(self, x: Tensor) -> Tensor:
        """Return the adjoint matrix ``Ad_x`` with ``x·exp(ξ)·x⁻¹ = exp(Ad_x ξ)``.

        Args:
            x: Group elements ``(..., rep_dim)``.

        Returns:
            Matrices ``(..., dim, dim)``.
        """

    @abstractmethod
    def jl(self, v: Tensor) -> Tensor:
        """Return the left Jacobian ``J_l(v)`` of ``exp``: ``exp(v+δ) ≈ exp(J_l δ)·exp(v)``.

        Args:
            v: Tangent vectors ``(..., dim)``.

        Returns:
            Matrices ``(..., dim, dim)``.
        """

    @abstractmethod
    def jl_inv(self, v: Tensor) -> Tensor:
        """Return ``J_l(v)⁻¹`` in closed form.

        Args:
            v: Tangent vectors ``(..., dim)``.

        Returns:
            Matrices ``(..., dim, dim)``.
        """

    def jr(self, v: Tensor) -> Tensor:
        """Return the right Jacobian ``J_r(v) = J_l(−v)``: ``exp(v+δ) ≈ exp(v)·exp(J_r δ)``.

        Args:
            v: Tangent vectors ``(..., dim)``.

        Returns:
            Matrices ``(..., dim, dim)``.
        """
        return self.jl(-v)

    def jr_inv(self, v: Tensor) -> Tensor:
        """Return ``J_r(v)⁻¹ = J_l(−v)⁻¹``.

        Args:
            v: Tangent vectors ``(..., dim)``.

        Returns:
            Matrices ``(..., dim, dim)``.
        """
        return self.jl_inv(-v)

    @abstractmethod
    def to_matrix(self, x: Tensor) -> Tensor:
        """Return the matrix representation of elements.

        Args:
            x: Group elements ``(..., rep_dim)``.

        Returns:
            Square matrices ``(..., k, k)`` (group-specific ``k``).
        """

    @abstractmethod
    def from_matrix(self, M: Tensor) -> Tensor:
        """Return elements from their matrix representation (inverse of :meth:`to_matrix`).

        Args:
            M: Matrices ``(..., k, k)``.

        Returns:
            Group elements ``(..., rep_dim)``.
        """

    @abstractmethod
    def random(
        self,
        batch_shape: Sequence[int] = (),
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> Tensor:
        """Sample elements: Haar-uniform rotations, positions ``~ N(0, I)``.

        Args:
            batch_shape: Leading batch shape.
            generator: Optional torch random generator (for reproducibility).
            dtype: Floating dtype of the result.

        Returns:
            Random elements ``(*batch_shape, rep_dim)``.
        """

    def normalize(self, x: Tensor) -> Tensor:
        """Project storage back onto the group (e.g. renormalise quaternions).

        Args:
            x: Possibly drifted elements ``(..., rep_dim)``.

        Returns:
            Valid elements of the same shape (identity map for Rⁿ).
        """
        return x

    # ------------------------------------------------------------ derived maps
    def between(self, a: Tensor, b: Tensor) -> Tensor:
        """Return the relative element ``a⁻¹·b``.

        Args:
            a: Reference elements.
            b: Other elements.

        Returns:
            ``a⁻¹·b``.
        """
        return self.compose(self.inverse(a), b)

    def distance(self, a: Tensor, b: Tensor) -> Tensor:
        """Return the geodesic-style distance ``‖log(a⁻¹·b)‖₂`` (unweighted).

        Args:
            a: First elements.
            b: Second elements.

        Returns:
            Distances ``(...)``.
        """
        d: Tensor = torch.linalg.vector_norm(self.log(self.between(a, b)), dim=-1)
        return d

    # ------------------------------------------------------------ chart at x_H
    def log_at(self, x: Tensor, x_H: Tensor) -> Tensor:
        """Return chart coordinates of ``x`` at the target ``x_H`` (default ``log(x_H⁻¹ x)``).

        Args:
            x: Group elements ``(..., rep_dim)``.
            x_H: Chart centre (target) ``(..., rep_dim)``; broadcasts.

        Returns:
            Chart coordinates ``(..., dim)``; ``0`` at ``x = x_H``.
        """
        return self.log(self.between(x_H, x))

    def exp_at(self, v: Tensor, x_H: Tensor) -> Tensor:
        """Return the element with chart coordinates ``v`` at ``x_H`` (inverse of :meth:`log_at`).

        Args:
            v: Chart coordinates ``(..., dim)``.
            x_H: Chart centre ``(..., rep_dim)``; broadcasts.

        Returns:
            Group elements ``(..., rep_dim)``.
        """
        return self.compose(x_H, self.exp(v))

    def chart_to_body(self, v: Tensor, v_dot: Tensor) -> Tensor:
        """Convert a chart velocity ``v̇`` at chart point ``v`` into the body twist ``ξ``.

        ``ẋ = x·ξ^`` with ``x = exp_at(v, x_H)`` (independent of ``x_H``). For
        the default chart ``ξ = J_r(v) v̇`` (DESIGN.md "The method" 5).

        Args:
            v: Chart coordinates ``(..., dim)``.
            v_dot: Chart velocity ``(..., dim)``.

        Returns:
            Body twists ``(..., dim)``.
        """
        return matvec(self.jr(v), v_dot)

    def body_to_chart(self, v: Tensor, twist: Tensor) -> Tensor:
        """Convert a body twist ``ξ`` at chart point ``v`` into the chart velocity ``v̇``.

        Inverse of :meth:`chart_to_body`; default ``v̇ = J_r(v)⁻¹ ξ``.

        Args:
            v: Chart coordinates ``(..., dim)``.
            twist: Body twists ``(..., dim)``.

        Returns:
            Chart velocities ``(..., dim)``.
        """
        return matvec(self.jr_inv(v), twist)

    def chart_radius_ok(self, v: Tensor) -> Tensor:
        """Return whether chart points lie in the first cover (rotation angle ``< π``).

        Args:
            v: Chart coordinates ``(..., dim)``.

        Returns:
            Boolean tensor ``(...)``; all ``True`` for groups without rotation.
        """
        return torch.ones(v.shape[:-1], dtype=torch.bool, device=v.device)

    def in_first_cover(self, v: Tensor) -> Tensor:
        """Alias of :meth:`chart_radius_ok`.

        Args:
            v: Chart coordinates ``(..., dim)``.

        Returns:
            Boolean tensor ``(...)``.
        """
        return self.chart_radius_ok(v)

    # ------------------------------------------------------------ statistics
    def karcher_mean(
        self,
        x: Tensor,
        weights: Tensor | None = None,
        iters: int = 50,
        tol: float = 1e-12,
    ) -> Tensor:
        """Return the (weighted) Karcher / Fréchet mean of samples along dim ``-2``.

        Fixed-point iteration ``x̄ ← x̄·exp(Σᵢ wᵢ log(x̄⁻¹ xᵢ))`` from the first
        sample (Pennec 2006), stopped when every batch's update norm is below
        ``tol`` or after ``iters`` iterations.

        Args:
            x: Samples ``(..., N, rep_dim)``.
            weights: Optional non-negative weights ``(..., N)`` (normalised here).
            iters: Maximum number of iterations.
            tol: Stopping threshold on the update norm.

        Returns:
            Means ``(..., rep_dim)``.

        Raises:
            ValueError: If ``x`` has no sample axis or no samples.
        """
        if x.dim() < 2 or x.shape[-2] == 0:
            raise ValueError(
                f"karcher_mean needs samples of shape (..., N, {self.rep_dim}) with N ≥ 1, "
                f"got {tuple(x.shape)}"
            )
        n = x.shape[-2]
        if weights is None:
            w = torch.full(x.shape[:-1], 1.0 / n, dtype=x.dtype, device=x.device)
        else:
            w = weights.to(x.dtype)
            w = w / w.sum(-1, keepdim=True)
        mean = x[..., 0, :]
        for _ in range(iters):
            d = self.log(self.between(mean.unsqueeze(-2), x))
            step = (w.unsqueeze(-1) * d).sum(-2)
            mean = self.normalize(self.compose(mean, self.exp(step)))
            if bool((torch.linalg.vector_norm(step, dim=-1) <= tol).all()):
                break
        return mean

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dim={self.dim}, rep_dim={self.rep_dim})"

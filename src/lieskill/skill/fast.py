"""A lean inference evaluator of a trained :class:`StableVectorField` (the runtime's hot path).

:class:`CompiledField` computes exactly what ``StableVectorField.forward`` computes —
K Euler steps of α ⊙ (ψ − anchor) with the Jacobian propagated in forward mode
(thesis eq. 3.14, 4.5), then ``J⁻¹ g(f(û))`` (eq. 3.9) — with the effective weights
extracted once, the value and tangent rows of every state in one GEMM per layer,
and activations, bounds and updates applied in place. A test checks it against
the module to 1e-6. The certificate is unchanged: the weights are the module's
spectrally normalised ones.

Velocity queries go through the fused C kernel of :mod:`lieskill.skill.native`
when a C compiler is available (``backend="auto"``): one state in a single call
(the control loop's query), batches in chunks of 32 states per matrix product.
Without it single states use a ``torch.jit`` trace of the torch computation.
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Callable

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from lieskill.skill.field import StableVectorField
from lieskill.skill.native import NativeField, kernel

__all__ = ["CompiledField"]


def _as_slice(idx: Tensor) -> slice | Tensor:
    """A contiguous index set as a slice (views are cheaper than gathers)."""
    lo, hi = int(idx[0]), int(idx[-1]) + 1
    return slice(lo, hi) if hi - lo == idx.numel() else idx


class CompiledField:
    """Fast ``velocity(ŷ) -> ẏ̂`` for a fixed model (no autograd).

    Args:
        model: the trained field (its parameters are read once; re-create the
            compiled field after changing them).
        dtype: evaluation dtype (float32 for control loops).
        trace_single: trace the single-state query with ``torch.jit.trace`` on first
            use when the native kernel is not used (about half the per-operation
            overhead of eager mode; the traced graph computes the same operations).
        backend: velocity evaluator: ``"auto"`` (the native kernel when it
            builds, else torch), ``"native"`` (required: raises if unavailable) or
            ``"torch"``. :meth:`latent_and_jacobian` is always torch.
    """

    def __init__(
        self,
        model: StableVectorField,
        dtype: torch.dtype = torch.float32,
        trace_single: bool = True,
        backend: str = "auto",
    ) -> None:
        if backend not in ("auto", "native", "torch"):
            raise ValueError(f"backend must be 'auto', 'native' or 'torch', got {backend!r}")
        flow = model.flow
        self.model = model
        self.dtype = dtype
        with torch.no_grad():
            layers = flow.psi.layer_weights()
            self.wt = [w.detach().to(dtype).t().contiguous() for w, _ in layers]
            self.b = [b.detach().to(dtype).clone() for _, b in layers]
            cols = flow.psi._bounded_cols()
            self.bound: tuple[slice | Tensor, Tensor] | None = None
            if cols is not None:
                self.bound = (_as_slice(cols[0]), cols[1].detach().to(dtype))
            self.origin = None
            if flow._needs_origin():
                self.origin = flow.psi(
                    torch.zeros(1, model.dim, dtype=dtype),
                    [(w.t(), b) for w, b in zip(self.wt, self.b, strict=True)],
                )[0]
        self.relu = flow.psi.activation == "relu"
        self.act = flow.psi.activation
        self.constraint = flow.constraint
        self.blocks = list(model.layout.blocks)
        self.pinned = [b for b in self.blocks if self.constraint.pinned(b)]
        self.m = model.dim
        self.h = flow.h
        self.steps = flow.steps
        self.scale = model.scale.detach().to(dtype)
        self.inv_scale = 1.0 / self.scale
        self.primitive = copy.deepcopy(model.primitive).requires_grad_(False).to(dtype)
        self.trace_single = trace_single
        self._traced: Callable[[Tensor], Tensor] | None = None
        self._native: NativeField | None = None
        if backend != "torch":
            k = kernel(dtype)
            if k is None and backend == "native":
                raise RuntimeError(
                    "the native kernel is unavailable (no C compiler, or LIESKILL_NATIVE=0); "
                    "use backend='auto' or 'torch'"
                )
            if k is not None:
                try:
                    self._native = NativeField(self, k)
                except ValueError as err:  # a configuration beyond the kernel's limits
                    if backend == "native":
                        raise
                    warnings.warn(f"native kernel not used: {err}; using torch", RuntimeWarning, stacklevel=2)

    @property
    def backend(self) -> str:
        """The velocity evaluator in use: ``native (torch-blas|loops)`` or ``torch``."""
        if self._native is not None:
            return f"native ({self._native.kernel.blas})"
        return "torch"

    def velocity1(self, y: NDArray[np.float64] | list[float]) -> NDArray[np.float64]:
        """Chart velocity (m,) float64 at one chart point (m,): the control loop's query (eq. 3.9)."""
        if self._native is not None:
            return self._native(y)
        t = torch.as_tensor(np.asarray(y, dtype=np.float64), dtype=self.dtype)[None]
        out: NDArray[np.float64] = self(t)[0].to(torch.float64).numpy()
        return out

    def _alpha(self, b: object, yb: Tensor) -> tuple[Tensor, Tensor]:
        from lieskill.skill.layout import Block

        assert isinstance(b, Block)
        if b.kind == "rot" and not self.constraint.pinned(b):  # lieflows π factor, inline
            a = (1.0 - (yb * yb).sum(-1) * (1.0 / math.pi**2)).clamp_(min=0.0)
            g = torch.where((a > 0)[:, None], yb * (-2.0 / math.pi**2), 0.0)  # no inf * 0
            return a, g
        return self.constraint.factor(b, yb)

    def latent_and_jacobian(self, u: Tensor) -> tuple[Tensor, Tensor]:
        """(z, J) of the flow at normalised points u (N, m); J[n, i, j] = ∂z_i/∂u_j."""
        n, m = u.shape
        c = m + 1
        P = 1 + len(self.pinned)
        X = torch.empty(n, c, m, dtype=self.dtype)
        X[:, 0] = u
        X[:, 1:] = torch.eye(m, dtype=self.dtype)
        last = len(self.wt) - 1
        for _ in range(self.steps):
            if P > 1:
                Xa = X.unsqueeze(1).repeat(1, P, 1, 1)
                for k, b in enumerate(self.pinned, start=1):
                    Xa[:, k, :, b.slice] = 0
                H = Xa.reshape(n * P * c, m)
            else:
                H = X.reshape(n * c, m)
            for i, wt in enumerate(self.wt):
                H = torch.mm(H, wt)
                H3 = H.view(-1, c, wt.shape[1])
                H3[:, 0] += self.b[i]
                if i < last:
                    if self.relu:
                        H3.mul_(H3[:, :1] > 0)
                    else:
                        from lieskill.skill.networks import ACTIVATIONS

                        act, dact = ACTIVATIONS[self.act]
                        val = H3[:, :1].clone()
                        a = act(val)
                        H3[:, 1:] *= dact(val, a)
                        H3[:, :1] = a
            O = H.view(n, P, c, m)
            if self.bound is not None:
                idx, B = self.bound
                t = torch.tanh(O[:, :, :1, idx] / B)
                O[:, :, 1:, idx] *= 1 - t * t
                O[:, :, :1, idx] = B * t
            D = O[:, 0]
            for k, b in enumerate(self.pinned, start=1):
                D[:, :, b.slice] -= O[:, k, :, b.slice]
            if self.origin is not None:
                D[:, 0] -= self.origin
            for b in self.blocks:
                if self.constraint.is_identity(b):
                    continue
                a, g = self._alpha(b, X[:, 0, b.slice])
                Db = D[:, :, b.slice]
                da = torch.bmm(X[:, 1:, b.slice], g[:, :, None])
                Db[:, 1:] *= a[:, None, None]
                Db[:, 1:] += da * Db[:, :1]
                Db[:, 0] *= a[:, None]
            X.add_(D, alpha=self.h)
        return X[:, 0], X[:, 1:].transpose(1, 2)

    def __call__(self, y: Tensor) -> Tensor:
        """Chart velocities ẏ̂ (N, m) at chart points ŷ (N, m) (eq. 3.9)."""
        with torch.no_grad():
            y = y.to(self.dtype)
            if self._native is not None and y.shape[0] > 0:
                if y.shape[0] == 1:
                    return torch.from_numpy(self._native(y[0].to(torch.float64).numpy())).to(self.dtype)[None]
                return torch.from_numpy(self._native.batch(y.contiguous().numpy()))
            if self.trace_single and y.shape[0] == 1:
                if self._traced is None:
                    with warnings.catch_warnings():  # deprecated, but the leanest CPU path here
                        warnings.simplefilter("ignore", DeprecationWarning)
                        self._traced = torch.jit.trace(  # type: ignore[no-untyped-call]
                            self._velocity, (y,), check_trace=False
                        )
                out: Tensor = self._traced(y)
                return out
            return self._velocity(y)

    def _velocity(self, y: Tensor) -> Tensor:
        with torch.no_grad():
            z, J = self.latent_and_jacobian(y * self.inv_scale)
            zdot = self.primitive(z)
            udot: Tensor = torch.linalg.solve(J, zdot[..., None])[..., 0]
            return udot * self.scale

"""Neural networks of the model: a Lipschitz-certified MLP for ψ_θ and small MLPs for β/ω/γ.

:class:`LipschitzMLP` is the vector field ψ_θ of the flow (thesis eq. 3.14). Its
Lipschitz constant is bounded by construction, for every value of its
parameters: each weight matrix is divided by its exact spectral norm and
multiplied by a gain, the gains' product is at most the budget ``L`` (its
share σ(c) ∈ (0, 1) and its distribution over the layers are learnable), and every activation is
1-Lipschitz, so ``Lip(ψ) ≤ ∏ ‖W_i‖₂ = L``. Components can be output-bounded by
``B·tanh(·/B)`` (also 1-Lipschitz).

It evaluates values and forward-mode tangents in the same matrix products:
rows ``[value; tangent₁; …; tangent_c]`` of every sample go through each layer as
one GEMM, so each weight matrix is read once per call.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from lieskill.errors import ModelError

__all__ = ["ACTIVATIONS", "MLP", "LipschitzMLP"]

# name -> (activation, derivative given pre-activation and activation value); all 1-Lipschitz
_ActPair = tuple[Callable[[Tensor], Tensor], Callable[[Tensor, Tensor], Tensor]]
ACTIVATIONS: dict[str, _ActPair] = {
    "relu": (torch.relu, lambda z, a: (z > 0).to(z.dtype)),
    "tanh": (torch.tanh, lambda z, a: 1 - a * a),
    "elu": (nn.functional.elu, lambda z, a: torch.where(z > 0, torch.ones_like(z), a + 1)),
    "softplus": (nn.functional.softplus, lambda z, a: torch.sigmoid(z)),
}


def _check_activation(name: str) -> None:
    if name not in ACTIVATIONS:
        raise ModelError(f"unknown activation {name!r}; choose one of {sorted(ACTIVATIONS)}")


class LipschitzMLP(nn.Module):
    """An MLP ``R^d → R^o`` with ``Lip ≤ lipschitz`` for all parameter values.

    Args:
        dim_in: input dimension d.
        dim_out: output dimension o.
        hidden: widths of the hidden layers.
        activation: a 1-Lipschitz activation name (``relu``, ``tanh``, ``elu``, ``softplus``).
        lipschitz: the certified bound L on the Lipschitz constant (2-norm).
        out_bound: per-output bound B (``inf`` = unbounded); bounded outputs are
            ``B·tanh(o/B)``, so ``|ψ_i| < B``.
    """

    out_bound: Tensor
    _zero_out_bias: Tensor

    def __init__(
        self,
        dim_in: int,
        dim_out: int,
        hidden: Sequence[int],
        activation: str,
        lipschitz: float,
        out_bound: Tensor | None = None,
    ) -> None:
        super().__init__()
        _check_activation(activation)
        if lipschitz <= 0 or not math.isfinite(lipschitz):
            raise ModelError(f"Lipschitz budget must be a positive number, got {lipschitz}")
        dims = [dim_in, *hidden, dim_out]
        self.activation = activation
        self.lipschitz = float(lipschitz)
        self.weights_raw = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i, (a, b) in enumerate(itertools.pairwise(dims)):
            lin = nn.Linear(a, b)
            self.weights_raw.append(nn.Parameter(lin.weight.detach().clone()))
            if i < len(dims) - 2:
                self.biases.append(nn.Parameter(lin.bias.detach().clone()))
        bound = torch.full((dim_out,), math.inf) if out_bound is None else out_bound.clone()
        # the flow subtracts anchors, so an output bias only matters inside a bounding tanh
        if bool(torch.isfinite(bound).any()):
            self.biases.append(nn.Parameter(torch.zeros(dim_out)))
        else:
            self.register_buffer("_zero_out_bias", torch.zeros(dim_out))
        self.gain_logits = nn.Parameter(torch.zeros(len(dims) - 1))
        # overall gain sigmoid(c) ∈ (0, 1) of the budget; starts at half of it
        self.gain_scale_logit = nn.Parameter(torch.zeros(()))
        self.register_buffer("out_bound", bound.to(torch.get_default_dtype()))
        self._cache_key: tuple[object, ...] | None = None
        self._cache: list[tuple[Tensor, Tensor]] = []

    # ---- normalised weights ----------------------------------------------------------
    def layer_weights(self) -> list[tuple[Tensor, Tensor]]:
        """The effective ``(W_i, b_i)``: ``W_i = g_i V_i/‖V_i‖₂`` with ``∏ g_i = σ(c)·L ≤ L``.

        Cached while no gradient is being recorded and the parameters are unchanged
        (the runtime's hot path); recomputed with exact spectral norms otherwise.
        """
        params = list(self.parameters())
        recording = torch.is_grad_enabled() and any(p.requires_grad for p in params)
        if recording:
            return self._compute_weights()
        key = self.weights_key()
        if key != self._cache_key:
            self._cache = self._compute_weights()
            self._cache_key = key
        return self._cache

    def weights_key(self) -> tuple[object, ...]:
        """Identity of the current parameter values (changes on any update or load)."""
        return tuple((p.data_ptr(), p._version, p.dtype) for p in self.parameters())

    def _compute_weights(self) -> list[tuple[Tensor, Tensor]]:
        n = len(self.weights_raw)
        logits = self.gain_logits - self.gain_logits.mean()
        log_total = math.log(self.lipschitz) + nn.functional.logsigmoid(self.gain_scale_logit)
        log_gains = log_total / n + logits
        out = []
        biases = list(self.biases)
        if len(biases) < n:
            biases.append(self._zero_out_bias)
        for v, b, lg in zip(self.weights_raw, biases, log_gains, strict=True):
            sigma = torch.linalg.matrix_norm(v, ord=2)
            # tiny relative margin for the float error of the SVD
            out.append((v * (torch.exp(lg) / (sigma * (1 + 1e-6) + 1e-12)), b))
        return out

    def certified_lipschitz(self) -> float:
        """Recompute ``∏ ‖W_i‖₂`` of the effective weights (≤ L by construction)."""
        with torch.no_grad():
            prod = 1.0
            for w, _ in self._compute_weights():
                prod *= float(torch.linalg.matrix_norm(w.double(), ord=2))
        return prod

    # ---- evaluation -------------------------------------------------------------------
    def forward(self, x: Tensor, layers: list[tuple[Tensor, Tensor]] | None = None) -> Tensor:
        """Values ψ(x) for ``x`` of shape (N, d); ``layers`` reuses :meth:`layer_weights`."""
        act, _ = ACTIVATIONS[self.activation]
        layers = self.layer_weights() if layers is None else layers
        h = x
        for i, (w, b) in enumerate(layers):
            h = torch.addmm(b, h, w.t())
            if i < len(layers) - 1:
                h = act(h)
        return self._bound(h)

    def forward_tangent(self, x: Tensor, layers: list[tuple[Tensor, Tensor]] | None = None) -> Tensor:
        """Values and forward-mode tangents together.

        Args:
            x: (N, c+1, d): row 0 is the input point, rows 1..c tangent vectors.
            layers: the effective weights from :meth:`layer_weights` (computed once per
                flow evaluation, not once per Euler step, while training).

        Returns:
            (N, c+1, o): row 0 is ψ(x), rows 1..c are ``Dψ(x)·tangent``.
        """
        act, dact = ACTIVATIONS[self.activation]
        layers = self.layer_weights() if layers is None else layers
        n, r, _ = x.shape
        inplace = not torch.is_grad_enabled()  # no autograd: update the GEMM output in place
        h = x
        for i, (w, b) in enumerate(layers):
            h = (h.reshape(n * r, -1) @ w.t()).reshape(n, r, -1)
            val = h[:, :1] + b
            last = i == len(layers) - 1
            if inplace:
                if not last:
                    a = act(val)
                    h[:, 1:] *= dact(val, a)
                    h[:, :1] = a
                else:
                    h[:, :1] = val
            elif not last:
                a = act(val)
                h = torch.cat([a, h[:, 1:] * dact(val, a)], dim=1)
            else:
                h = torch.cat([val, h[:, 1:]], dim=1)
        return self._bound_tangent(h)

    def _bounded_cols(self) -> tuple[Tensor, Tensor] | None:
        """Indices and bounds of the output-bounded components (None if all are free)."""
        finite = torch.isfinite(self.out_bound)
        if not bool(finite.any()):
            return None
        idx = torch.nonzero(finite).flatten()
        return idx, self.out_bound[idx]

    def _bound(self, o: Tensor) -> Tensor:
        cols = self._bounded_cols()
        if cols is None:
            return o
        idx, B = cols
        B = B.to(o.dtype)
        o = o.clone() if torch.is_grad_enabled() else o
        o[:, idx] = B * torch.tanh(o[:, idx] / B)
        return o

    def _bound_tangent(self, h: Tensor) -> Tensor:
        cols = self._bounded_cols()
        if cols is None:
            return h
        idx, B = cols
        B = B.to(h.dtype)
        t = torch.tanh(h[:, :1, idx] / B)
        if torch.is_grad_enabled():
            h = h.clone()
        h[:, 1:, idx] = h[:, 1:, idx] * (1 - t * t)
        h[:, :1, idx] = B * t
        return h


class MLP(nn.Module):
    """A plain MLP for the primitive's speed networks β, ω, γ (thesis eq. 4.7, 4.9).

    Its output is squashed to ``[-bound, bound]`` by ``bound·tanh(·/bound)`` so that the
    exponentiated speeds stay within ``e^{±bound}`` (finite step sizes stay stable).
    The last layer starts small: an untrained primitive has nearly unit speeds.
    """

    def __init__(
        self, dim_in: int, dim_out: int, hidden: Sequence[int], activation: str, bound: float = 3.0
    ) -> None:
        super().__init__()
        _check_activation(activation)
        dims = [dim_in, *hidden, dim_out]
        self.linears = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(dims))
        with torch.no_grad():  # small (not zero: every layer must get a gradient) last layer
            last = self.linears[-1]
            assert isinstance(last, nn.Linear)
            last.weight.mul_(1e-2)
            last.bias.zero_()
        self.activation = activation
        self.bound = float(bound)

    def layers(self) -> list[nn.Linear]:
        """The affine layers, input first."""
        out = []
        for lin in self.linears:
            assert isinstance(lin, nn.Linear)
            out.append(lin)
        return out

    def packed(self, activation_codes: Mapping[str, int]) -> tuple[list[int], list[NDArray[np.float64]]]:
        """The network in the flat form the native kernel reads (:func:`lieskill.skill.native.pack`).

        Args:
            activation_codes: the kernel's code of each activation name.

        Returns:
            The configuration ints ``[layers L, dims (L+1)…, activation code]`` and the
            float64 arrays ``[bound], W₁, b₁, …, W_L, b_L`` (each ``W`` row-major, out × in).

        Raises:
            ValueError: the kernel has no code for this network's activation.
        """
        if self.activation not in activation_codes:
            raise ValueError(f"the native kernel has no activation {self.activation!r}")
        layers = self.layers()
        dims = [int(layers[0].in_features), *[int(lin.out_features) for lin in layers]]
        cfg = [len(layers), *dims, activation_codes[self.activation]]
        arrays: list[NDArray[np.float64]] = [np.array([self.bound])]
        for lin in layers:
            arrays.append(lin.weight.detach().double().numpy().ravel())
            arrays.append(lin.bias.detach().double().numpy().ravel())
        return cfg, arrays

    def forward(self, x: Tensor) -> Tensor:
        """Bounded outputs (N, dim_out) for inputs (N, dim_in)."""
        act, _ = ACTIVATIONS[self.activation]
        h = x
        for i, lin in enumerate(self.linears):
            h = lin(h)
            if i < len(self.linears) - 1:
                h = act(h)
        return self.bound * torch.tanh(h / self.bound)

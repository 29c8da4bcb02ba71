"""The stable vector field svf(ŷ) = J_f(û)⁻¹ g(f_θ(û)) in chart coordinates (thesis eq. 3.9).

A :class:`StableVectorField` holds the normalisation (û = ŷ / scale, blockwise:
positions by the position length scale, rotations unscaled, gripper dims by
their own scale), the flow f_θ and the latent primitive g. For point primitives
``V(ŷ) = ‖f_θ(û)‖²`` is a Lyapunov function: ``dV/dt = 2 f·J ẏ = 2 f·g(f) < 0`` for
f ≠ 0, whatever θ is; for the limit cycle the latent cycle's basin maps to the
task space the same way. Everything a model is made of is in its
:class:`FieldSpec` (plain data) plus its ``state_dict`` (tensors only), so it can
be saved without pickle.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import Tensor, nn

from lieskill.errors import ModelError
from lieskill.skill.constraints import make_constraint
from lieskill.skill.flow import EulerFlow
from lieskill.skill.layout import ChartLayout
from lieskill.skill.primitives import (
    CyclePlane,
    LimitCyclePrimitive,
    LinearPrimitive,
    Primitive,
    TanhPrimitive,
)
from lieskill.skill.ramp import StartRamp

__all__ = ["LEGACY_KEYS", "FieldSpec", "StableVectorField"]

PRIMITIVES = ("linear", "tanh", "limit_cycle")


LEGACY_KEYS: dict[str, Any] = {"rate": 1.0, "speed_bound": 3.0, "start_ramp": 0.0, "rotation": False}
"""Keys that field specs written by earlier versions lack, with the value those versions used.

``rate`` (the primitive's time unit) and ``speed_bound`` came with the data-derived time
scale, ``start_ramp`` with the start ramp, ``rotation`` with the tanh primitive's latent
turn; ``start_ramp`` and ``rotation`` are also left out of new files when they are 0 /
false (:meth:`FieldSpec.to_dict`). These are a file-format map, not model defaults:
the one set of defaults is the configuration's (:class:`~lieskill.schemas.skill.ModelConfig`,
turned into a spec by :func:`lieskill.stages.train.spec.field_spec`)."""


@dataclass
class FieldSpec:
    """Everything needed to rebuild a :class:`StableVectorField` (JSON-serialisable).

    A spec has no defaults of its own: every model choice comes from the one model
    description, the configuration's ``model`` section, through
    :func:`lieskill.stages.train.spec.field_spec`; it is saved and loaded by
    :meth:`to_dict` / :meth:`from_dict` (``field_spec.json``, the artifact manifest's
    ``network.field_spec``).

    Attributes:
        layout: chart blocks as ``[[kind, size], ...]``.
        scale: per chart dim, the unit of the normalised coordinates (û = ŷ/scale).
        constraint: ``{"kind": "poly"|"lieflows", "delta": int, "box": None|{...}}``.
        hidden: ψ's hidden widths; ``activation``: ψ's activation.
        steps: Euler steps K; ``kappa``: per-step contraction h·Lip(v) bound.
        lipschitz_share: share of the step budget for Lip(ψ) when outputs are bounded.
        primitive: ``linear``, ``tanh`` or ``limit_cycle``.
        prim_hidden / prim_activation: β (and γ) net; ``omega_hidden``: ω net (cycles).
        eps: β's floor for the tanh primitive.
        plane: the cycle plane (limit cycles only), :meth:`CyclePlane.to_dict` form.
        rate: the primitive's time unit (1/s), see :class:`~lieskill.skill.primitives.Primitive`.
        speed_bound: the primitive's speed networks' output bound (speeds within rate·e^{±bound}).
        start_ramp: τ (s) of the start ramp every execution applies (0: none), see
            :class:`~lieskill.skill.ramp.StartRamp`; fitted by training, not part of the field.
        rotation: the tanh primitive's skew-symmetric latent turn
            (:class:`~lieskill.skill.primitives.TanhPrimitive`).
    """

    layout: list[list[Any]]
    scale: list[float]
    constraint: dict[str, Any]
    hidden: list[int]
    activation: str
    steps: int
    kappa: float
    lipschitz_share: float
    primitive: str
    prim_hidden: list[int]
    prim_activation: str
    omega_hidden: list[int]
    eps: float
    plane: dict[str, Any] | None
    rate: float
    speed_bound: float
    start_ramp: float
    rotation: bool

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (for manifests and config files).

        ``start_ramp`` is left out when it is 0 (no ramp) and ``rotation`` when it is false,
        so that an artifact without them loads in a runtime that predates them.
        """
        d = asdict(self)
        for key in ("start_ramp", "rotation"):
            if not d[key]:
                del d[key]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FieldSpec:
        """Inverse of :meth:`to_dict`; keys of :data:`LEGACY_KEYS` a file lacks take their old value.

        Raises:
            ModelError: on an unknown key, or a missing one that every version wrote.
        """
        known = set(cls.__dataclass_fields__)
        extra = set(d) - known
        if extra:
            raise ModelError(f"unknown field spec keys {sorted(extra)}; known: {sorted(known)}")
        full = {**LEGACY_KEYS, **d}
        missing = known - set(full)
        if missing:
            raise ModelError(f"field spec is missing keys {sorted(missing)}; re-train or re-package")
        return cls(**full)


class StableVectorField(nn.Module):
    """svf on chart coordinates: ``forward(ŷ) -> ẏ̂`` for any leading batch shape."""

    scale: Tensor

    def __init__(self, spec: FieldSpec) -> None:
        super().__init__()
        self.spec = spec
        self.layout = ChartLayout.from_kinds([(str(k), int(n)) for k, n in spec.layout])  # type: ignore[misc]
        m = self.layout.dim
        if len(spec.scale) != m or min(spec.scale) <= 0:
            raise ModelError(f"scale needs {m} positive entries, got {spec.scale}")
        self.register_buffer("scale", torch.tensor(spec.scale, dtype=torch.get_default_dtype()))
        self.flow = EulerFlow(
            self.layout,
            make_constraint(spec.constraint),
            hidden=spec.hidden,
            activation=spec.activation,
            steps=spec.steps,
            kappa=spec.kappa,
            lipschitz_share=spec.lipschitz_share,
        )
        self.primitive = self._make_primitive(spec)
        self.ramp = StartRamp(float(spec.start_ramp))  # how executions start; not part of forward

    def _make_primitive(self, spec: FieldSpec) -> Primitive:
        m = self.layout.dim
        if spec.primitive == "linear":
            return LinearPrimitive(spec.rate)
        if spec.primitive == "tanh":
            return TanhPrimitive(
                m,
                spec.prim_hidden,
                spec.prim_activation,
                spec.eps,
                spec.rate,
                spec.speed_bound,
                rotation=bool(spec.rotation),
                blocks=[b.size for b in self.layout.blocks],
            )
        if spec.primitive == "limit_cycle":
            if spec.plane is None:
                raise ModelError(
                    "the limit_cycle primitive needs a cycle plane (fit it with fit_cycle_plane)"
                )
            return LimitCyclePrimitive(
                self.layout,
                CyclePlane.from_dict(spec.plane),
                spec.prim_hidden,
                spec.omega_hidden,
                spec.prim_activation,
                spec.rate,
                spec.speed_bound,
            )
        raise ModelError(f"unknown primitive {spec.primitive!r}; choose one of {list(PRIMITIVES)}")

    @property
    def dim(self) -> int:
        """Chart dimension m."""
        return self.layout.dim

    def normalise(self, y: Tensor) -> Tensor:
        """û = ŷ / scale."""
        return y / self.scale.to(y.dtype)

    def _flat(self, y: Tensor) -> tuple[Tensor, tuple[int, ...]]:
        if y.shape[-1] != self.dim:
            raise ModelError(f"chart vectors must have {self.dim} entries, got shape {tuple(y.shape)}")
        return y.reshape(-1, self.dim), tuple(y.shape[:-1])

    def forward(self, y: Tensor) -> Tensor:
        """Chart velocity ``ẏ̂ = scale ⊙ J̃(û)⁻¹ g(f̃(û))`` (eq. 3.9)."""
        flat, batch = self._flat(y)
        u = self.normalise(flat)
        z, J = self.flow.forward_with_jacobian(u)
        zdot: Tensor = self.primitive(z)
        udot: Tensor = torch.linalg.solve(J, zdot[..., None])[..., 0]
        return (udot * self.scale.to(y.dtype)).reshape(*batch, self.dim)

    def latent(self, y: Tensor) -> Tensor:
        """The normalised latent point z = f̃(û) of chart points ŷ."""
        flat, batch = self._flat(y)
        z: Tensor = self.flow(self.normalise(flat))
        return z.reshape(*batch, self.dim)

    def chart_from_latent(self, z: Tensor) -> Tensor:
        """ŷ = scale ⊙ f̃⁻¹(z) (fixed-point inverse)."""
        flat, batch = self._flat(z)
        return (self.flow.inverse(flat) * self.scale.to(z.dtype)).reshape(*batch, self.dim)

    def flow_jacobian(self, y: Tensor) -> Tensor:
        """Jacobian of the chart-level map ŷ ↦ scale ⊙ f̃(ŷ/scale): diag(s)·J̃·diag(1/s)."""
        flat, batch = self._flat(y)
        _, J = self.flow.forward_with_jacobian(self.normalise(flat))
        s = self.scale.to(y.dtype)
        return (s[:, None] * J / s[None, :]).reshape(*batch, self.dim, self.dim)

    def log_abs_det_jacobian(self, y: Tensor) -> Tensor:
        """Log |det J_f| (the normalisation cancels)."""
        flat, batch = self._flat(y)
        return self.flow.log_abs_det_jacobian(self.normalise(flat)).reshape(batch)

    def lyapunov(self, y: Tensor) -> Tensor:
        """The Lyapunov value V = ‖f̃(û)‖² (point primitives) or the latent orbital distance (limit cycles)."""
        z = self.latent(y)
        flat = z.reshape(-1, self.dim)
        if isinstance(self.primitive, LimitCyclePrimitive):
            return self.primitive.orbital_distance(flat).reshape(z.shape[:-1])
        return (z * z).sum(-1)

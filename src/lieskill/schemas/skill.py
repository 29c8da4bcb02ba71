"""Configuration of one skill's model and its training (pydantic, strict keys).

These models are embedded in the workspace configuration (``lieskill.yaml``)
and recorded in trained artifacts. Defaults follow the thesis (§5.2–5.3) where
it states them, scaled down where noted so the embedded examples train on a
2-core CPU.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "BoxConfig",
    "ConstraintConfig",
    "FlowConfig",
    "ModelConfig",
    "PlaneConfig",
    "PrimitiveConfig",
    "TrainConfig",
]

Activation = Literal["relu", "tanh", "elu", "softplus"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class BoxConfig(_Strict):
    """Workspace box in the target frame (metres): α vanishes on its faces."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    half_width: tuple[float, float, float] = Field(description="half extents along x, y, z (m), > 0")


class ConstraintConfig(_Strict):
    """Flow constraint α (thesis eq. 3.17, 4.4).

    ``lieflows`` (default) pins the target through ψ's anchor at the origin and
    constrains only the first cover's edge: one ψ evaluation per Euler step and
    about 4× the Lipschitz budget of ``poly``. ``poly`` (thesis eq. 4.4–4.5) also
    pins every block separately at the target (positions stay put at the target
    position whatever the rotation), at 1 + #blocks ψ evaluations per step.
    """

    kind: Literal["poly", "lieflows"] = "lieflows"
    delta: int = Field(5, ge=1, description="steepness δ of the poly constraint")
    box: BoxConfig | None = None


class FlowConfig(_Strict):
    """The diffeomorphism f_θ (thesis eq. 3.14): K Euler steps of α ⊙ ψ_θ."""

    hidden: list[int] = Field(default_factory=lambda: [256, 256], description="ψ widths (thesis 512, 512)")
    activation: Activation = "relu"
    steps: int = Field(5, ge=1, le=50, description="Euler steps K")
    kappa: float = Field(0.95, gt=0.0, lt=1.0, description="per-step contraction bound h·Lip < 1")


class PlaneConfig(_Strict):
    """A given cycle plane (overrides the fit): axes rows in the target frame."""

    major_axis: tuple[float, float, float]
    minor_axis: tuple[float, float, float]
    radii: tuple[float, float] = Field(description="semi-axes (m)")
    direction: Literal[1, -1] = 1


class PrimitiveConfig(_Strict):
    """The latent primitive g (DESIGN §4)."""

    kind: Literal["linear", "tanh", "limit_cycle"] = "tanh"
    hidden: list[int] = Field(default_factory=lambda: [100, 100], description="β (and γ) net widths")
    omega_hidden: list[int] = Field(default_factory=lambda: [200, 200], description="ω net widths")
    activation: Activation = "relu"
    eps: float = Field(0.05, gt=0.0, description="floor ε of β")
    plane: Literal["fit"] | PlaneConfig = "fit"
    plane_fit_tail: float = Field(
        0.5,
        gt=0.0,
        le=1.0,
        description="share of each demo, from its end, whose samples fit the cycle plane (on the cycle)",
    )


class ModelConfig(_Strict):
    """Group, chart, normalisation and the three parts of the model."""

    group: Literal["se3", "se3xr", "so3", "r2", "r3"] = "se3"
    chart: Literal["decoupled", "se3"] = "decoupled"
    length_scale: float | Literal["auto"] = Field(
        "auto", description="position unit of the normalised chart (m); auto: from the demos"
    )
    gripper_scale: float | Literal["auto"] = "auto"
    constraint: ConstraintConfig = ConstraintConfig()
    flow: FlowConfig = FlowConfig()
    primitive: PrimitiveConfig = PrimitiveConfig()


class TrainConfig(_Strict):
    """Training (thesis Algorithm 1): Adamax on ‖ẋ − svf(x)‖², best-on-validation checkpoint."""

    epochs: int = Field(200, ge=1)
    batch_size: int = Field(512, ge=1)
    lr: float = Field(1e-4, gt=0.0, description="Adamax learning rate (thesis 1e-4)")
    lr_schedule: Literal["constant", "cosine"] = Field(
        "constant",
        description=(
            "constant: lr throughout; cosine: per epoch from lr down to lr·lr_final_factor along "
            "half a cosine over the run's horizon (epochs, or max_seconds of wall time when that "
            "comes first)"
        ),
    )
    lr_final_factor: float = Field(
        0.01, gt=0.0, le=1.0, description="cosine schedule: final learning rate as a share of lr"
    )
    weight_decay: float = Field(1e-5, ge=0.0)
    val_fraction: float = Field(1 / 3, ge=0.0, lt=1.0, description="share of demos for validation")
    patience: int = Field(50, ge=1, description="epochs without validation improvement before stopping")
    seed: int = 0
    checkpoint_every: int = Field(5, ge=1, description="epochs between resumable checkpoints")
    max_seconds: float | None = Field(None, gt=0.0, description="wall-clock budget")
    threads: int = Field(2, ge=1, description="torch CPU threads")
    min_delta: float = Field(
        1e-3, ge=0.0, lt=1.0, description="relative validation improvement that resets the patience"
    )
    epoch_samples: int | None = Field(
        None, ge=1, description="training samples drawn (without replacement) per epoch; None: all"
    )
    val_samples: int | None = Field(
        8192, ge=1, description="validation samples (evenly spread over the validation demos); None: all"
    )

"""Configuration of one skill's model and its training (pydantic, strict keys).

These models are embedded in the workspace configuration (``lieskill.yaml``)
and recorded in trained artifacts. Defaults follow the thesis (§5.2–5.3) where
it states them, scaled down where noted so the embedded examples train on a
2-core CPU.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from lieskill.schemas.base import StrictModel

__all__ = [
    "MAX_DEPTH",
    "MAX_SEED",
    "MAX_START_RAMP_S",
    "MAX_THREADS",
    "MAX_WIDTH",
    "BoxConfig",
    "ConstraintConfig",
    "FlowConfig",
    "ModelConfig",
    "PlaneConfig",
    "PrimitiveConfig",
    "TrainCandidate",
    "TrainConfig",
]

Activation = Literal["relu", "tanh", "elu", "softplus"]

#: Widest hidden layer accepted (a 4096² float64 layer is 134 MB).
MAX_WIDTH = 4096
#: Most hidden layers accepted in one network.
MAX_DEPTH = 16
#: Most torch CPU threads accepted (a fixed cap, so a config valid on one machine is valid on all).
MAX_THREADS = 256
#: Largest seed accepted (numpy and torch both take 0 … 2³² − 1).
MAX_SEED = 2**32 - 1

Width = Annotated[int, Field(ge=1, le=MAX_WIDTH)]
Positive = Annotated[float, Field(gt=0.0)]
#: Longest start ramp τ (s); the same bound as ``lieskill.skill.ramp.MAX_START_RAMP_S`` (a test checks).
MAX_START_RAMP_S = 3600.0
RampTime = Annotated[float, Field(ge=0.0, le=MAX_START_RAMP_S, allow_inf_nan=False)]


def _widths(default: list[int], description: str) -> Any:
    return Field(
        default_factory=lambda: list(default),
        max_length=MAX_DEPTH,
        description=f"{description}; at most {MAX_DEPTH} layers of 1 to {MAX_WIDTH} units",
    )


class BoxConfig(StrictModel):
    """Workspace box in the target frame (metres): α vanishes on its faces."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    half_width: tuple[Positive, Positive, Positive] = Field(
        description="half extents along x, y, z (m), > 0"
    )


class ConstraintConfig(StrictModel):
    """Flow constraint α (thesis eq. 3.17, 4.4).

    ``lieflows`` (default) pins the target through ψ's anchor at the origin and
    constrains only the first cover's edge: one ψ evaluation per Euler step and
    about 4× the Lipschitz budget of ``poly``. ``poly`` (thesis eq. 4.4–4.5) also
    pins every block separately at the target (positions stay put at the target
    position whatever the rotation), at 1 + #blocks ψ evaluations per step.
    """

    kind: Literal["poly", "lieflows"] = "lieflows"
    delta: int = Field(5, ge=1, le=64, description="steepness δ of the poly constraint")
    box: BoxConfig | None = None


class FlowConfig(StrictModel):
    """The diffeomorphism f_θ (thesis eq. 3.14): K Euler steps of α ⊙ ψ_θ."""

    hidden: list[Width] = _widths([128, 128], "ψ widths (thesis 512, 512)")
    activation: Activation = "relu"
    steps: int = Field(10, ge=1, le=50, description="Euler steps K")
    kappa: float = Field(0.95, gt=0.0, lt=1.0, description="per-step contraction bound h·Lip < 1")


class PlaneConfig(StrictModel):
    """A given cycle plane (overrides the fit): axes rows in the target frame."""

    major_axis: tuple[float, float, float]
    minor_axis: tuple[float, float, float]
    radii: tuple[Positive, Positive] = Field(description="semi-axes (m), > 0")
    direction: Literal[1, -1] = 1


class PrimitiveConfig(StrictModel):
    """The latent primitive g (DESIGN §4)."""

    kind: Literal["linear", "tanh", "limit_cycle"] = "tanh"
    hidden: list[Width] = _widths([64, 64], "β (and γ) net widths (thesis 100, 100)")
    omega_hidden: list[Width] = _widths([64, 64], "ω net widths (thesis 200, 200)")
    activation: Activation = "relu"
    eps: float = Field(0.5, gt=0.0, description="floor ε of β (in units of 1/model.time_scale)")
    speed_bound: float = Field(
        3.0, gt=0.0, le=6.0, description="speed nets' output bound b: speeds within e^±b time units"
    )
    rotation: bool | Literal["auto"] = Field(
        "auto",
        description=(
            "tanh only: a learned skew-symmetric turn about the target in the latent space, so paths "
            "may curl or spiral in (stable for every weight: it leaves ‖z‖² and its decrease unchanged); "
            "auto: on where the chart is one block (R^n, SO(3)), off for SE(3) and SE(3)xR"
        ),
    )
    plane: Literal["fit"] | PlaneConfig = "fit"
    plane_fit_tail: float = Field(
        0.5,
        gt=0.0,
        le=1.0,
        description="share of each demo, from its end, whose samples fit the cycle plane (on the cycle)",
    )


class ModelConfig(StrictModel):
    """Group, chart, normalisation and the three parts of the model."""

    group: Literal["se3", "se3xr", "so3", "r2", "r3"] = "se3"
    chart: Literal["decoupled", "se3"] = "decoupled"
    length_scale: Positive | Literal["auto"] = Field(
        "auto", description="position unit of the normalised chart (m), > 0; auto: from the demos"
    )
    gripper_scale: Positive | Literal["auto"] = Field(
        "auto", description="gripper unit of the normalised chart, > 0; auto: from the demos"
    )
    time_scale: Positive | Literal["auto"] = Field(
        "auto",
        description=(
            "time unit of the primitive's speeds (s), > 0; auto: from the demos (their median duration "
            "for point attractors, period / 2π for limit cycles); ε is in units of 1/time_scale"
        ),
    )
    start_ramp: Literal["auto"] | RampTime = Field(
        "auto",
        description=(
            "τ (s) of the start ramp s(t) = 1 − exp(−(t/τ)²) that scales the commanded velocity by the "
            "time since the skill started (the same path, started from rest as the demos are); auto: "
            "fitted after training to the training demos' timing; 0: none"
        ),
    )
    constraint: ConstraintConfig = ConstraintConfig()
    flow: FlowConfig = FlowConfig()
    primitive: PrimitiveConfig = PrimitiveConfig()


class TrainCandidate(StrictModel):
    """A candidate of model selection: overrides of the training configuration (unset: as the base)."""

    trajectory_weight: float | None = Field(None, ge=0.0, le=1e3)
    trajectory_mode: Literal["horizon", "to_end"] | None = None
    trajectory_horizon: float | None = Field(None, gt=0.0, le=2.0)
    seed: int | None = Field(None, ge=0, le=MAX_SEED)
    lr: float | None = Field(None, gt=0.0, le=1.0)


class TrainConfig(StrictModel):
    """Training (thesis Algorithm 1): Adamax on ‖ẋ − svf(x)‖², best-on-validation checkpoint."""

    epochs: int = Field(150, ge=1, le=1_000_000, description="epochs at most (epoch_samples each)")
    batch_size: int = Field(256, ge=1, le=1 << 20)
    lr: float = Field(1e-3, gt=0.0, le=1.0, description="Adamax learning rate (thesis 1e-4)")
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
    weight_decay: float = Field(1e-5, ge=0.0, le=1.0)
    val_fraction: float = Field(1 / 3, ge=0.0, lt=1.0, description="share of demos for validation")
    patience: int = Field(
        40,
        ge=1,
        le=1_000_000,
        description=(
            "epochs without validation improvement before stopping (40: Adamax's validation loss can "
            "rise for 10-40 epochs after an early minimum and then fall far below it; a shorter "
            "patience stopped such runs inside the rise)"
        ),
    )
    seed: int = Field(0, ge=0, le=MAX_SEED)
    checkpoint_every: int = Field(
        5, ge=1, le=1_000_000, description="epochs between resumable checkpoints"
    )
    max_seconds: float | None = Field(
        1800.0,
        gt=0.0,
        le=30 * 86400.0,
        description="a cap on the training wall time (s; None: none); training normally stops on the plateau",
    )
    threads: int = Field(
        1,
        ge=1,
        le=MAX_THREADS,
        description=(
            "torch CPU threads (1: the model's products are small; a second thread only waits, and on a "
            "busy machine it made an epoch up to 9× slower)"
        ),
    )
    min_delta: float = Field(
        1e-3, ge=0.0, lt=1.0, description="relative validation improvement that resets the patience"
    )
    epoch_samples: int | None = Field(
        16384,
        ge=1,
        le=1 << 30,
        description=(
            "field evaluations per epoch (samples, or windows × their samples): a subset of a large data "
            "set, several shuffled passes over a small one, so an epoch is the same work whatever the "
            "data; None: every sample once"
        ),
    )
    val_samples: int | None = Field(
        8192,
        ge=1,
        le=1 << 30,
        description="validation samples (evenly spread over the validation demos); None: all",
    )
    trajectory_weight: float = Field(
        0.0,
        ge=0.0,
        le=1e3,
        description=(
            "weight of the trajectory term (the field's predicted demo windows against the demos, "
            "next to the velocity regression); 0: velocity regression only (thesis Algorithm 1)"
        ),
    )
    trajectory_horizon: float = Field(
        0.2,
        gt=0.0,
        le=2.0,
        description="trajectory windows' horizon, as a share of the skill's time scale (duration or period)",
    )
    trajectory_targets: int = Field(8, ge=1, le=64, description="demo samples matched per trajectory window")
    trajectory_mode: Literal["horizon", "to_end"] = Field(
        "horizon",
        description=(
            "horizon: targets up to trajectory_horizon ahead; to_end: targets spread over the rest "
            "of each demo (arrival included)"
        ),
    )
    candidates: list[TrainCandidate] = Field(
        default_factory=lambda: [TrainCandidate(trajectory_weight=1.0, trajectory_mode="to_end")],
        max_length=16,
        description=(
            "model selection: also train these variants of this configuration and keep the one whose "
            "rollouts from the validation demos' starts come nearest to a pass (the fewest fidelity "
            "figures failed against the demos' spread; ties: the lower DTW)"
        ),
    )

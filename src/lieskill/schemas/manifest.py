"""The artifact manifest ``manifest.json`` (pydantic; what ``lieskill package`` writes).

An artifact describes itself: this manifest plus ``model.safetensors`` (tensors
only, no pickle), ``config.json`` (the recorded pipeline configuration) and,
optionally, ``report/``. The manifest records the sha256 of every other file
and a sha256 of itself (:func:`manifest_digest`: the canonical JSON of the
manifest without the ``manifest_sha256`` key), so an edited, truncated or
added file is detected when the artifact is loaded.

The runtime (:mod:`lieskill.runtime`) reads the same layout with plain
``json`` and its own checks, so it does not depend on pydantic; both sides
agree on :data:`ARTIFACT_SCHEMA` and :data:`ARTIFACT_SCHEMA_VERSION`.

A task artifact (``kind: task``) holds its skills as complete skill artifacts
in ``skills/<name>/`` (listed in order in :attr:`ArtifactManifest.skills`, each
with its switching tolerance); the task manifest hashes every file below it.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from lieskill.digest import canonical_json
from lieskill.runtime.artifact import (
    ARTIFACT_SCHEMA,
    MANIFEST_FILE,
    SUPPORTED_SCHEMA_VERSIONS,
    manifest_digest,
)

__all__ = [
    "ARTIFACT_SCHEMA",
    "ARTIFACT_SCHEMA_VERSION",
    "MANIFEST_FILE",
    "ArtifactManifest",
    "DatasetInfo",
    "NetworkInfo",
    "SignerInfo",
    "SourceFile",
    "TargetInfo",
    "TaskSkill",
    "TrainingInfo",
    "VelocityLimitsInfo",
    "canonical_json",
    "manifest_digest",
]

#: Version of the artifact layout written (the newest the runtime reads; it refuses others).
ARTIFACT_SCHEMA_VERSION = SUPPORTED_SCHEMA_VERSIONS[-1]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class NetworkInfo(_Strict):
    """The network: its field spec and the shapes of its tensors.

    Attributes:
        field_spec: :meth:`lieskill.skill.FieldSpec.to_dict` (rebuilds the module).
        tensors: tensor name → shape, as stored in ``model.safetensors``.
        dtype: storage dtype of the tensors.
        param_count: trainable parameters.
    """

    field_spec: dict[str, Any]
    tensors: dict[str, list[int]]
    dtype: Literal["float32"] = "float32"
    param_count: int = Field(ge=0)


class TargetInfo(_Strict):
    """The target x_H and the frames it is expressed in.

    Attributes:
        pose: ``[x, y, z, qx, qy, qz, qw]`` (SE3 groups) or the group's storage.
        gripper: gripper values of the target (SE3 × Rᵏ).
        frame_id: the frame the pose is expressed in (e.g. ``base_link``).
        child_frame_id: the frame the pose is of (e.g. the gripper).
    """

    pose: list[float]
    gripper: list[float] = Field(default_factory=list)
    frame_id: str = "world"
    child_frame_id: str = "end_effector"


class SourceFile(_Strict):
    r"""One recorded input file (or folder) of the pipeline.

    Attributes:
        path: path relative to the workspace it was recorded in.
        sha256: content hash (a folder: its sorted ``relpath\0digest`` lines).
        role: ``source`` (a demonstration) or ``segments`` (the manual cuts file).
    """

    path: str
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    role: Literal["source", "segments"] = "source"


class DatasetInfo(_Strict):
    """The training data.

    Attributes:
        fingerprint: sha256 of the skill's training arrays (the train stage's data hash).
        n_samples: training pairs.
        n_demos: demonstration segments.
        dt: sample period (s).
        sources: every recorded input file with its sha256.
    """

    fingerprint: str
    n_samples: int = Field(ge=0)
    n_demos: int = Field(ge=0)
    dt: float
    sources: list[SourceFile] = Field(default_factory=list)


class TrainingInfo(_Strict):
    """How the network was trained.

    Attributes:
        seed: training seed.
        model: the model configuration (``ModelConfig`` dump), when recorded.
        train: the training configuration (``TrainConfig`` dump), when recorded.
        summary: the train stage's ``train_summary.json``.
    """

    seed: int | None = None
    model: dict[str, Any] | None = None
    train: dict[str, Any] | None = None
    summary: dict[str, Any] = Field(default_factory=dict)


class VelocityLimitsInfo(_Strict):
    """The largest command the runtime sends (``lieskill.runtime.VelocityLimits``).

    Derived at package time from the demos' own peak speeds (the training
    velocities as body twists) times ``margin``, unless the package configuration
    sets a value; a missing limit (``None``) means none.

    Attributes:
        linear: ‖v‖ in m/s (Rⁿ skills: ‖ẋ‖ per second).
        angular: ‖ω‖ in rad/s.
        gripper: largest |ṙ_j| in gripper units per second.
        margin: the factor applied to the demos' peaks.
        demo_peak: the demos' peak ``linear`` / ``angular`` / ``gripper`` speeds.
        configured: the limits set by the configuration instead of derived.
    """

    linear: float | None = Field(default=None, gt=0.0)
    angular: float | None = Field(default=None, gt=0.0)
    gripper: float | None = Field(default=None, gt=0.0)
    margin: float = Field(gt=0.0)
    demo_peak: dict[str, float] = Field(default_factory=dict)
    configured: list[str] = Field(default_factory=list)


class SignerInfo(_Strict):
    """The key that signed the manifest (:mod:`lieskill.runtime.signing`).

    Attributes:
        algorithm: always ``ed25519``.
        public_key: base64 of the 32-byte public key.
        fingerprint: sha256 hex of those 32 bytes.
    """

    algorithm: Literal["ed25519"] = "ed25519"
    public_key: str
    fingerprint: str = Field(pattern=r"^[0-9a-f]{64}$")


class TaskSkill(_Strict):
    """One skill of a task artifact.

    Attributes:
        name: skill name (its folder is ``skills/<name>/``).
        switch_tolerance: the task moves on when ‖Log_{x_H}(x)‖ ≤ this.
    """

    name: str
    switch_tolerance: float = Field(gt=0.0)


class ArtifactManifest(_Strict):
    """``manifest.json`` of a skill or task artifact.

    Attributes:
        schema_: always :data:`ARTIFACT_SCHEMA` (JSON key ``schema``).
        schema_version: :data:`ARTIFACT_SCHEMA_VERSION`.
        lieskill_version: the version that wrote the artifact.
        kind: ``skill`` or ``task``.
        name: skill or task name.
        group: group spec name (``se3``, ``se3xr1``, ``so3``, ``r2`` …).
        chart: SE3 chart (``decoupled`` or ``se3``).
        primitive: latent primitive (``linear``, ``tanh``, ``limit_cycle``).
        constraint: flow constraint ``{kind, delta, box}``.
        network: field spec and tensor shapes (skills).
        target: x_H with its frame ids (skills).
        normalisation: chart layout and per-dim scale (skills).
        training: seed, configuration and summary (skills).
        dataset: data fingerprint and the recorded inputs (skills).
        metrics: headline metrics (losses, epochs).
        tolerances: relative tolerance per metric for ``lieskill verify --tolerant``.
        limits: the command limits of the skill (skills; old manifests lack them).
        skills: the task's skills in order (tasks).
        files: sha256 of every other file, by relative path.
        signer: the signing key (signed artifacts; part of what is signed).
        signature: base64 Ed25519 signature of the manifest without ``signature`` and
            ``manifest_sha256`` (:func:`lieskill.runtime.signing.signed_payload`).
        manifest_sha256: :func:`manifest_digest` of this manifest.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    schema_: Literal["lieskill.artifact"] = Field("lieskill.artifact", alias="schema")
    schema_version: Literal[1] = 1
    lieskill_version: str
    kind: Literal["skill", "task"]
    name: str = Field(pattern=r"^[A-Za-z0-9_-]+$")
    group: str
    chart: str
    primitive: str | None = None
    constraint: dict[str, Any] | None = None
    network: NetworkInfo | None = None
    target: TargetInfo | None = None
    normalisation: dict[str, Any] | None = None
    training: TrainingInfo | None = None
    dataset: DatasetInfo | None = None
    metrics: dict[str, float | int | str | None] = Field(default_factory=dict)
    tolerances: dict[str, float] = Field(default_factory=dict)
    limits: VelocityLimitsInfo | None = None
    skills: list[TaskSkill] = Field(default_factory=list)
    files: dict[str, str]
    signer: SignerInfo | None = None
    signature: str | None = None
    manifest_sha256: str = ""

    def to_json_dict(self) -> dict[str, Any]:
        """The manifest as written (aliases, ``None`` sections dropped, self-hash filled in)."""
        d: dict[str, Any] = self.model_dump(mode="json", by_alias=True, exclude_none=True)
        d["manifest_sha256"] = manifest_digest(d)
        return d

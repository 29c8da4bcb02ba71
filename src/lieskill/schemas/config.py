"""The workspace configuration ``lieskill.yaml`` (pydantic, strict keys).

A workspace holds its sources, the options of every stage and the skills and
tasks to build. Every section is a strict model (unknown keys are errors); a
bad key or value is reported by :func:`load_config` / :func:`parse_config` as
one :class:`~lieskill.errors.ConfigError` line naming the key path, the bad
value and the allowed values.

Sections:

* ``sources``: file paths or glob patterns (relative to the workspace) and the
  embedded :class:`~lieskill.schemas.ingest.IngestOptions`;
* ``prepare``: Savitzky–Golay window and order (thesis §5.1: 25, 3);
* ``segment``: a manual segments file, automatic proposals (gripper events,
  dwell phases, velocity conflicts) and which proposals are applied as cuts;
* ``skills``: per skill the segment it is made of, its target, sample stride,
  the :class:`~lieskill.schemas.skill.ModelConfig` (group, chart, constraint,
  flow, primitive) and :class:`~lieskill.schemas.skill.TrainConfig`;
* ``tasks``: ordered lists of skills;
* ``report`` / ``package``: options of the report and package stages (formerly free-form
  mappings until those stages define them);
* ``run``: where the train and report stages run (:class:`RunConfig`: this process, or
  a Ray cluster). It is no stage's input: excluded from every dump (stage keys,
  artifacts), so changing it reruns nothing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import Field, ValidationError, model_validator

from lieskill.errors import ConfigError
from lieskill.schemas.base import StrictModel, allowed_range
from lieskill.schemas.ingest import IngestOptions
from lieskill.schemas.skill import MAX_SEED, MAX_THREADS, ModelConfig, TrainConfig
from lieskill.schemas.yaml_io import read_yaml

__all__ = [
    "CONFIG_VERSION",
    "AutoSegmentConfig",
    "PrepareConfig",
    "RayConfig",
    "RunConfig",
    "SegmentConfig",
    "SkillConfig",
    "SourcesConfig",
    "TargetConfig",
    "TaskConfig",
    "WorkspaceConfig",
    "config_schema",
    "dump_config",
    "format_validation_error",
    "load_config",
    "parse_config",
]

#: Version of the ``lieskill.yaml`` layout.
CONFIG_VERSION = 1

CutKind = Literal["gripper_open", "gripper_close", "dwell", "conflict"]


class SourcesConfig(StrictModel):
    """Where the demonstrations are and how to read them.

    Attributes:
        paths: Files, folders or glob patterns, relative to the workspace; a
            pattern expands to its sorted matches.
        ingest: Options of the ingest stage.
    """

    paths: list[str] = Field(default_factory=lambda: ["sources/*"], min_length=1)
    ingest: IngestOptions = IngestOptions()


class PrepareConfig(StrictModel):
    """Savitzky–Golay smoothing and velocities in a chart (thesis §5.1).

    Attributes:
        window: Filter window in samples (odd, > order).
        order: Polynomial order.
        reference: Chart centre of each demo: its Karcher mean or its last pose.
        gripper: Filter the gripper values too (else they are kept raw and
            differentiated with the same filter).
    """

    window: int = Field(25, ge=3, le=10001, description="Savitzky-Golay window (odd)")
    order: int = Field(3, ge=1, le=7, description="Savitzky-Golay polynomial order")
    reference: Literal["mean", "last"] = "mean"
    gripper: bool = True

    @model_validator(mode="after")
    def _odd(self) -> PrepareConfig:
        if self.window % 2 == 0:
            raise ValueError(f"window must be odd, got {self.window}")
        if self.order >= self.window:
            raise ValueError(f"order ({self.order}) must be smaller than window ({self.window})")
        return self


class AutoSegmentConfig(StrictModel):
    """Automatic cut proposals (thesis §3.3.4).

    Attributes:
        gripper_threshold: A gripper event is a run of frames whose gripper
            speed exceeds this share of the gripper range per second.
        dwell_speed: Linear speed (m/s) below which the hand dwells.
        dwell_angular_speed: Angular speed (rad/s) below which the hand dwells.
        dwell_min_s: Shortest dwell phase (s).
        conflict_radius: Neighbour radius in normalised chart coordinates.
        conflict_angle_deg: Velocity directions differing by more than this conflict.
        conflict_min_speed: Only samples faster than this share of the median speed count.
        conflict_max_points: Samples used for the neighbour search (evenly strided).
    """

    gripper_threshold: float = Field(0.1, gt=0.0)
    dwell_speed: float = Field(0.01, gt=0.0)
    dwell_angular_speed: float = Field(0.15, gt=0.0)
    dwell_min_s: float = Field(0.2, gt=0.0)
    conflict_radius: float = Field(0.05, gt=0.0)
    conflict_angle_deg: float = Field(90.0, gt=0.0, lt=180.0)
    conflict_min_speed: float = Field(0.3, ge=0.0)
    conflict_max_points: int = Field(20000, ge=10, le=1_000_000)


class SegmentConfig(StrictModel):
    """How demonstrations are cut into segments (one skill per segment index).

    Attributes:
        segments_file: Manual cuts (YAML, relative to the workspace): per demo
            name a list of cuts, each ``{t: seconds}`` or ``{frame: index}``; a
            demo listed there uses only its manual cuts.
        apply: Proposal kinds applied as cuts to the other demos
            (``gripper_open``, ``gripper_close``, ``dwell``, ``conflict``).
        trim_start_dwell: Drop a demo's initial rest (zero velocity away from the target).
        auto: Thresholds of the automatic proposals.
    """

    segments_file: str | None = None
    apply: list[CutKind] = Field(default_factory=list)
    trim_start_dwell: bool = True
    auto: AutoSegmentConfig = AutoSegmentConfig()


class TargetConfig(StrictModel):
    """The skill's target x_H.

    Attributes:
        kind: ``end_mean``: Karcher mean on the group of the segments' end poses
            (point attractors); ``cycle_mean``: Karcher mean of the on-cycle
            poses, taken as the last ``tail_fraction`` of every segment (limit
            cycles: the cycle's centre in position, its mean orientation);
            ``given``: ``pose`` (and ``gripper``).
        tail_fraction: Share of each segment counted as on-cycle.
        pose: ``[x, y, z, qx, qy, qz, qw]`` for ``kind: given``.
        gripper: Gripper values of a given target.
    """

    kind: Literal["end_mean", "cycle_mean", "given"] = "end_mean"
    tail_fraction: float = Field(0.5, gt=0.0, le=1.0)
    pose: tuple[float, float, float, float, float, float, float] | None = None
    gripper: tuple[float, ...] = ()

    @model_validator(mode="after")
    def _given(self) -> TargetConfig:
        if self.kind == "given" and self.pose is None:
            raise ValueError("kind 'given' needs pose: [x, y, z, qx, qy, qz, qw]")
        return self


class SkillConfig(StrictModel):
    """One skill: a segment of the demonstrations and its model.

    Attributes:
        name: Skill name (a folder name: letters, digits, ``_`` and ``-``).
        segment: Index of the segment (after cuts) every demo contributes; -1 is the last.
        target: The skill's target x_H.
        stride: Use every ``stride``-th sample for training.
        model: Group, chart, constraint, flow and primitive.
        train: Training hyperparameters and seed.
    """

    name: str = Field(pattern=r"^[A-Za-z0-9_-]+$")
    segment: int = Field(0, ge=-1000, le=1000)
    target: TargetConfig = TargetConfig()
    stride: int = Field(1, ge=1, le=10_000)
    model: ModelConfig = ModelConfig()
    train: TrainConfig = TrainConfig()


class TaskConfig(StrictModel):
    """A task: its skills, executed in order.

    Attributes:
        name: Task name.
        skills: Skill names in execution order.
    """

    name: str = Field(pattern=r"^[A-Za-z0-9_-]+$")
    skills: list[str] = Field(min_length=1)


class ReportThresholds(StrictModel):
    """When a fidelity figure is good, a warning or a failure (DESIGN "Fidelity"; issue 12).

    The same fields and defaults as :class:`lieskill.fidelity.judge.Thresholds`.

    Attributes:
        faithful: Good when the skill's figure is ≤ this × the demos' own spread.
        fail: Fail when it is > this × the spread (warn in between).
        period_good: Limit cycles: good when the period is within this share of the demos'.
        period_fail: Fail when the period is off by more than this share.
        fallback_fraction: One demo or no spread: the reference is this share of the motion's extent.
        tilt_floor_rad: The cycle plane's tilt is compared with at least this angle.
        spread_floor_fraction: The reference is never below this share of the extent (0: as measured).
    """

    faithful: float = Field(1.0, gt=0)
    fail: float = Field(2.0, gt=0)
    period_good: float = Field(0.05, ge=0)
    period_fail: float = Field(0.10, ge=0)
    fallback_fraction: float = Field(0.05, gt=0)
    tilt_floor_rad: float = Field(0.035, gt=0)
    spread_floor_fraction: float = Field(0.0, ge=0)

    @model_validator(mode="after")
    def _ordered(self) -> ReportThresholds:
        if self.fail < self.faithful or self.period_fail < self.period_good:
            raise ValueError("report.thresholds: need faithful ≤ fail and period_good ≤ period_fail")
        return self


class ReportConfig(StrictModel):
    """Options of the report stage (issue 4).

    Attributes:
        enabled: Write a report per skill (and per task) in ``reports/``.
        n_random: Random starts in the workspace for ``convergence_rate``.
        seed: Seed of every random draw of the evaluation.
        thresholds: When a fidelity figure is good, warns or fails (issue 12).
        sim: Also execute each skill and each task on the simulated Franka Panda
            (``lieskill[sim]``; issue 15): the report gains an "On a simulated arm" section.
    """

    enabled: bool = True
    n_random: int = Field(1000, ge=1, le=1_000_000)
    seed: int = Field(0, ge=0, le=MAX_SEED)
    thresholds: ReportThresholds = ReportThresholds()
    sim: bool = False


class VelocityLimitsConfig(StrictModel):
    """Command limits recorded in each skill artifact (the runtime scales commands down to them).

    Attributes:
        margin: Derived limits are this × the demos' peak speeds.
        linear: A fixed ‖v‖ limit (m/s; Rⁿ skills: ‖ẋ‖) instead of the derived one.
        angular: A fixed ‖ω‖ limit (rad/s).
        gripper: A fixed gripper-rate limit (gripper units/s).
    """

    margin: float = Field(2.0, gt=0.0, allow_inf_nan=False)
    linear: float | None = Field(None, gt=0.0, allow_inf_nan=False)
    angular: float | None = Field(None, gt=0.0, allow_inf_nan=False)
    gripper: float | None = Field(None, gt=0.0, allow_inf_nan=False)


class PackageConfig(StrictModel):
    """Options of the package stage (issue 5).

    Attributes:
        enabled: Write ``artifacts/<skill>/`` and ``<skill>.lieskill`` per skill (and per task).
        frame_id: Frame the skills' target poses are expressed in.
        child_frame_id: Frame whose pose the skills move (the end effector).
        switch_tolerance: A task switches to its next skill when ‖Log_{x_H}(x)‖ is below
            this: one number for every skill, or ``{skill: number}`` (0.01 for skills not named).
        velocity_limits: The command limits recorded in the artifacts.
        sign_key: An Ed25519 private key file (``lieskill keygen``; relative to the
            workspace or absolute) to sign every artifact with.
    """

    enabled: bool = True
    frame_id: str = "world"
    child_frame_id: str = "end_effector"
    switch_tolerance: (
        Annotated[float, Field(gt=0.0)] | dict[str, Annotated[float, Field(gt=0.0)]]
    ) = 0.01
    velocity_limits: VelocityLimitsConfig = VelocityLimitsConfig()
    sign_key: str | None = None

    def tolerance(self, skill: str) -> float:
        """The switching tolerance of one skill."""
        tol = self.switch_tolerance
        return float(tol.get(skill, 0.01)) if isinstance(tol, dict) else float(tol)


class RayConfig(StrictModel):
    """The Ray executor's options (``run.ray``; issue 17).

    Attributes:
        address: The cluster to join (``ray://host:10001`` or ``host:6379``); ``null``: the
            ``RAY_ADDRESS`` environment variable, else a local Ray instance that starts and
            stops with the run. ``--ray-address`` overrides both.
        num_cpus: CPUs of that local instance (``null``: every CPU of this machine); ignored
            when joining a cluster, whose nodes declare their own.
        max_retries: Times a stage is resubmitted when its worker or node dies (a stage's own
            error is never retried: the same inputs would fail the same way).
        report_cpus: CPUs a report task declares (a train task declares its ``train.threads``).
    """

    address: str | None = Field(None, min_length=1, max_length=1000)
    num_cpus: int | None = Field(None, ge=1, le=MAX_THREADS)
    max_retries: int = Field(3, ge=0, le=100)
    report_cpus: int = Field(1, ge=1, le=MAX_THREADS)


class RunConfig(StrictModel):
    """Where ``lieskill run`` executes the train and report stages (issue 17).

    Only where the work runs changes: the cache keys, the workspace lock, the atomic
    outputs and the messages are the same for both executors, and epoch-bounded training
    gives bit-identical weights.

    Attributes:
        executor: ``local``: in this process, one stage after another; ``ray``: every
            skill's train and report stage is a Ray task (``pip install 'lieskill[ray]'``);
            the workspace must be on a file system every Ray node sees at the same path.
            ``--executor`` overrides it.
        ray: The Ray executor's options.
    """

    executor: Literal["local", "ray"] = "local"
    ray: RayConfig = RayConfig()


class WorkspaceConfig(StrictModel):
    """The whole ``lieskill.yaml``.

    Attributes:
        version: Config layout version (1).
        sources: Sources and ingest options.
        prepare: Filter options.
        segment: Cut options.
        skills: The skills to build (at least one).
        tasks: Ordered skill lists.
        report: Options of the report stage.
        package: Options of the package stage.
        run: Where the train and report stages run; not part of any dump (``exclude``):
            no stage key or artifact depends on it.
    """

    version: Literal[1] = 1
    sources: SourcesConfig = SourcesConfig()
    prepare: PrepareConfig = PrepareConfig()
    segment: SegmentConfig = SegmentConfig()
    skills: list[SkillConfig] = Field(min_length=1)
    tasks: list[TaskConfig] = Field(default_factory=list)
    report: ReportConfig = ReportConfig()
    package: PackageConfig = PackageConfig()
    run: RunConfig = Field(default_factory=RunConfig, exclude=True)

    @model_validator(mode="after")
    def _names(self) -> WorkspaceConfig:
        names = [s.name for s in self.skills]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"skill names must be unique, repeated: {dup}")
        for t in self.tasks:
            if t.name in names:
                raise ValueError(f"task {t.name!r} has the name of a skill; artifacts share one folder")
            unknown = [s for s in t.skills if s not in names]
            if unknown:
                raise ValueError(f"task {t.name!r} names unknown skills {unknown}; known: {names}")
        return self

    def skill(self, name: str) -> SkillConfig:
        """Return the skill called ``name``.

        Raises:
            ConfigError: No such skill.
        """
        for s in self.skills:
            if s.name == name:
                return s
        raise ConfigError(f"no skill {name!r} in the config; skills: {[s.name for s in self.skills]}")


_NUMBER_ERRORS = ("bool_for_number", "finite_number")


def _allowed(err: Any, model: str) -> str:
    ctx = err.get("ctx") or {}
    typ = str(err.get("type", ""))
    if "expected" in ctx:
        return f"; allowed: {ctx['expected']}"
    if typ == "extra_forbidden":
        return ""
    bounds = allowed_range(model, tuple(err.get("loc", ())))
    if typ == "number_for_bool":
        return "; allowed: true, false"
    if typ in _NUMBER_ERRORS:
        return f"; allowed: a finite number {bounds}".rstrip()
    if bounds:
        return f"; allowed: {bounds}"
    for key, word in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
        if key in ctx:
            return f"; allowed: {word} {ctx[key]}"
    if "pattern" in ctx:
        return f"; allowed: strings matching {ctx['pattern']}"
    return ""


# pydantic adds union-member / function / container tags to error paths; they are no keys
_TAG_PREFIXES = (
    "function-",
    "literal[",
    "union[",
    "dict[",
    "list[",
    "tuple[",
    "nullable[",
    "constrained-",
    "lax-or-strict[",
    "json-or-python[",
    "tagged-union[",
)
_TAGS = {"float", "int", "str", "bool", "list", "tuple", "dict", "PlaneConfig", "BoxConfig"}


def _loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            text = str(part)
            if text.startswith(_TAG_PREFIXES) or text in _TAGS:
                continue
            out += f".{text}" if out else text
    return out or "<root>"


def format_validation_error(exc: ValidationError, where: str = "lieskill.yaml") -> str:
    """Format a pydantic error as one line: key path, bad value, allowed values.

    Args:
        exc: The validation error.
        where: The config file's name, prefixed to the message.

    Returns:
        One line (several errors are joined with ``"; "``, the first three shown).
    """
    parts: list[str] = []
    seen: set[str] = set()
    errors = exc.errors()
    for err in errors:
        path = _loc(tuple(err.get("loc", ())))
        if path in seen:
            continue
        seen.add(path)
        value = err.get("input")
        shown = json.dumps(value, default=str) if not isinstance(value, dict) else "{…}"
        if len(shown) > 60:
            shown = shown[:57] + "..."
        msg = str(err.get("msg", "invalid"))
        if err.get("type") == "extra_forbidden":
            msg = "unknown key"
        parts.append(f"{path}: {msg} (got {shown}{_allowed(err, exc.title)})")
    more = f" (+{len(parts) - 3} more)" if len(parts) > 3 else ""
    return f"{where}: " + "; ".join(parts[:3]) + more


def parse_config(data: Any, where: str = "lieskill.yaml") -> WorkspaceConfig:
    """Validate a parsed YAML/JSON mapping as a :class:`WorkspaceConfig`.

    Args:
        data: The mapping.
        where: Name used in error messages.

    Returns:
        The validated config.

    Raises:
        ConfigError: A key or value is invalid (one line: key path, value, allowed values).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: the top level must be a mapping of sections, got {type(data).__name__}")
    try:
        return WorkspaceConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, where)) from None


def load_config(path: Path) -> WorkspaceConfig:
    """Read and validate a ``lieskill.yaml``.

    The file is read with the bounds of :func:`lieskill.schemas.yaml_io.read_yaml`
    (size, alias expansion, nesting depth, UTF-8 text).

    Args:
        path: The file.

    Returns:
        The validated config.

    Raises:
        ConfigError: Missing or unreadable file, not UTF-8 YAML text, a YAML syntax
            error, a document beyond the bounds, or an invalid key/value.
    """
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise ConfigError(
            f"{path}: cannot read the workspace config (No such file or directory); "
            "create one with `lieskill init`"
        )
    data = read_yaml(path, "workspace config")
    return parse_config(data, str(path))


def dump_config(cfg: WorkspaceConfig) -> str:
    """Return the YAML text of a config (every key, defaults included)."""
    data = cfg.model_dump(mode="json")
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)


def config_schema() -> dict[str, Any]:
    """Return the JSON schema of ``lieskill.yaml`` (for editors)."""
    return WorkspaceConfig.model_json_schema()

"""Configurations of the embedded examples and ``init``/``demo`` helpers.

The examples use the product's default configuration: each skill names its data
(source topics, segment, stride), its group and its primitive kind, nothing else
(``lieskill schema`` lists the defaults). Only the wall-clock budget per trained
model (``train.max_seconds``, :data:`EXAMPLE_BUDGET_S`) is set, so that
``lieskill demo`` ends in minutes on 2 CPU cores; ``--budget`` / ``--epochs`` change it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lieskill import atomic
from lieskill.errors import ConfigError, InputError
from lieskill.pipeline.workspace import CONFIG_FILE
from lieskill.schemas.config import WorkspaceConfig, dump_config, parse_config

__all__ = ["EXAMPLE_BUDGET_S", "EXAMPLE_NAMES", "example_config", "generate_example", "init_workspace"]

EXAMPLE_NAMES = ("swipe", "door")
EXAMPLE_BUDGET_S = 150.0
"""Training seconds per model (each model-selection candidate) of the examples."""


def _model(primitive: str, group: str) -> dict[str, Any]:
    return {"group": group, "primitive": {"kind": primitive}}


def _train(max_seconds: float | None, epochs: int | None) -> dict[str, Any]:
    out: dict[str, Any] = {"seed": 0, "max_seconds": max_seconds or EXAMPLE_BUDGET_S}
    if epochs is not None:
        out["epochs"] = epochs
    return out


def example_config(
    example: str | None,
    budget_s: float | None = None,
    epochs: int | None = None,
    random_starts: int | None = None,
) -> WorkspaceConfig:
    """The workspace config of an example (``None``: a generic template).

    Args:
        example: ``"swipe"``, ``"door"`` or ``None``.
        budget_s: Override of every skill's ``train.max_seconds``.
        epochs: Override of every skill's ``train.epochs``.
        random_starts: Override of ``report.n_random`` (random starts of the stability check).

    Raises:
        ConfigError: Unknown example.
    """
    data: dict[str, Any]
    if example is None:
        data = {"skills": [{"name": "skill"}]}
    elif example == "swipe":
        data = {
            "sources": {"paths": ["sources/swipe_*"], "ingest": {"topic": "/ee_pose"}},
            "skills": [
                {
                    "name": "swipe",
                    "target": {"kind": "cycle_mean", "tail_fraction": 0.5},
                    "stride": 3,
                    "model": _model("limit_cycle", "se3"),
                    "train": _train(budget_s, epochs),
                }
            ],
        }
    elif example == "door":
        data = {
            "sources": {
                "paths": ["sources/*.bag"],
                "ingest": {
                    "frame": ["base_link", "gripper_link"],
                    "gripper_topic": "/joint_states",
                    "gripper_joints": ["gripper_finger_joint"],
                },
            },
            "segment": {"apply": ["gripper_close"]},
            "skills": [
                {
                    "name": "approach",
                    "segment": 0,
                    "stride": 2,
                    "model": _model("tanh", "se3xr"),
                    "train": _train(budget_s, epochs),
                },
                {
                    "name": "grasp_twist_pull",
                    "segment": 1,
                    "stride": 2,
                    "model": _model("tanh", "se3xr"),
                    "train": _train(budget_s, epochs),
                },
            ],
            "tasks": [{"name": "open_door", "skills": ["approach", "grasp_twist_pull"]}],
        }
    else:
        raise ConfigError(f"--example: got {example!r}; allowed: {list(EXAMPLE_NAMES)}")
    if random_starts is not None:
        data["report"] = {"n_random": random_starts}
    return parse_config(data, f"example {example}")


def generate_example(example: str, sources: Path, n_demos: int | None = None, **kw: Any) -> int:
    """Write an example's demo files into ``sources`` (returns the number of demos)."""
    from lieskill.datasets.examples import EXAMPLES

    if example not in EXAMPLES:
        raise ConfigError(f"--example: got {example!r}; allowed: {sorted(EXAMPLES)}")
    args: dict[str, Any] = dict(kw)
    if n_demos is not None:
        args["n_demos"] = n_demos
    result = EXAMPLES[example](sources, overwrite=True, **args)
    return len(result.files)


def init_workspace(
    root: Path,
    example: str | None = None,
    n_demos: int | None = None,
    overwrite: bool = False,
    config: WorkspaceConfig | None = None,
    **gen_kw: Any,
) -> Path:
    """Create a workspace: ``lieskill.yaml`` and, for an example, its demo files in ``sources/``.

    Args:
        root: Workspace folder (created).
        example: Example name or ``None``.
        n_demos: Number of example demos (the generator's default if ``None``).
        overwrite: Replace an existing ``lieskill.yaml``.
        config: Config to write instead of the example's.
        **gen_kw: Passed to the example generator (``laps``, ``seed`` …).

    Returns:
        The config path.

    Raises:
        InputError: ``lieskill.yaml`` exists and ``overwrite`` is false.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    path = root / CONFIG_FILE
    if path.exists() and not overwrite:
        raise InputError(f"{path}: exists; pass --force to overwrite it")
    cfg = config or example_config(example)
    (root / "sources").mkdir(exist_ok=True)
    if example is not None:
        generate_example(example, root / "sources", n_demos, **gen_kw)
    head = f"# lieskill workspace ({example or 'template'}); schema: `lieskill schema`\n"
    atomic.write_text(path, head + dump_config(cfg))
    return path

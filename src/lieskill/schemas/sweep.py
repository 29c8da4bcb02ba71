"""The sweep file of ``lieskill sweep WS --grid sweep.yaml`` (issue 17).

A sweep varies configuration keys of one skill — its ``model.*`` and ``train.*``
keys (network sizes, objective weights, learning rate, seeds, …) — and trains and
reports every combination (a grid) or a number of random draws::

    skill: approach            # optional when the workspace has one skill
    search: grid               # grid: every combination; random: `samples` draws
    metric: worst_fidelity_ratio
    params:
      train.lr: [0.001, 0.003]             # a list: the values (random: drawn from them)
      model.flow.hidden: [[64, 64], [128, 128]]
      train.seed: {randint: [0, 9]}        # random search only: a range, both ends included
      train.weight_decay: {loguniform: [1.0e-6, 1.0e-3]}

Keys that change the skill's data (``stride``, ``segment``, ``target``) are not sweep
keys: every trial trains on the same segmented demos.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, model_validator

from lieskill.errors import ConfigError
from lieskill.schemas.base import StrictModel
from lieskill.schemas.skill import MAX_SEED
from lieskill.schemas.yaml_io import read_yaml

__all__ = ["MAX_TRIALS", "METRICS", "Range", "SweepFile", "load_sweep"]

#: Most trials one sweep may plan (a grid's product or ``samples``).
MAX_TRIALS = 1000

#: What ``metric`` may rank by (lower is better for each); the report's figures.
METRICS = (
    "worst_fidelity_ratio",
    "fidelity_dtw_ratio",
    "fidelity_frechet_ratio",
    "fidelity_end_ratio",
    "fidelity_duration_ratio",
    "fidelity_end_rot_ratio",
    "val_loss",
)

_KEY = re.compile(r"^(model|train)(\.[a-z_][a-z0-9_]*)+$")


class Range(StrictModel):
    """A random search's range for one key: exactly one of the three, ``[low, high]``.

    Attributes:
        uniform: Uniform in ``[low, high]``.
        loguniform: Log-uniform in ``[low, high]`` (both > 0).
        randint: An integer in ``low..high``, both included.
    """

    uniform: tuple[float, float] | None = None
    loguniform: tuple[float, float] | None = None
    randint: tuple[int, int] | None = None

    @model_validator(mode="after")
    def _one(self) -> Range:
        given = [k for k in ("uniform", "loguniform", "randint") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform, loguniform, randint: [low, high]")
        low, high = getattr(self, given[0])
        if not (math.isfinite(low) and math.isfinite(high)) or low > high:
            raise ValueError(f"{given[0]}: need finite low <= high, got [{low}, {high}]")
        if given[0] == "loguniform" and low <= 0:
            raise ValueError(f"loguniform: low must be > 0, got {low}")
        return self

    @property
    def kind(self) -> str:
        """``uniform``, ``loguniform`` or ``randint``."""
        return next(k for k in ("uniform", "loguniform", "randint") if getattr(self, k) is not None)


class SweepFile(StrictModel):
    """A sweep over one skill's configuration keys.

    Attributes:
        version: File format version (1).
        skill: The skill swept (``null``: the workspace's only skill).
        search: ``grid``: every combination of the listed values; ``random``: ``samples``
            draws (lists are drawn from, ranges sampled), seeded by ``seed``.
        samples: Trials of a random search (not allowed with ``grid``).
        seed: Seed of a random search's draws.
        metric: What the best trial minimises, among the *stable* trials (a trial whose
            report finds the skill unstable is never suggested).
        params: Key path under ``skills.<skill>`` (``model.…`` or ``train.…``) → a list
            of values, or (random search) a :class:`Range`.
    """

    version: Literal[1] = 1
    skill: str | None = Field(None, min_length=1, max_length=100)
    search: Literal["grid", "random"] = "grid"
    samples: int | None = Field(None, ge=1, le=MAX_TRIALS)
    seed: int = Field(0, ge=0, le=MAX_SEED)
    metric: Literal[METRICS] = "worst_fidelity_ratio"  # type: ignore[valid-type]
    params: dict[str, list[Any] | Range] = Field(min_length=1, max_length=32)

    @model_validator(mode="after")
    def _consistent(self) -> SweepFile:
        for key, spec in self.params.items():
            if not _KEY.match(key):
                raise ValueError(
                    f"params: {key!r} is not a sweep key; use a key path under the skill, "
                    "starting with model. or train. (e.g. train.lr, model.flow.hidden)"
                )
            if isinstance(spec, list) and not spec:
                raise ValueError(f"params.{key}: give at least one value")
            if isinstance(spec, list) and len(spec) > MAX_TRIALS:
                raise ValueError(f"params.{key}: at most {MAX_TRIALS} values")
            if isinstance(spec, Range) and self.search == "grid":
                raise ValueError(
                    f"params.{key}: a range ({spec.kind}) needs search: random; a grid takes a list of values"
                )
        if self.search == "grid":
            if self.samples is not None:
                raise ValueError("samples: only with search: random (a grid runs every combination once)")
            n = math.prod(len(v) for v in self.params.values() if isinstance(v, list))
            if n > MAX_TRIALS:
                raise ValueError(f"params: the grid has {n} combinations; at most {MAX_TRIALS}")
        elif self.samples is None:
            raise ValueError("samples: a random search needs the number of trials (samples: N)")
        return self

    def n_trials(self) -> int:
        """How many trials the sweep plans."""
        if self.search == "random":
            assert self.samples is not None
            return self.samples
        return math.prod(len(v) for v in self.params.values() if isinstance(v, list))


def _in_range(loc: tuple[Any, ...]) -> bool:
    """Whether a pydantic error location is inside the :class:`Range` branch of a ``params`` union."""
    return any(isinstance(p, str) and "Range" in p for p in loc)


def load_sweep(path: Path) -> SweepFile:
    """Read and validate a sweep file (bounded YAML, one-line errors naming the file and key).

    Raises:
        ConfigError: Missing or unreadable file, bad YAML, or an invalid key or value.
    """
    from lieskill.schemas.config import format_validation_error

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such sweep file; see `lieskill sweep --help` for its keys")
    data = read_yaml(path, "sweep file")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping (skill, search, params, …)")
    try:
        return SweepFile.model_validate(data)
    except ValidationError as exc:
        mine = [e for e in exc.errors() if not e.get("loc") and e.get("type") == "value_error"]
        if mine:  # the file's own consistency checks: their message names the key
            msg = str(mine[0].get("msg", "")).removeprefix("Value error, ")
            raise ConfigError(f"{path}: {msg}") from None
        errs = exc.errors()
        as_range = {  # params given as a mapping: report the range's error, not "not a list"
            tuple(e["loc"][:2])
            for e in errs
            if e.get("type") == "list_type" and isinstance(e.get("input"), dict)
        }
        ranges = [e for e in errs if _in_range(tuple(e.get("loc", ()))) and tuple(e["loc"][:2]) in as_range]
        if ranges:
            e = ranges[0]
            loc = ".".join(str(p) for p in e.get("loc", ()) if not _in_range((p,)) and p != "list[any]")
            msg = str(e.get("msg", "invalid")).removeprefix("Value error, ")
            if e.get("type") == "extra_forbidden":
                msg = "unknown key; a range is one of uniform, loguniform, randint: [low, high]"
            raise ConfigError(f"{path}: {loc}: {msg}") from None
        raise ConfigError(format_validation_error(exc, str(path))) from None

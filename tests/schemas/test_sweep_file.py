"""The sweep file: what a grid and a random search accept, one-line errors naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from lieskill.errors import ConfigError
from lieskill.schemas.sweep import MAX_TRIALS, SweepFile, load_sweep


def _write(tmp_path: Path, data: object) -> Path:
    p = tmp_path / "sweep.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_grid_and_random_files(tmp_path: Path) -> None:
    grid = load_sweep(
        _write(tmp_path, {"params": {"train.lr": [0.001, 0.003], "model.flow.hidden": [[8], [16]]}})
    )
    assert grid.search == "grid" and grid.n_trials() == 4 and grid.metric == "worst_fidelity_ratio"
    rnd = load_sweep(
        _write(
            tmp_path,
            {
                "skill": "approach",
                "search": "random",
                "samples": 5,
                "seed": 3,
                "metric": "fidelity_dtw_ratio",
                "params": {"train.seed": {"randint": [0, 9]}, "train.lr": {"loguniform": [1e-4, 1e-2]}},
            },
        )
    )
    assert rnd.n_trials() == 5 and rnd.params["train.seed"].kind == "randint"  # type: ignore[union-attr]


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"params": {"train.lr": {"uniform": [0.1, 0.2]}}},
            "params.train.lr: a range (uniform) needs search: random",
        ),
        (
            {"params": {"stride": [1, 2]}},
            "params: 'stride' is not a sweep key; use a key path under the skill",
        ),
        (
            {"search": "random", "params": {"train.lr": [1]}},
            "samples: a random search needs the number of trials",
        ),
        ({"samples": 3, "params": {"train.lr": [1]}}, "samples: only with search: random"),
        ({"params": {"train.lr": []}}, "params.train.lr: give at least one value"),
        ({"params": {}}, "params"),
        ({"metric": "speed", "params": {"train.lr": [1]}}, "metric: "),
        ({"params": {"train.lr": [1]}, "grid": 1}, "grid: unknown key"),
        (
            {"search": "random", "samples": 2, "params": {"train.lr": {"loguniform": [0, 1]}}},
            "loguniform: low must be > 0",
        ),
        (
            {"search": "random", "samples": 2, "params": {"train.lr": {"uniform": [2, 1]}}},
            "need finite low <= high",
        ),
        (
            {"search": "random", "samples": 2, "params": {"train.lr": {"normal": [0, 1]}}},
            "params.train.lr.normal: unknown key; a range is one of uniform, loguniform, randint",
        ),
        (
            {"params": {f"train.k{i}": list(range(10)) for i in range(4)}},
            f"the grid has 10000 combinations; at most {MAX_TRIALS}",
        ),
    ],
)
def test_bad_sweep_file_is_one_line(tmp_path: Path, data: dict[str, object], message: str) -> None:
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and message in text and "\n" not in text


def test_missing_or_non_mapping_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such sweep file"):
        load_sweep(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="the top level must be a mapping"):
        load_sweep(_write(tmp_path, [1, 2]))


def test_range_needs_exactly_one_kind() -> None:
    with pytest.raises(ValueError, match="exactly one of uniform, loguniform, randint"):
        SweepFile.model_validate(
            {"search": "random", "samples": 1, "params": {"train.lr": {"uniform": [1, 2], "randint": [1, 2]}}}
        )

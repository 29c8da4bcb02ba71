"""Workspace config: examples validate, bad keys/values name the key path and allowed values."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from lieskill.errors import ConfigError
from lieskill.pipeline.examples import example_config
from lieskill.schemas.config import config_schema, dump_config, load_config, parse_config


@pytest.mark.parametrize("example", [None, "swipe", "door"])
def test_example_configs_round_trip(example: str | None, tmp_path: Path) -> None:
    cfg = example_config(example)
    path = tmp_path / "lieskill.yaml"
    path.write_text(dump_config(cfg))
    assert load_config(path) == cfg


def _base() -> dict[str, object]:
    return {"skills": [{"name": "a"}]}


def test_unknown_key_names_its_path() -> None:
    data = _base()
    data["skills"] = [{"name": "a", "trian": {"lr": 1.0}}]
    with pytest.raises(ConfigError, match=r"skills\[0\]\.trian: unknown key"):
        parse_config(data)


def test_bad_literal_lists_allowed_values() -> None:
    data = _base()
    data["skills"] = [{"name": "a", "model": {"primitive": {"kind": "spiral"}}}]
    with pytest.raises(ConfigError) as exc:
        parse_config(data)
    msg = str(exc.value)
    assert "skills[0].model.primitive.kind" in msg
    assert '"spiral"' in msg
    assert "'limit_cycle'" in msg and "'tanh'" in msg
    assert "\n" not in msg


def test_bad_number_names_bound() -> None:
    data = _base()
    data["skills"] = [{"name": "a", "train": {"lr": -1}}]
    with pytest.raises(ConfigError, match=r"skills\[0\]\.train\.lr: .*got -1; allowed: > 0"):
        parse_config(data)


def test_lr_schedule_validated() -> None:
    data = _base()
    data["skills"] = [{"name": "a", "train": {"lr_schedule": "cosine", "lr_final_factor": 0.05}}]
    cfg = parse_config(data)
    assert cfg.skills[0].train.lr_schedule == "cosine"
    data["skills"] = [{"name": "a", "train": {"lr_schedule": "linear"}}]
    with pytest.raises(ConfigError, match=r"skills\[0\]\.train\.lr_schedule"):
        parse_config(data)
    data["skills"] = [{"name": "a", "train": {"lr_final_factor": 0}}]
    with pytest.raises(ConfigError, match=r"skills\[0\]\.train\.lr_final_factor"):
        parse_config(data)


def test_even_window_rejected() -> None:
    data = _base()
    data["prepare"] = {"window": 24}
    with pytest.raises(ConfigError, match=r"prepare: .*window must be odd"):
        parse_config(data)


def test_ingest_options_are_embedded() -> None:
    data = _base()
    data["sources"] = {"ingest": {"format": "bagfile"}}
    with pytest.raises(ConfigError, match=r"sources\.ingest\.format: .*'rosbag'"):
        parse_config(data)


def test_task_with_unknown_skill() -> None:
    data = _base()
    data["tasks"] = [{"name": "t", "skills": ["a", "b"]}]
    with pytest.raises(ConfigError, match="unknown skills"):
        parse_config(data)


def test_yaml_errors_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="lieskill init"):
        load_config(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("skills: [\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    bad.write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(ConfigError, match="mapping"):
        load_config(bad)


def test_schema_is_json() -> None:
    schema = config_schema()
    text = json.dumps(schema)
    assert "SkillConfig" in text and "IngestOptions" in text and "TrainConfig" in text

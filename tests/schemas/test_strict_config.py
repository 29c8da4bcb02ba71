"""Config values are numbers of the right kind and range (issue 11, item 10).

``epochs: true``, ``lr: .inf`` and ``threads: 100000`` used to be accepted: pydantic's
lax mode reads a boolean as 1 and no float field refused infinity. The rules live
on the shared base model, so every section (and fields added later) follows them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from lieskill.errors import ConfigError
from lieskill.schemas.base import StrictModel, accepts_bool
from lieskill.schemas.config import load_config, parse_config
from lieskill.schemas.ingest import IngestOptions


def _skill(**extra: Any) -> dict[str, Any]:
    return {"skills": [{"name": "a", **extra}]}


def _error(data: dict[str, Any]) -> str:
    with pytest.raises(ConfigError) as exc:
        parse_config(data)
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


YAML_CASES = [
    ("train:\n      epochs: true", r"skills\[0\]\.train\.epochs: a boolean is not a number.*"
     r"got true; allowed: a finite number >= 1 and <= 1000000"),
    ("train:\n      lr: .inf", r"skills\[0\]\.train\.lr: Input should be a finite number .*"
     r"allowed: a finite number > 0\.0 and <= 1\.0"),
    ("train:\n      lr: .nan", r"skills\[0\]\.train\.lr: Input should be a finite number"),
    ("train:\n      threads: 100000", r"skills\[0\]\.train\.threads: .*got 100000; "
     r"allowed: >= 1 and <= 256"),
    ("train:\n      batch_size: 10000000000", r"train\.batch_size: .*allowed: >= 1 and <= 1048576"),
    ("train:\n      seed: -1", r"train\.seed: .*allowed: >= 0 and <= 4294967295"),
    ("train:\n      max_seconds: .inf", r"train\.max_seconds: Input should be a finite number"),
    ("model:\n      flow:\n        hidden: [20000, 20000]",
     r"model\.flow\.hidden\[0\]: .*got 20000; allowed: >= 1 and <= 4096"),
    ("model:\n      flow:\n        hidden: [64, false]", r"model\.flow\.hidden: a boolean is not"),
    ("model:\n      flow:\n        hidden: [8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8]",
     r"model\.flow\.hidden: .*at most 16 items"),
    ("model:\n      primitive:\n        omega_hidden: [0]", r"primitive\.omega_hidden\[0\]: .*>= 1"),
    ("model:\n      length_scale: -1", r"model\.length_scale: .*got -1; allowed: > 0"),
    ("model:\n      primitive:\n        eps: .inf", r"primitive\.eps: Input should be a finite"),
    ("model:\n      constraint:\n        box: {half_width: [0.5, 0, 0.5]}",
     r"box\.half_width\[1\]: .*allowed: > 0"),
    ("target: {kind: given, pose: [0, 0, .nan, 0, 0, 0, 1]}", r"target\.pose\[2\]: .*finite"),
    ("stride: true", r"skills\[0\]\.stride: a boolean is not a number"),
]  # fmt: skip


@pytest.mark.parametrize(("text", "pattern"), YAML_CASES)
def test_bad_numbers_in_lieskill_yaml_name_the_key_and_range(tmp_path: Path, text, pattern):
    path = tmp_path / "lieskill.yaml"
    path.write_text(f"skills:\n  - name: a\n    {text}\n")
    with pytest.raises(ConfigError, match=pattern) as exc:
        load_config(path)
    assert str(exc.value).startswith(str(path)) and "\n" not in str(exc.value)


def test_sections_outside_skills_follow_the_same_rules():
    assert "sources.ingest.fps: a boolean" in _error({**_skill(), "sources": {"ingest": {"fps": True}}})
    msg = _error({**_skill(), "sources": {"ingest": {"fps": 100_000_000}}})
    assert "sources.ingest.fps" in msg and "allowed: > 0 and <= 10000" in msg
    msg = _error({**_skill(), "sources": {"ingest": {"gap_s": float("inf")}}})
    assert "sources.ingest.gap_s: Input should be a finite number" in msg
    assert "prepare.window" in _error({**_skill(), "prepare": {"window": 10**9 + 1}})
    msg = _error({**_skill(), "package": {"switch_tolerance": {"a": True}}})
    assert "package.switch_tolerance: a boolean is not a number" in msg
    assert "switch_tolerance" in _error({**_skill(), "package": {"switch_tolerance": -0.1}})
    assert "report.n_random: a boolean" in _error({**_skill(), "report": {"n_random": True}})
    # a negative seed reached numpy's default_rng (ValueError, exit 70) in the report stage
    assert "report.seed: " in _error({**_skill(), "report": {"seed": -1}})
    msg = _error({**_skill(), "report": {"n_random": 10**9}})
    assert "report.n_random" in msg and "allowed: >= 1 and <= 1000000" in msg


def test_a_number_is_not_a_boolean():
    msg = _error({**_skill(), "prepare": {"gripper": 1}})
    assert "prepare.gripper: a number is not a boolean here" in msg and "allowed: true, false" in msg
    with pytest.raises(ConfigError, match=r"report\.enabled: a number is not a boolean"):
        parse_config({**_skill(), "report": {"enabled": 0}})


def test_valid_values_still_pass_and_strings_of_numbers_stay_numbers(tmp_path: Path):
    # PyYAML reads 1e-4 as the string "1e-4" (YAML 1.1 needs a dot): it must stay accepted
    path = tmp_path / "lieskill.yaml"
    path.write_text(
        "skills:\n  - name: a\n    train: {lr: 1e-4, epochs: 3, threads: 256, max_seconds: 60}\n"
        "    model: {length_scale: 0.1, flow: {hidden: [4096]}}\n"
        "prepare: {gripper: false}\n"
    )
    cfg = load_config(path)
    assert cfg.skills[0].train.lr == pytest.approx(1e-4) and cfg.skills[0].train.threads == 256
    assert cfg.skills[0].model.length_scale == pytest.approx(0.1)
    assert cfg.prepare.gripper is False


def test_the_rules_hold_for_every_model_on_the_base():
    class Later(StrictModel):  # a section added later inherits the rules
        steps: int = 1
        rate: float = 1.0
        flag: bool = False

    for bad in ({"steps": True}, {"rate": float("inf")}, {"rate": False}, {"flag": 2}):
        with pytest.raises(ValueError):
            Later.model_validate(bad)
    assert Later.model_validate({"steps": "3", "flag": True}).steps == 3
    with pytest.raises(ValueError, match="a boolean is not a number"):
        IngestOptions.model_validate({"min_frames": True})
    assert accepts_bool(bool | None) and accepts_bool(Any) and not accepts_bool(tuple[float, ...])

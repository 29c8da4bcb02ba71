"""Reading ``lieskill.yaml`` is bounded and every bad file is one ConfigError (issue 11, items 8, 9).

The crafted files are generated here: a billion-laughs document (9 anchors, each a
list of nine aliases of the previous one: 9⁹ ≈ 3.9·10⁸ values once expanded, a few
hundred bytes on disk), recursive and deeply nested documents, an oversized file,
binary bytes, a FIFO and an integer literal Python refuses to parse.
"""

from __future__ import annotations

import os
import tracemalloc
from pathlib import Path

import pytest
import yaml

from lieskill.errors import ConfigError
from lieskill.schemas.config import load_config
from lieskill.schemas.yaml_io import MAX_ALIAS_EXPANSION, MAX_YAML_BYTES, load_yaml

VALID = "skills:\n  - name: a\n"


def billion_laughs(levels: int = 9, width: int = 9) -> str:
    lines = ['a0: &a0 "lol"']
    for k in range(1, levels + 1):
        items = ", ".join([f"*a{k - 1}"] * width)
        lines.append(f"a{k}: &a{k} [{items}]")
    return "\n".join(lines) + "\n"


def test_billion_laughs_is_refused_before_anything_is_expanded(tmp_path: Path):
    path = tmp_path / "lieskill.yaml"
    path.write_text(VALID + billion_laughs())
    assert path.stat().st_size < 1000
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=r"lieskill.yaml: YAML aliases expand the document"):
            load_config(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20 * 2**20  # nothing expanded: a few MB at most


def test_moderate_aliases_still_work(tmp_path: Path):
    path = tmp_path / "lieskill.yaml"
    path.write_text(
        "skills:\n"
        "  - name: a\n"
        "    train: &train {epochs: 3, lr: 0.001}\n"
        "    model: &model {flow: {hidden: [32, 32]}}\n"
        "  - {name: b, train: *train, model: *model}\n"
    )
    cfg = load_config(path)
    assert cfg.skills[1].train.epochs == 3 and cfg.skills[1].model.flow.hidden == [32, 32]
    # aliases may add up to MAX_ALIAS_EXPANSION nodes
    assert load_yaml(billion_laughs(levels=3, width=9), "x")["a3"][0][0] == ["lol"] * 9
    assert 9**3 < MAX_ALIAS_EXPANSION < 9**5
    with pytest.raises(ConfigError, match="aliases expand"):
        load_yaml(billion_laughs(levels=5, width=9), "x")


def test_recursive_alias_is_refused(tmp_path: Path):
    path = tmp_path / "lieskill.yaml"
    path.write_text(VALID + "loop: &loop [1, *loop]\n")
    with pytest.raises(ConfigError, match=r"lieskill.yaml: a YAML alias refers to a node that contains it"):
        load_config(path)


@pytest.mark.parametrize("depth", [100, 5000])
def test_deep_nesting_is_refused(tmp_path: Path, depth: int):
    path = tmp_path / "lieskill.yaml"
    path.write_text(VALID + "deep: " + "[" * depth + "]" * depth + "\n")
    with pytest.raises(ConfigError, match=r"lieskill.yaml: YAML nested more than 64 levels deep"):
        load_config(path)


def test_oversized_file_is_refused(tmp_path: Path):
    path = tmp_path / "lieskill.yaml"
    path.write_text(VALID + ("# padding\n" * (MAX_YAML_BYTES // 10 + 1)))
    with pytest.raises(ConfigError, match=r"lieskill.yaml: the workspace config is \d+ bytes, more than"):
        load_config(path)


def test_binary_config_is_one_config_error_naming_the_file(tmp_path: Path):
    path = tmp_path / "lieskill.yaml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe\x00\x01")
    with pytest.raises(ConfigError, match=r"lieskill.yaml: the workspace config is not UTF-8 text"):
        load_config(path)
    path.write_bytes(b"skills: [\x00\x01\x02]\n")  # UTF-8, but control characters
    with pytest.raises(ConfigError, match=r"lieskill.yaml: not valid YAML"):
        load_config(path)


def test_unparsable_values_and_unsafe_tags_are_config_errors(tmp_path: Path):
    path = tmp_path / "lieskill.yaml"
    path.write_text(VALID + "    train: {epochs: 1" + "0" * 5000 + "}\n")
    with pytest.raises(ConfigError, match=r"lieskill.yaml: a YAML value cannot be read"):
        load_config(path)
    path.write_text(VALID + "x: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ConfigError, match=r"lieskill.yaml: not valid YAML"):
        load_config(path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_is_refused_without_blocking(tmp_path: Path):
    path = tmp_path / "lieskill.yaml"
    os.mkfifo(path)
    with pytest.raises(ConfigError, match=r"lieskill.yaml: the workspace config is not a regular file"):
        load_config(path)


def test_load_yaml_matches_safe_load_on_ordinary_documents():
    text = "a: [1, 2.5, {b: c}]\nd: &x {e: 1}\nf: *x\ng: 1e-4\n"
    assert load_yaml(text, "x") == yaml.safe_load(text)
    assert load_yaml("", "x") is None

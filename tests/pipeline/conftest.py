"""A small door workspace and a stand-in train stage for the pipeline tests."""

from __future__ import annotations

import hashlib
import shutil
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml

from lieskill.pipeline import atomic_dir
from lieskill.pipeline.examples import init_workspace
from lieskill.stages.trained import TrainSummary


@pytest.fixture(scope="session")
def door_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("door_ws")
    init_workspace(root, "door", n_demos=3)
    # these runner tests use a stand-in train stage: no report or artifact of it
    cfg = root / "lieskill.yaml"
    data = yaml.safe_load(cfg.read_text())
    data["report"] = {"enabled": False}
    data["package"] = {"enabled": False}
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    return root


@pytest.fixture
def door_ws(door_template: Path, tmp_path: Path) -> Path:
    root = tmp_path / "ws"
    shutil.copytree(door_template, root)
    return root


@pytest.fixture
def fake_train(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Replace ``lieskill.stages.train`` by a deterministic stand-in; returns the trained names."""
    calls: list[str] = []

    def train_skill(
        data: Any, model: Any, train: Any, out_dir: Path, progress: Any = None, resume: bool = True
    ) -> types.SimpleNamespace:
        calls.append(data.name)
        h = hashlib.sha256(data.states.tobytes() + model.model_dump_json().encode())
        h.update(train.model_dump_json().encode())
        with atomic_dir(out_dir) as tmp:
            (tmp / "model.safetensors").write_bytes(h.digest())
        return types.SimpleNamespace(summary=TrainSummary(skill=data.name), warnings=[])  # a TrainResult's

    mod = types.ModuleType("lieskill.stages.train")
    mod.train_skill = train_skill  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "lieskill.stages.train", mod)
    return calls

"""Fixtures of the train stage tests."""

from __future__ import annotations

import pytest
from train_data import r2_skill

from lieskill.schemas.skill import FlowConfig, ModelConfig, PrimitiveConfig, TrainConfig
from lieskill.stages.skilldata import SkillData


@pytest.fixture
def r2_data() -> SkillData:
    return r2_skill()


@pytest.fixture
def tiny_model() -> ModelConfig:
    return ModelConfig(
        group="r2",
        flow=FlowConfig(hidden=[16, 16], steps=2),
        primitive=PrimitiveConfig(kind="tanh", hidden=[8]),
    )


@pytest.fixture
def tiny_train() -> TrainConfig:
    return TrainConfig(
        epochs=6, batch_size=32, lr=3e-2, patience=50, checkpoint_every=2, threads=1, epoch_samples=None,
        candidates=[],
    )

"""The train stage: fit a skill's stable vector field to its demonstrations (thesis Algorithm 1).

- :func:`build_field_spec`: layout, normalisation, constraint and cycle plane from the data.
- :func:`train_skill`: seeded, deterministic, resumable training; atomic outputs.
- :func:`load_trained`: read the outputs back.
"""

from lieskill.stages.train.loop import (
    CandidateJob,
    CandidateMap,
    EpochMetrics,
    TrainResult,
    load_trained,
    run_key,
    split_demos,
    train_candidate,
    train_skill,
)
from lieskill.stages.train.spec import build_field_spec

__all__ = [
    "CandidateJob",
    "CandidateMap",
    "EpochMetrics",
    "TrainResult",
    "build_field_spec",
    "load_trained",
    "run_key",
    "split_demos",
    "train_candidate",
    "train_skill",
]

"""Load a packaged skill or task and run it, with torch and NumPy alone.

Nothing of the training, ingest, pipeline or report stack is imported here
(DESIGN "Layout": ``runtime → skill → lie``); the manifest is read with plain
``json``. ::

    from lieskill.runtime import load_skill
    skill = load_skill("artifacts/swipe.lieskill")     # verifies every hash first
    twist, grip = skill.velocity([0.4, 0.0, 0.3, 0, 0, 0, 1])
    path = skill.rollout([0.4, 0.0, 0.3, 0, 0, 0, 1], dt=0.01, steps=500).desired
    moved = skill.retarget([0.5, 0.2, 0.1])            # a new target frame (z up, x away)
"""

from __future__ import annotations

from lieskill.runtime.artifact import ARTIFACT_SUFFIX, SUPPORTED_SCHEMA_VERSIONS, ArtifactFiles, read_artifact
from lieskill.runtime.loader import load, load_skill, load_task
from lieskill.runtime.skill import (
    DEFAULT_VELOCITY_LIMITS,
    Rollout,
    Skill,
    Velocity,
    VelocityLimits,
    operator_frame,
)
from lieskill.runtime.task import Task, TaskRollout

__all__ = [
    "ARTIFACT_SUFFIX",
    "DEFAULT_VELOCITY_LIMITS",
    "SUPPORTED_SCHEMA_VERSIONS",
    "ArtifactFiles",
    "Rollout",
    "Skill",
    "Task",
    "TaskRollout",
    "Velocity",
    "VelocityLimits",
    "load",
    "load_skill",
    "load_task",
    "operator_frame",
    "read_artifact",
]

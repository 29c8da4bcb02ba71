"""The stable vector field: constraints, flows, primitives, pullback, rollout.

``skill`` knows no files, stages or pipeline; it depends on :mod:`lieskill.lie` only.
"""

from lieskill.skill.constraints import Constraint, WorkspaceBox, make_constraint
from lieskill.skill.field import FieldSpec, StableVectorField
from lieskill.skill.flow import EulerFlow
from lieskill.skill.layout import Block, ChartLayout, layout_for_group
from lieskill.skill.primitives import (
    CyclePlane,
    LimitCyclePrimitive,
    LinearPrimitive,
    TanhPrimitive,
    fit_cycle_plane,
)
from lieskill.skill.ramp import StartRamp
from lieskill.skill.rollout import GroupField, RolloutResult

__all__ = [
    "Block",
    "ChartLayout",
    "Constraint",
    "CyclePlane",
    "EulerFlow",
    "FieldSpec",
    "GroupField",
    "LimitCyclePrimitive",
    "LinearPrimitive",
    "RolloutResult",
    "StableVectorField",
    "StartRamp",
    "TanhPrimitive",
    "WorkspaceBox",
    "fit_cycle_plane",
    "layout_for_group",
    "make_constraint",
]

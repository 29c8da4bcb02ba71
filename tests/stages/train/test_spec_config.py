"""The configuration's model section is the one model description: field_spec() carries it whole."""

from __future__ import annotations

from lieskill.schemas.skill import ModelConfig
from lieskill.skill import ChartLayout, StableVectorField
from lieskill.skill.flow import LIPSCHITZ_SHARE
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import build_field_spec
from lieskill.stages.train.spec import field_spec


def _layout() -> ChartLayout:
    return ChartLayout.from_kinds([("pos", 2)])


def test_default_config_gives_the_configs_defaults() -> None:
    model = ModelConfig(group="r2")
    spec = field_spec(model, _layout(), [0.5, 0.5], rate=2.0)
    assert spec.constraint == {"kind": model.constraint.kind, "delta": model.constraint.delta, "box": None}
    assert (spec.hidden, spec.activation, spec.steps, spec.kappa) == (
        list(model.flow.hidden),
        model.flow.activation,
        model.flow.steps,
        model.flow.kappa,
    )
    prim = model.primitive
    assert (spec.primitive, spec.prim_hidden, spec.omega_hidden, spec.prim_activation) == (
        prim.kind,
        list(prim.hidden),
        list(prim.omega_hidden),
        prim.activation,
    )
    assert (spec.eps, spec.speed_bound, spec.rate, spec.lipschitz_share) == (
        prim.eps,
        prim.speed_bound,
        2.0,
        LIPSCHITZ_SHARE,
    )
    assert spec.start_ramp == 0.0  # auto: fitted after training


def test_every_setting_reaches_the_spec() -> None:
    model = ModelConfig.model_validate(
        {
            "group": "r2",
            "start_ramp": 0.4,
            "constraint": {"kind": "poly", "delta": 7},
            "flow": {"hidden": [24, 12], "activation": "tanh", "steps": 3, "kappa": 0.9},
            "primitive": {"kind": "tanh", "hidden": [8], "activation": "elu", "eps": 0.2, "speed_bound": 2.0},
        }
    )
    spec = field_spec(model, _layout(), [0.5, 0.5])
    assert spec.constraint["kind"] == "poly" and spec.constraint["delta"] == 7
    assert (spec.hidden, spec.activation, spec.steps, spec.kappa) == ([24, 12], "tanh", 3, 0.9)
    assert (spec.prim_hidden, spec.prim_activation, spec.eps, spec.speed_bound) == ([8], "elu", 0.2, 2.0)
    assert spec.start_ramp == 0.4
    net = StableVectorField(spec)
    assert net.flow.steps == 3 and net.ramp.tau == 0.4


def test_build_field_spec_is_field_spec_with_the_datas_scale(r2_data: SkillData) -> None:
    model = ModelConfig(group="r2")
    spec = build_field_spec(r2_data, model)
    again = field_spec(model, _layout(), spec.scale, rate=spec.rate)
    assert again == spec


def test_the_turn_is_on_by_default_where_the_chart_is_one_block() -> None:
    """rotation: auto turns on R^n and SO(3) charts, not on SE(3) / SE(3)xR; true / false decide."""
    se3 = ChartLayout.from_kinds([("pos", 3), ("rot", 3)])
    assert field_spec(ModelConfig(group="r2"), _layout(), [0.5, 0.5], rate=1.0).rotation is True
    assert field_spec(ModelConfig(group="se3"), se3, [0.5] * 3 + [1.0] * 3, rate=1.0).rotation is False
    on = ModelConfig.model_validate({"group": "se3", "primitive": {"rotation": True}})
    assert field_spec(on, se3, [0.5] * 3 + [1.0] * 3, rate=1.0).rotation is True
    off = ModelConfig.model_validate({"group": "r2", "primitive": {"rotation": False}})
    assert field_spec(off, _layout(), [0.5, 0.5], rate=1.0).rotation is False
    cycle = ModelConfig.model_validate({"group": "r2", "primitive": {"kind": "linear", "rotation": True}})
    assert field_spec(cycle, _layout(), [0.5, 0.5], rate=1.0).rotation is False

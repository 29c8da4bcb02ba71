"""FieldSpec: plain data with no defaults of its own, saved and loaded by one class."""

from __future__ import annotations

import dataclasses

import pytest

from conftest import make_spec
from lieskill.errors import ModelError
from lieskill.skill import FieldSpec, StableVectorField
from lieskill.skill.field import LEGACY_KEYS


def test_a_spec_has_no_defaults_of_its_own() -> None:
    """Every model choice must come from the configuration (one set of defaults)."""
    with_default = [
        f.name
        for f in dataclasses.fields(FieldSpec)
        if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    ]
    assert with_default == []


def test_round_trip_for_every_primitive() -> None:
    for primitive in ("linear", "tanh", "limit_cycle"):
        spec = make_spec("se3", "lieflows", primitive, start_ramp=0.2)
        assert FieldSpec.from_dict(spec.to_dict()) == spec


def test_an_old_file_without_the_later_keys_loads_with_their_old_values() -> None:
    d = make_spec("r2", "poly", "tanh", rate=2.0, speed_bound=2.0).to_dict()
    for key in LEGACY_KEYS:
        d.pop(key, None)
    old = FieldSpec.from_dict(d)
    assert (old.rate, old.speed_bound, old.start_ramp, old.rotation) == (1.0, 3.0, 0.0, False)
    prim = StableVectorField(old).primitive  # builds, as those versions built it: no turn
    assert getattr(prim, "skew_net", None) is None


def test_a_turning_primitive_is_saved_and_one_without_writes_no_key() -> None:
    spec = make_spec("r2", "lieflows", "tanh")
    assert spec.rotation and spec.to_dict()["rotation"] is True
    assert "rotation" not in make_spec("r2", "lieflows", "tanh", rotation=False).to_dict()


def test_a_missing_key_every_version_wrote_is_refused_by_name() -> None:
    d = make_spec("r2", "poly", "tanh").to_dict()
    del d["hidden"]
    with pytest.raises(ModelError, match=r"missing keys \['hidden'\]"):
        FieldSpec.from_dict(d)


def test_an_unknown_key_is_refused_by_name() -> None:
    d = make_spec("r2", "poly", "tanh").to_dict()
    d["depth"] = 3
    with pytest.raises(ModelError, match=r"unknown field spec keys \['depth'\]"):
        FieldSpec.from_dict(d)

from __future__ import annotations

import pytest

import lieskill.lie as lie
from lieskill.lie import SE3, SO3, ProductGroup, Rn, group_from_spec


@pytest.mark.parametrize(
    ("spec", "kw", "name", "dim", "rep_dim"),
    [
        ("se3", {}, "se3", 6, 7),
        ("SE3", {"chart": "se3"}, "se3", 6, 7),
        ("so3", {}, "so3", 3, 4),
        ("r2", {}, "r2", 2, 2),
        ("r3", {}, "r3", 3, 3),
        ("rn", {"n": 5}, "r5", 5, 5),
        ("se3xr", {}, "se3xr1", 7, 8),
        ("se3xr", {"k": 2}, "se3xr2", 8, 9),
        ("se3xr1", {}, "se3xr1", 7, 8),
        ("se3xr2", {"chart": "se3"}, "se3xr2", 8, 9),
    ],
)
def test_group_from_spec(spec: str, kw: dict[str, object], name: str, dim: int, rep_dim: int) -> None:
    G = group_from_spec(spec, **kw)
    assert (G.name, G.dim, G.rep_dim) == (name, dim, rep_dim)
    # the name round-trips
    again = group_from_spec(G.name, **({"chart": kw["chart"]} if "chart" in kw else {}))
    assert (again.name, again.dim, type(again)) == (G.name, G.dim, type(G))


def test_spec_types_and_charts() -> None:
    assert isinstance(group_from_spec("so3"), SO3)
    assert isinstance(group_from_spec("r3"), Rn)
    se3 = group_from_spec("se3", chart="se3")
    assert isinstance(se3, SE3) and se3.chart == "se3"
    prod = group_from_spec("se3xr2", chart="se3")
    assert isinstance(prod, ProductGroup)
    assert isinstance(prod.factors[0], SE3) and prod.factors[0].chart == "se3"
    assert isinstance(group_from_spec("se3"), SE3) and group_from_spec("se3").chart == "decoupled"  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("spec", "kw", "match"),
    [
        ("se2", {}, "unknown Lie group spec"),
        ("rn", {}, "needs n="),
        ("r3", {"n": 2}, "conflicts"),
        ("se3xr2", {"k": 3}, "conflicts"),
        ("se3xr", {"k": 0}, "k >= 1"),
        ("so3", {"chart": "se3"}, "does not take"),
        ("se3", {"k": 1}, "does not take"),
        ("se3", {"chart": "euler"}, "unknown SE3 chart"),
        ("r0", {}, "n >= 1"),
    ],
)
def test_bad_specs(spec: str, kw: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        group_from_spec(spec, **kw)


def test_exports() -> None:
    for name in lie.__all__:
        assert hasattr(lie, name), name
    for name in ("quat_multiply", "quat_slerp", "matrix_to_quat", "se3_rk", "LieGroup"):
        assert name in lie.__all__

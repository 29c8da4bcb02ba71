"""Batched torch Lie groups (SO3, SE3, Rⁿ, products) and charts at a target.

See :class:`lieskill.lie.base.LieGroup` for the interface and conventions, and
DESIGN.md "The method" 1 for the charts.
"""

from __future__ import annotations

import re
from typing import Any

from lieskill.lie.base import LieGroup, matvec
from lieskill.lie.product import ProductGroup, se3_rk
from lieskill.lie.quaternion import (
    matrix_to_quat,
    quat_conjugate,
    quat_continuous,
    quat_identity,
    quat_multiply,
    quat_normalize,
    quat_positive,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
)
from lieskill.lie.rn import Rn
from lieskill.lie.se3 import SE3, SE3_CHARTS
from lieskill.lie.so3 import SO3

__all__ = [
    "SE3",
    "SE3_CHARTS",
    "SO3",
    "LieGroup",
    "ProductGroup",
    "Rn",
    "group_from_spec",
    "matrix_to_quat",
    "matvec",
    "quat_conjugate",
    "quat_continuous",
    "quat_identity",
    "quat_multiply",
    "quat_normalize",
    "quat_positive",
    "quat_rotate",
    "quat_slerp",
    "quat_to_matrix",
    "se3_rk",
]

_SPECS = "'se3', 'se3xr' (k=…), 'se3xr<k>', 'so3', 'r<n>', 'rn' (n=…)"


def group_from_spec(name: str, **kw: Any) -> LieGroup:
    """Build a group from its spec name (the inverse of ``LieGroup.name``).

    Accepted (case-insensitive): ``"se3"`` (``chart=``), ``"se3xr"`` with
    ``k=`` (default 1) or ``"se3xr<k>"`` (``chart=``), ``"so3"``, ``"r<n>"``
    (e.g. ``"r2"``, ``"r3"``) and ``"rn"`` with ``n=``.

    Args:
        name: Spec name.
        **kw: ``chart`` for SE3-based groups, ``k`` for ``"se3xr"``, ``n`` for ``"rn"``.

    Returns:
        The group.

    Raises:
        ValueError: If the name or a keyword is unknown or inconsistent.
    """
    spec = name.strip().lower()
    allowed: set[str]
    if spec == "se3":
        allowed = {"chart"}
    elif re.fullmatch(r"se3xr\d*", spec):
        allowed = {"chart", "k"}
    elif spec == "so3":
        allowed = set()
    elif spec == "rn" or re.fullmatch(r"r\d+", spec):
        allowed = {"n"}
    else:
        raise ValueError(f"unknown Lie group spec {name!r}; use one of {_SPECS}")
    extra = set(kw) - allowed
    if extra:
        raise ValueError(
            f"group spec {name!r} does not take {sorted(extra)}; allowed: {sorted(allowed)}"
        )
    chart = str(kw.get("chart", "decoupled"))
    if spec == "se3":
        return SE3(chart=chart)
    if spec == "so3":
        return SO3()
    if spec.startswith("se3xr"):
        digits = spec[len("se3xr") :]
        k = int(kw.get("k", int(digits) if digits else 1))
        if digits and k != int(digits):
            raise ValueError(f"group spec {name!r} conflicts with k={k}")
        if k < 1:
            raise ValueError(f"group spec {name!r} needs k >= 1, got k={k}")
        return se3_rk(k, chart=chart)
    digits = spec[1:]
    if digits == "n":
        if "n" not in kw:
            raise ValueError("group spec 'rn' needs n=<dimension>, e.g. group_from_spec('rn', n=2)")
        n = int(kw["n"])
    else:
        n = int(kw.get("n", int(digits)))
        if n != int(digits):
            raise ValueError(f"group spec {name!r} conflicts with n={n}")
    return Rn(n)

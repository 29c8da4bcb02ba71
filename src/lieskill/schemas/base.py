"""The base of every configuration model: unknown keys, booleans for numbers and inf/NaN refused.

Every section of ``lieskill.yaml`` (and of a skill's recorded configuration)
derives from :class:`StrictModel`, so the rules hold for fields added later too:

* unknown keys are errors (``extra="forbid"``) and models are immutable;
* floats must be finite (``allow_inf_nan=False``): ``lr: .inf`` or ``eps: .nan``
  is refused, in nested tuples and lists as well;
* a boolean is never a number: pydantic's lax mode turns ``epochs: true`` into
  ``1``; here a boolean given to a field (or list/tuple/dict item) that cannot
  hold one is refused with the error type ``bool_for_number``, and a number given
  to a boolean field (``enabled: 0``) with ``number_for_bool``.

Numbers written as strings stay accepted (PyYAML reads ``1e-4`` as the string
``"1e-4"``, YAML 1.1 needs a dot for a float).
"""

from __future__ import annotations

import types
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import annotated_types
from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator
from pydantic.fields import FieldInfo
from pydantic_core import PydanticCustomError

__all__ = ["StrictModel", "accepts_bool", "allowed_range"]


def accepts_bool(annotation: Any) -> bool:
    """Whether a field annotation can hold a boolean anywhere (itself or as an item).

    Args:
        annotation: A type annotation (possibly ``Annotated``, a union, a container).

    Returns:
        ``True`` for ``bool``, ``Any``, ``object`` and annotations containing them,
        and for literals with a boolean member.
    """
    if annotation is bool or annotation is Any or annotation is object:
        return True
    origin = get_origin(annotation)
    if origin is Literal:
        return any(isinstance(a, bool) for a in get_args(annotation))
    if origin is Annotated:
        return accepts_bool(get_args(annotation)[0])
    if origin is None:
        return False
    if origin is Union or origin is types.UnionType:
        return any(accepts_bool(a) for a in get_args(annotation))
    return any(accepts_bool(a) for a in get_args(annotation) if a is not Ellipsis)


def _only_bool(annotation: Any) -> bool:
    """Whether an annotation is ``bool`` or ``bool | None`` (numbers cannot be meant)."""
    annotation = _unwrap(annotation)[0]
    if annotation is bool:
        return True
    if get_origin(annotation) is Union or get_origin(annotation) is types.UnionType:
        args = [a for a in get_args(annotation) if a is not type(None)]
        return len(args) == 1 and _only_bool(args[0])
    return False


def _holds_dict(annotation: Any) -> bool:
    """Whether an annotation is (or has a union member that is) a ``dict[...]``."""
    annotation = _unwrap(annotation)[0]
    origin = get_origin(annotation)
    if origin is dict:
        return True
    if origin is Union or origin is types.UnionType:
        return any(_holds_dict(a) for a in get_args(annotation))
    return False


def _has_bool(value: Any, annotation: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, list | tuple):
        return any(isinstance(v, bool) for v in value)
    if isinstance(value, dict) and _holds_dict(annotation):  # not a nested model's mapping
        return any(isinstance(v, bool) for v in value.values())
    return False


class StrictModel(BaseModel):
    """Base model: strict keys, frozen, finite floats, no booleans where numbers belong."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_number(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        if field is None:
            return value
        if isinstance(value, int | float) and not isinstance(value, bool):
            if _only_bool(field.annotation):
                raise PydanticCustomError(
                    "number_for_bool", "a number is not a boolean here; write true or false"
                )
            return value
        if not _has_bool(value, field.annotation) or accepts_bool(field.annotation):
            return value
        raise PydanticCustomError(
            "bool_for_number", "a boolean is not a number here; write the number itself"
        )


def _unwrap(annotation: Any) -> tuple[Any, list[Any]]:
    """Strip ``Annotated`` layers; return the bare type and the constraints found."""
    metas: list[Any] = []
    while get_origin(annotation) is Annotated:
        base, *extra = get_args(annotation)
        for m in extra:
            metas.extend(m.metadata if isinstance(m, FieldInfo) else [m])
        annotation = base
    return annotation, metas


def _union_member(members: tuple[Any, ...], tag: str) -> Any | None:
    """The member of a union that pydantic's location tag ``tag`` names."""
    for member in members:
        base, metas = _unwrap(member)
        origin = get_origin(base)
        name = getattr(base, "__name__", "")
        if tag == name or (metas and tag == f"constrained-{name}"):
            return member
        if origin is not None and tag.startswith(f"{getattr(origin, '__name__', '')}["):
            return member
        if origin is Literal and tag.startswith("literal["):
            return member
    return None


def _constraints_at(model: type[BaseModel], loc: tuple[Any, ...]) -> list[Any] | None:
    """The numeric constraints of the value at ``loc`` below ``model`` (``None``: unknown)."""
    annotation: Any = model
    metas: list[Any] = []
    for part in loc:
        annotation, extra = _unwrap(annotation)
        metas += extra
        origin = get_origin(annotation)
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            field = annotation.model_fields.get(str(part))
            if field is None:
                return None
            annotation, metas = field.annotation, list(field.metadata)
        elif origin is Union or origin is types.UnionType:
            member = _union_member(get_args(annotation), str(part))
            if member is None:
                return None
            annotation, metas = member, []
        elif origin in (list, tuple, dict):
            args = [a for a in get_args(annotation) if a is not Ellipsis]
            if origin is tuple and isinstance(part, int) and part < len(args):
                annotation = args[part]
            else:
                annotation = args[-1] if args else Any
            metas = []
        else:
            return None
    annotation, extra = _unwrap(annotation)
    return metas + extra


def allowed_range(model_name: str, loc: tuple[Any, ...]) -> str:
    """The allowed numeric range of the value at ``loc`` of a strict model, as text.

    Args:
        model_name: Class name of the validated model (``ValidationError.title``).
        loc: The error location (pydantic's, union tags included).

    Returns:
        E.g. ``">= 1 and <= 256"``, ``"> 0"``, or ``""`` when the value has no
        numeric bounds or the location cannot be resolved.
    """
    model = _strict_models().get(model_name)
    if model is None:
        return ""
    metas = _constraints_at(model, loc) or []
    lower = [f">= {m.ge}" for m in metas if isinstance(m, annotated_types.Ge)]
    lower += [f"> {m.gt}" for m in metas if isinstance(m, annotated_types.Gt)]
    upper = [f"<= {m.le}" for m in metas if isinstance(m, annotated_types.Le)]
    upper += [f"< {m.lt}" for m in metas if isinstance(m, annotated_types.Lt)]
    parts = lower + upper
    return " and ".join(parts)


def _strict_models() -> dict[str, type[BaseModel]]:
    out: dict[str, type[BaseModel]] = {}
    todo: list[type[BaseModel]] = [StrictModel]
    while todo:
        cls = todo.pop()
        out.setdefault(cls.__name__, cls)
        todo.extend(cls.__subclasses__())
    return out

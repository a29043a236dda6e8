"""The registry of field types: ``@register``, :func:`make` and :func:`field_types`.

A field family registers its class with ``@register("name")``; nothing else has to change.
The parameters of a type are the keyword arguments of its constructor: their defaults come
from the signature, their descriptions and units from the ``Args:`` section of the class
docstring (the unit is the last ``[...]`` of the description). So a documented constructor is
all a family needs, and an undocumented parameter is an error at import time.
"""

from __future__ import annotations

import difflib
import inspect
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from pvfc.exceptions import FieldParameterError, UnknownFieldTypeError
from pvfc.fields.base import Field, _jsonable

__all__ = ["REQUIRED", "FieldTypeInfo", "ParamInfo", "field_types", "make", "register"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
"""Marker for a parameter without a default."""


@dataclass(frozen=True)
class ParamInfo:
    """One parameter of a field type.

    Attributes:
        name: the YAML key.
        default: the default value, or :data:`REQUIRED`.
        unit: the SI unit (e.g. "m", "m/s"), "" if dimensionless or not a number.
        description: one-line description from the class docstring.
    """

    name: str
    default: Any
    unit: str
    description: str

    @property
    def required(self) -> bool:
        """Whether the parameter has no default."""
        return self.default is REQUIRED


@dataclass(frozen=True)
class FieldTypeInfo:
    """A registered field type.

    Attributes:
        name: the ``type`` key.
        cls: the field class.
        description: one-line description (first line of the class docstring).
        params: the parameters, in signature order.
    """

    name: str
    cls: type[Field]
    description: str
    params: dict[str, ParamInfo]

    def as_dict(self) -> dict[str, Any]:
        """Return a JSON-ready mapping: description, kind, class and parameters."""
        return {
            "description": self.description,
            "kind": self.cls.kind,
            "class": f"{self.cls.__module__}.{self.cls.__qualname__}",
            "params": {
                p.name: {
                    "default": None if p.required else _jsonable(p.default),
                    "required": p.required,
                    "unit": p.unit,
                    "description": p.description,
                }
                for p in self.params.values()
            },
        }


_REGISTRY: dict[str, FieldTypeInfo] = {}

F = TypeVar("F", bound=type[Field])

_ARG_LINE = re.compile(r"^(\s*)\*{0,2}(\w+)(?:\s*\([^)]*\))?:\s*(.*)$")
_UNIT = re.compile(r"\[([^\[\]]+)\]")


def _parse_args_section(doc: str) -> dict[str, str]:
    """Map argument name -> description from a Google-style ``Args:`` section."""
    lines = inspect.cleandoc(doc).splitlines()
    out: dict[str, str] = {}
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == "Args:")
    except StopIteration:
        return out
    indent: int | None = None
    current: str | None = None
    for ln in lines[start + 1 :]:
        if not ln.strip():
            current = None
            continue
        lead = len(ln) - len(ln.lstrip())
        if lead == 0:
            break
        m = _ARG_LINE.match(ln)
        if m and (indent is None or lead == indent):
            indent = lead
            current = m.group(2)
            out[current] = m.group(3).strip()
        elif current is not None and indent is not None and lead > indent:
            out[current] += " " + ln.strip()
    return out


def _constructor_params(cls: type) -> list[tuple[str, Any]]:
    """(name, default) of the constructor's parameters; ``**kwargs`` pulls in the base's."""
    out: list[tuple[str, Any]] = []
    seen: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass) or klass is Field or klass is object:
            continue
        more = False
        for pname, p in inspect.signature(vars(klass)["__init__"]).parameters.items():
            if pname == "self" or p.kind is p.VAR_POSITIONAL:
                continue
            if p.kind is p.VAR_KEYWORD:
                more = True
                continue
            if pname not in seen:
                seen.add(pname)
                default = REQUIRED if p.default is inspect.Parameter.empty else p.default
                out.append((pname, default))
        if not more:
            break
    return out


def _param_doc(cls: type, pname: str) -> str | None:
    """Return the docstring description of a parameter, from the class or its bases."""
    for klass in cls.__mro__:
        doc = vars(klass).get("__doc__")
        if doc:
            found = _parse_args_section(doc).get(pname)
            if found is not None:
                return found
    return None


def register(name: str):
    """Class decorator: register a :class:`Field` subclass under the YAML ``type`` ``name``.

    Args:
        name: the type name (unique).

    Returns:
        The decorator, which sets ``cls.type_name`` and returns the class unchanged.

    Raises:
        TypeError: if the name is taken or a constructor parameter is undocumented (a
            programming error, raised at import time).
    """

    def deco(cls: F) -> F:
        if name in _REGISTRY and _REGISTRY[name].cls is not cls:
            raise TypeError(f"field type {name!r} is already registered by {_REGISTRY[name].cls}")
        params: dict[str, ParamInfo] = {}
        for pname, default in _constructor_params(cls):
            desc = _param_doc(cls, pname)
            if desc is None:
                raise TypeError(
                    f"field class {cls.__qualname__}: constructor parameter {pname!r} is not "
                    "documented in the Args section of its (or a base class's) docstring"
                )
            units = _UNIT.findall(desc)
            unit = units[-1] if units else ""
            if unit and desc.rstrip(". ").endswith(f"[{unit}]"):  # the unit is shown apart
                desc = desc.rstrip(". ")[: -len(unit) - 2].rstrip()
            params[pname] = ParamInfo(pname, default, unit, desc.rstrip("."))
        summary = inspect.cleandoc(cls.__doc__ or name).splitlines()[0].strip()
        cls.type_name = name
        _REGISTRY[name] = FieldTypeInfo(name, cls, summary, params)
        return cls

    return deco


def _known() -> str:
    return ", ".join(sorted(_REGISTRY))


def type_info(name: str) -> FieldTypeInfo:
    """Return the registry entry of a type.

    Args:
        name: the type name.

    Raises:
        UnknownFieldTypeError: if it is not registered; the message lists the known types.
    """
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        close = difflib.get_close_matches(str(name), list(_REGISTRY), n=3)
        hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
        raise UnknownFieldTypeError(
            f"unknown field type {name!r}{hint}; known types: {_known()}"
        ) from None


def make(spec: Mapping[str, Any] | Field) -> Field:
    """Build a field from its specification (the scenario's ``field:`` mapping).

    Args:
        spec: a mapping with a ``type`` key and the type's parameters, e.g.
            ``{"type": "paper_circle", "center": [0.26, 0.0], "radius": 0.085}``. Missing
            parameters take their defaults. A :class:`Field` is returned unchanged.

    Returns:
        The field.

    Raises:
        UnknownFieldTypeError: no or an unknown ``type`` (the message lists the known ones).
        FieldParameterError: an unknown or missing parameter (the message names it, close
            matches and the valid ones) or a value out of range.
    """
    if isinstance(spec, Field):
        return spec
    if not isinstance(spec, Mapping):
        raise FieldParameterError(
            f"a field spec must be a mapping with a 'type' key, got {type(spec).__name__}: "
            f"{spec!r}; known types: {_known()}"
        )
    if "type" not in spec:
        raise UnknownFieldTypeError(
            f"field spec {dict(spec)!r} has no 'type' key; known types: {_known()}"
        )
    info = type_info(spec["type"])
    given = {str(k): v for k, v in spec.items() if k != "type"}
    unknown = [k for k in given if k not in info.params]
    if unknown:
        parts = []
        for k in unknown:
            close = difflib.get_close_matches(k, list(info.params), n=2)
            parts.append(f"{k!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        raise FieldParameterError(
            f"unknown parameter{'s' if len(unknown) > 1 else ''} {', '.join(parts)} for field "
            f"type {info.name!r}; valid parameters: {', '.join(info.params)}"
        )
    missing = [p.name for p in info.params.values() if p.required and p.name not in given]
    if missing:
        raise FieldParameterError(
            f"field type {info.name!r} needs parameter{'s' if len(missing) > 1 else ''} "
            f"{', '.join(repr(m) for m in missing)}: "
            + "; ".join(f"{m}: {info.params[m].description}" for m in missing)
        )
    return info.cls(**given)


def field_types() -> dict[str, dict[str, Any]]:
    """Return every registered type with its description and parameters (JSON-ready).

    Returns:
        ``{name: {"description", "kind", "class", "params": {param: {"default", "required",
        "unit", "description"}}}}``, sorted by name.
    """
    return {name: _REGISTRY[name].as_dict() for name in sorted(_REGISTRY)}

"""The ``params`` mapping of a plug-in (an estimator, a control law), validated key by key.

Shared by :func:`pvfc.estimators._params.check_params` (``estimator.params``) and
:func:`pvfc.controllers.base.check_law_params` (``controller.params``): the same rules and the
same messages (the key path, the valid keys, the closest one).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any, Protocol

from pvfc._limits import short
from pvfc.exceptions import ConfigError


class _Spec(Protocol):
    def check(self, owner: str, key: str, value: Any) -> Any: ...


def number(value: Any) -> Any:
    """A YAML 1.2 float written as text (PyYAML reads ``1e5`` as a string) as a float.

    Anything else (and a string longer than 64 characters, which no number needs) is returned
    as it is, for the caller to refuse.
    """
    if isinstance(value, str) and len(value) <= 64:
        try:
            return float(value)
        except ValueError:
            return value
    return value


def finite_numbers(value: Any, *, lists: bool, positive: bool, max_len: int | None = None
                   ) -> tuple[Any, list[float] | None]:
    """A number, or (``lists``) a list of them, read as floats (:func:`number` for text).

    Returns:
        (the value as read, for messages; its numbers as floats, or ``None`` when one is not a
        finite number > 0 (``positive``) / >= 0, when a list is empty or longer than
        ``max_len``, or when a list was not allowed).
    """
    value = number(value)
    seq = lists and isinstance(value, (list, tuple))
    if seq:
        value = [number(v) for v in value]
    vals = value if seq else [value]
    ok = bool(vals) and (max_len is None or len(vals) <= max_len) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        and (v > 0 if positive else v >= 0) for v in vals)
    return value, ([float(v) for v in vals] if ok else None)


def check_mapping(section: str, kind: str, owner: str, spec: Mapping[str, _Spec],
                  params: Any) -> dict[str, Any]:
    """Validate ``params`` against ``spec`` (name -> an object with ``check(owner, key, v)``).

    Args:
        section: the scenario path of the mapping, e.g. ``"estimator.params"``.
        kind: what ``owner`` is, for messages (``"estimator"``, ``"controller"``).
        owner: its type name.
        spec: its parameters.
        params: the scenario's value.

    Returns:
        The validated parameters (only those given).

    Raises:
        ConfigError: not a mapping, an unknown key (the message lists the valid ones and the
            closest) or a bad value (from the parameter's ``check``).
    """
    if not isinstance(params, Mapping):
        raise ConfigError(f"{section}: must be a mapping of parameter: value; got "
                          f"{short(params)}")
    out = {}
    for key, value in params.items():
        if key not in spec:
            close = difflib.get_close_matches(str(key), list(spec), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ConfigError(
                f"{section}.{short(key)}: not a parameter of {kind} '{owner}'{hint}; "
                f"valid: {', '.join(spec) or '(none)'}"
            )
        out[key] = spec[key].check(owner, key, value)
    return out

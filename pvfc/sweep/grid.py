"""Grid parsing: ``--grid KEY=V1,V2,...`` values as YAML scalars, checked and canonicalised.

A grid is ``{dotted scenario key: [values]}``; :func:`parse_grid` reads it from the command line,
:func:`check_grid` validates one given in Python, :func:`canonical` is the one JSON text of a
value (cell ids and comparisons), :func:`format_value` writes a value back as a YAML scalar (the
grid-key columns of ``results.csv``, plot labels, messages).
"""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from pvfc._limits import MAX_VALUE_CHARS, load_yaml
from pvfc._limits import short as _short
from pvfc.exceptions import ConfigError, SweepError
from pvfc.sweep.columns import FIXED_COLUMNS, TAIL_COLUMNS

# YAML 1.2 floats such as 1e-4 (PyYAML, YAML 1.1, reads them as strings)
_FLOAT_RE = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$")


def parse_value(text: str) -> Any:
    """Parse one grid value as a YAML scalar (or flow list/mapping).

    ``null`` is ``None``, ``4096`` an int, ``0.001`` and ``1e-4`` floats (YAML 1.2 style, which
    PyYAML alone would read as a string), ``filter`` a string, ``[0.5, 1.2]`` a list.

    Raises:
        SweepError: an empty value or malformed YAML.
    """
    raw = text.strip()
    if not raw:
        raise SweepError("empty grid value; write null for None")
    if _FLOAT_RE.match(raw) and not re.fullmatch(r"[-+]?[0-9]+", raw):
        return float(raw)
    if len(raw) > MAX_VALUE_CHARS:
        raise SweepError(f"grid value of {len(raw)} characters (at most {MAX_VALUE_CHARS})")
    try:
        return load_yaml(raw)
    except ConfigError as exc:
        raise SweepError(f"grid value {_short(raw)} is not valid YAML: {exc}") from None


def _split_values(text: str) -> list[str]:
    """Split ``V1,V2,...`` on commas outside brackets, braces and quotes."""
    parts, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    return parts


def canonical(value: Any) -> str:
    """The one JSON text of a grid value (sorted keys, no spaces): ids and comparisons.

    Raises:
        SweepError: a value that JSON cannot hold (NaN, infinities, other objects).
    """
    try:
        return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError):
        raise SweepError(f"grid value {_short(value)} cannot be stored (only YAML scalars, lists "
                         "and mappings of finite numbers, strings, booleans and null)") from None


def parse_grid(items: Iterable[str]) -> dict[str, list[Any]]:
    """Parse ``--grid KEY=V1,V2,...`` options into ``{key: [values]}``.

    Args:
        items: strings ``KEY=V1,V2,...``; KEY a dotted scenario path (``controller.Kv``), each
            value a YAML scalar (see :func:`parse_value`); commas inside ``[...]``/``{...}`` or
            quotes do not split.

    Returns:
        The grid in the order given (the first key varies slowest).

    Raises:
        SweepError: a missing ``=``, an empty key or value, a key given twice, a value repeated
            within a key.
    """
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, rest = str(item).partition("=")
        key = key.strip()
        if not sep or not key or any(not p for p in key.split(".")):
            raise SweepError(f"--grid {_short(item)}: expected KEY=V1,V2,... with a dotted KEY, "
                             "e.g. controller.Kv=2,5,10")
        if key in grid:
            raise SweepError(f"--grid {key}: given twice; put all its values in one --grid")
        try:
            grid[key] = [parse_value(v) for v in _split_values(rest)]
        except SweepError as exc:
            raise SweepError(f"--grid {_short(item)}: {exc}") from None
    return check_grid(grid)


def check_grid(grid: Mapping[str, Sequence[Any]]) -> dict[str, list[Any]]:
    """Check a grid given in Python; returns it as ``{key: list of values}``.

    Raises:
        SweepError: a key that is not a dotted path or clashes with a ``results.csv`` column,
            an empty or non-list value list, a value given twice or not storable.
    """
    out: dict[str, list[Any]] = {}
    for key, values in grid.items():
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise SweepError(f"grid key {_short(key)}: expected a dotted scenario path such as "
                             "controller.Kv")
        if key in FIXED_COLUMNS or key in TAIL_COLUMNS:
            raise SweepError(f"grid key {_short(key)}: clashes with a results.csv column")
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
            raise SweepError(f"grid key {str(key)[:100]}: needs a non-empty list of values; got "
                             f"{_short(values)}")
        seen: set[str] = set()
        for v in values:
            c = canonical(v)
            if c in seen:
                raise SweepError(f"grid key {str(key)[:100]}: value {_short(v)} is given twice")
            seen.add(c)
        out[key] = list(values)
    return out


def format_value(value: Any) -> str:
    """Format a grid value as a YAML scalar, the way it would be typed on the command line."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        reparsed = None
        with contextlib.suppress(SweepError):
            reparsed = parse_value(value)
        return value if reparsed == value else json.dumps(value)
    return canonical(value)


def describe(overrides: Sequence[tuple[str, Any]]) -> str:
    """The grid overrides as ``KEY=VALUE ...`` for messages, ``(no overrides)`` when empty."""
    return " ".join(f"{k}={format_value(v)}" for k, v in overrides) or "(no overrides)"

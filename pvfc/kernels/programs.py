"""Field and estimator programs: what a plug-in hands to the compiled kernels (no numba here).

A field with the ``kernel`` capability returns its *leaves* from ``_kernel_leaves()``; a
composite (``sum``, ``scale``, ``pose``) returns its terms' leaves, shifted and weighted, or
``None`` when one term has no kernel (then the whole field runs its Python methods). An
estimator with the capability returns ``(code, params, state)`` from ``_kernel_export()`` and
takes the state back with ``_kernel_import(state)``.

Whether an object's kernel may stand for it is decided by :func:`pvfc.capabilities.fast_entry`:
a subclass that overrides one of the evaluations the kernel replaces (the public ones, plus
the private ones the class lists in ``_kernel_evaluations``) without declaring ``kernel`` in its
own body gets ``None`` here, i.e. the general path.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pvfc.capabilities import KERNEL, fast_entry

__all__ = [
    "ESTIMATOR_EVALUATIONS",
    "FIELD_EVALUATIONS",
    "FieldProgram",
    "Leaf",
    "estimator_program",
    "field_leaves",
    "field_program",
]

from pvfc.kernels.codes import (  # noqa: F401 - the codes, also as names of this module
    ATTRACTOR,
    CONIC3D,
    EST_DIFFERENCE,
    EST_DIRTY_DERIVATIVE,
    EST_FILTER_EULER,
    EST_FILTER_IMPLICIT,
    EST_NONE,
    IMPLICIT2D,
    PAPER_CIRCLE,
    ROTATION,
    SHAPE_CASSINI,
    SHAPE_CIRCLE,
    SHAPE_ELLIPSE,
    SHAPE_SUPERELLIPSE,
    SPLINE,
)

#: the public evaluations every field kernel stands for
FIELD_EVALUATIONS = ("velocity", "jacobian", "velocity_and_jacobian")
#: the evaluations an estimator kernel stands for
ESTIMATOR_EVALUATIONS = ("update", "_update")


@dataclass(frozen=True)
class Leaf:
    """One term of a field program.

    Attributes:
        code: the leaf kind (``PAPER_CIRCLE``, ``IMPLICIT2D``, ...).
        params: its parameters (floats; the kernel reads them in this order).
        sub: a sub-kind (the implicit curve's shape), 0 if none.
        yo: offset of the leaf's input in the task position y.
        vo: offset of its output in v (and of its block in dv/dy).
        weight: the factor on the leaf's v and dv/dy (``scale``).
    """

    code: int
    params: tuple[float, ...]
    sub: int = 0
    yo: int = 0
    vo: int = 0
    weight: float = 1.0


@dataclass(frozen=True)
class FieldProgram:
    """A compiled field's data: ``prog`` (k, 5) int64 rows and the float parameters ``par``."""

    prog: np.ndarray
    par: np.ndarray


def field_leaves(field: Any) -> list[Leaf] | None:
    """The field's leaves, or ``None`` if its class has no (valid) kernel declaration."""
    evaluations = FIELD_EVALUATIONS + tuple(getattr(type(field), "_kernel_evaluations", ()))
    entry = fast_entry(field, KERNEL, "_kernel_leaves", evaluations)
    if entry is None:
        return None
    leaves = entry()
    return None if leaves is None else list(leaves)


def shifted(leaves: Sequence[Leaf], *, yo: int = 0, vo: int = 0, weight: float = 1.0
            ) -> list[Leaf]:
    """Leaves moved by (yo, vo) in y and v, their weights multiplied by ``weight``."""
    return [replace(lf, yo=lf.yo + yo, vo=lf.vo + vo, weight=lf.weight * weight)
            for lf in leaves]


def field_program(field: Any) -> FieldProgram | None:
    """The flat program of a field for :func:`pvfc.kernels._fieldk.field_eval`, or None."""
    leaves = field_leaves(field)
    if not leaves:
        return None
    rows, par = [], []
    for lf in leaves:
        rows.append((lf.code, len(par), lf.yo, lf.vo, lf.sub))
        par.append(float(lf.weight))
        par.extend(float(x) for x in lf.params)
    return FieldProgram(np.array(rows, dtype=np.int64).reshape(-1, 5),
                        np.array(par, dtype=np.float64))


def estimator_program(estimator: Any) -> tuple[int, np.ndarray, np.ndarray] | None:
    """``(code, params, state)`` of an estimator's kernel, or None (Python update)."""
    evaluations = ESTIMATOR_EVALUATIONS + tuple(
        getattr(type(estimator), "_kernel_evaluations", ()))
    if getattr(estimator, "wrap", None) is not None:
        return None  # continuous joints (increments on the circle): the Python update
    entry = fast_entry(estimator, KERNEL, "_kernel_export", evaluations)
    if entry is None or fast_entry(estimator, KERNEL, "_kernel_import", evaluations) is None:
        return None
    out = entry()
    if out is None:
        return None
    code, params, state = out
    return (int(code), np.ascontiguousarray(params, dtype=np.float64),
            np.ascontiguousarray(state, dtype=np.float64))

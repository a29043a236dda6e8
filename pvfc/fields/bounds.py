"""Bounds of a field over sample points for the tuning: v_M1 (13) and v_M2 (14)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from pvfc.exceptions import FieldParameterError
from pvfc.fields.base import Field

__all__ = ["FieldBounds", "estimate_bounds", "region_bounds"]


class FieldBounds(NamedTuple):
    """Estimated bounds of a field (a tuple ``(v_M1, v_M2)``).

    Attributes:
        v_M1: max ||v(y)|| over the points, eq. (13) [m/s].
        v_M2: max ||dv/dy||_2 (largest singular value) over the points, eq. (14) [1/s].
    """

    v_M1: float
    v_M2: float


def estimate_bounds(field: Field, points: Any) -> FieldBounds:
    """Estimate v_M1 = sup ||v|| (13) and v_M2 = sup ||dv/dy|| (14) over sample points.

    The suprema are maxima over the given points (a lower estimate of the true suprema
    over the region the points represent; sample densely and away from the field's
    non-smooth set, e.g. with ``field.sample``). The matrix norm is the induced 2-norm.
    For a pose field dv/dy is the 6x6 Jacobian along (pdot, omega).

    Args:
        field: the field.
        points: task positions, shape (k, ny) with k >= 1 [m].

    Returns:
        ``FieldBounds(v_M1 [m/s], v_M2 [1/s])``.

    Raises:
        FieldParameterError: if ``points`` does not have shape (k, ny).
        FieldDomainError: if a point lies where the field is undefined.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != field.ny or pts.shape[0] == 0:
        raise FieldParameterError(
            f"estimate_bounds: points must have shape (k, {field.ny}) with k >= 1 for field "
            f"{field.type_name!r}, got shape {pts.shape}"
        )
    m1 = 0.0
    m2 = 0.0
    for p in pts:
        v, jac = field.velocity_and_jacobian(p)
        m1 = max(m1, float(np.linalg.norm(v)))
        m2 = max(m2, float(np.linalg.norm(jac, 2)))
    return FieldBounds(m1, m2)


def region_bounds(field: Field, k: int = 2000, seed: int = 0) -> FieldBounds:
    """:func:`estimate_bounds` over ``k`` points of ``field.sample`` (seeded).

    Args:
        field: the field.
        k: number of sample points.
        seed: seed of the random generator.
    """
    return estimate_bounds(field, field.sample(np.random.default_rng(seed), k))

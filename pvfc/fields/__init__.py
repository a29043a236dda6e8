"""Velocity fields v(y) and their Jacobians, built from a scenario's ``field:`` mapping.

>>> from pvfc.fields import make
>>> field = make({"type": "paper_circle"})          # the paper's Section 5 field
>>> v, dv_dy = field.velocity_and_jacobian([0.3, 0.05])

Families (one module each; each registers its types with ``@register``):

========================  ===================================================================
``paper_circle``          the paper's circle field, literally (Section 5)
``circle``, ``ellipse``,  contours from implicit plane curves f(y) = 0
``superellipse``,
``cassini``
``spline``                a closed periodic cubic spline through given points
``circle3d``,             3-D curves as intersections of two implicit surfaces
``ellipse3d``
``pose``                  a 3-D position field plus orientation regulation (dim 6, ny 12)
``attractor``             a point attractor with smooth speed saturation
``learned``               a stable point-to-point field learned from demonstrations (LASA)
``sum``, ``scale``        composition
``python``                a user field ``module:callable``
========================  ===================================================================

:func:`field_types` lists every type with its parameters, defaults and units;
:func:`pvfc.fields.bounds.estimate_bounds` estimates v_M1 (13) and v_M2 (14).
"""

from __future__ import annotations

from pvfc.fields import (  # noqa: F401  (importing a family registers its types)
    attractor,
    compose,
    contour2d,
    curve3d,
    learned,
    paper_circle,
    pose,
    spline,
    user,
)
from pvfc.fields.base import (
    ContourField,
    Field,
    FieldInputShapeError,
    NonFiniteFieldInputError,
    Region,
)
from pvfc.fields.bounds import FieldBounds, estimate_bounds
from pvfc.fields.registry import field_types, make, register

__all__ = [
    "ContourField",
    "Field",
    "FieldBounds",
    "FieldInputShapeError",
    "NonFiniteFieldInputError",
    "Region",
    "estimate_bounds",
    "field_types",
    "make",
    "register",
]

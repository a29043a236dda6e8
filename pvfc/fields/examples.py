"""Example user fields: reference them from a scenario as ``pvfc.fields.examples:...``.

``vortex`` is a smooth limit-cycle field for ``type: python``::

    field:
      type: python
      target: pvfc.fields.examples:vortex
      jacobian: pvfc.fields.examples:vortex_jacobian   # optional (else finite differences)
      distance: pvfc.fields.examples:vortex_distance   # optional
      params: {center: [0.26, 0.0], radius: 0.08, speed: 0.2, gain: 5.0}

:class:`QuarticOvalField` shows how a new implicit contour is written (about 20 lines):
subclass :class:`~pvfc.fields.contour2d.ImplicitContourField`, give f, its gradient and
Hessian in the curve's frame, and (optionally) register it with ``@register("name")``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pvfc.fields.base import check_float, check_vector
from pvfc.fields.contour2d import ImplicitContourField

__all__ = ["QuarticOvalField", "vortex", "vortex_curve", "vortex_distance", "vortex_jacobian"]


def vortex(
    y: np.ndarray,
    center: Any = (0.26, 0.0),
    radius: float = 0.08,
    speed: float = 0.2,
    gain: float = 5.0,
) -> np.ndarray:
    """Evaluate a smooth 2-D limit cycle: v = gain (1 - |e|^2 / r^2) e + (speed / r) [-e2, e1].

    e = y - center. On the circle |e| = r the speed is ``speed`` (counter-clockwise); the
    circle attracts every point but the centre (an unstable equilibrium). Polynomial, so
    defined and smooth everywhere.

    Args:
        y: task position (2,) [m].
        center: circle centre [m].
        radius: circle radius r [m].
        speed: speed on the circle [m/s].
        gain: radial rate [1/s].

    Returns:
        v, shape (2,) [m/s].
    """
    e = np.asarray(y, dtype=float) - np.asarray(center, dtype=float)
    rad = gain * (1.0 - float(e @ e) / radius**2)
    w = speed / radius
    return rad * e + w * np.array([-e[1], e[0]])


def vortex_jacobian(
    y: np.ndarray,
    center: Any = (0.26, 0.0),
    radius: float = 0.08,
    speed: float = 0.2,
    gain: float = 5.0,
) -> np.ndarray:
    """Analytic dv/dy of :func:`vortex`, shape (2, 2) [1/s].

    Args:
        y: task position (2,) [m].
        center: circle centre [m].
        radius: circle radius r [m].
        speed: speed on the circle [m/s].
        gain: radial rate [1/s].
    """
    e = np.asarray(y, dtype=float) - np.asarray(center, dtype=float)
    rad = gain * (1.0 - float(e @ e) / radius**2)
    w = speed / radius
    return (
        rad * np.eye(2)
        - 2.0 * gain / radius**2 * np.outer(e, e)
        + w * np.array([[0.0, -1.0], [1.0, 0.0]])
    )


def vortex_distance(
    y: np.ndarray,
    center: Any = (0.26, 0.0),
    radius: float = 0.08,
    speed: float = 0.2,
    gain: float = 5.0,
) -> float:
    """Distance from y to the limit cycle of :func:`vortex` [m].

    Args:
        y: task position (2,) [m].
        center: circle centre [m].
        radius: circle radius r [m].
        speed: unused (same signature as :func:`vortex`).
        gain: unused.
    """
    e = np.asarray(y, dtype=float) - np.asarray(center, dtype=float)
    return abs(math.hypot(e[0], e[1]) - radius)


def vortex_curve(
    n: int,
    center: Any = (0.26, 0.0),
    radius: float = 0.08,
    speed: float = 0.2,
    gain: float = 5.0,
) -> np.ndarray:
    """``n`` points on the limit cycle of :func:`vortex`, shape (n, 2) [m].

    Args:
        n: number of points.
        center: circle centre [m].
        radius: circle radius r [m].
        speed: unused.
        gain: unused.
    """
    th = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.asarray(center, float) + radius * np.column_stack([np.cos(th), np.sin(th)])


class QuarticOvalField(ImplicitContourField):
    """A flattened oval, f = (u/a)^4 + (v/b)^2 - 1: a new implicit contour in ~20 lines.

    Undefined at the centre (grad f = 0).

    Args:
        center: centre [m].
        a: half-width along the first axis [m].
        b: half-width along the second axis [m].
        **profile: speed, approach_speed, width, circulation_width, direction (see
            :class:`~pvfc.fields.base.ContourField`).
    """

    def __init__(
        self, center: Any = (0.26, 0.0), a: float = 0.1, b: float = 0.06, **profile: Any
    ) -> None:
        c = check_vector(self.label, "center", center, 2, unit="m")
        self._a = check_float(self.label, "a", a, unit="m", positive=True)
        self._b = check_float(self.label, "b", b, unit="m", positive=True)
        self._set_frame(c, 0.0)
        self._shape_params = {"center": c.tolist(), "a": self._a, "b": self._b}
        super().__init__(**profile)

    def _local(self, u: Any, v: Any) -> tuple[Any, ...]:
        a4, b2 = self._a**4, self._b**2
        f = u**4 / a4 + v * v / b2 - 1.0
        return f, 4.0 * u**3 / a4, 2.0 * v / b2, 12.0 * u * u / a4, 0.0, 2.0 / b2

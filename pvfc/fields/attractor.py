"""A point attractor with smooth speed saturation (``type: attractor``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pvfc.capabilities import KERNEL
from pvfc.fields._math import tanh_ratio
from pvfc.fields.base import Field, Region, check_float, check_vector
from pvfc.fields.registry import register
from pvfc.kernels.programs import ATTRACTOR, Leaf

__all__ = ["AttractorField"]


@register("attractor")
class AttractorField(Field):
    """Point attractor: v = -v_max tanh(k |e| / v_max) e / |e|, e = y - target (any dim).

    Near the target v = -k e (a linear attractor of rate k); far from it the speed tends to
    v_max and never exceeds it. The expression is smooth at e = 0 (tanh(x)/x is analytic;
    v(target) = 0), so the Jacobian -(s I + s_r e e^T) is defined everywhere. No non-smooth
    or undefined set.

    The "curve" is the target point: :meth:`distance` is |e|, :meth:`curve_points` returns
    the target; ``nominal_speed`` is v_max and ``size`` is v_max / k (the radius of the
    linear zone).

    Args:
        target: target position (world frame); its length sets the dimension [m].
        gain: linear rate k near the target [1/s].
        max_speed: saturation speed v_max [m/s].
    """

    capabilities = frozenset({KERNEL})
    _kernel_evaluations = ("_eval",)

    def __init__(
        self, target: Any = (0.26, -0.2), gain: float = 5.0, max_speed: float = 0.2
    ) -> None:
        t = "attractor"
        self._target = check_vector(t, "target", target, None, unit="m")
        self._k = check_float(t, "gain", gain, unit="1/s", positive=True)
        self._vmax = check_float(t, "max_speed", max_speed, unit="m/s", positive=True)
        self._w = self._vmax / self._k
        super().__init__(
            dim=len(self._target),
            nominal_speed=self._vmax,
            size=self._w,
            params={"target": self._target.tolist(), "gain": self._k, "max_speed": self._vmax},
        )

    def _eval(self, y: Any) -> tuple[np.ndarray, float, float]:
        e = self._check_y(y) - self._target
        r = math.sqrt(float(e @ e))
        s, s_r = tanh_ratio(r, self._vmax, self._w)
        return e, s, s_r

    def velocity(self, y: Any) -> np.ndarray:
        """Desired velocity, shape (dim,) [m/s].

        Args:
            y: task position [m].
        """
        e, s, _ = self._eval(y)
        return -s * e

    def jacobian(self, y: Any) -> np.ndarray:
        """dv/dy = -(s I + s_r e e^T), shape (dim, dim) [1/s].

        Args:
            y: task position [m].
        """
        return self.velocity_and_jacobian(y)[1]

    def velocity_and_jacobian(self, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return v(y) [m/s] and dv/dy [1/s] with shared work.

        Args:
            y: task position [m].
        """
        e, s, s_r = self._eval(y)
        jac = -s_r * np.outer(e, e)
        jac[np.diag_indices(self.dim)] -= s
        return -s * e, jac

    def _kernel_leaves(self):
        """The compiled form (:mod:`pvfc.kernels`): dim, target, v_max, v_max / k."""
        return [Leaf(ATTRACTOR, (float(self.dim), *self._target.tolist(), self._vmax, self._w))]

    def distance(self, y: Any) -> float:
        """Distance to the target |y - target| [m].

        Args:
            y: task position [m].
        """
        return float(np.linalg.norm(self._check_y(y) - self._target))

    def curve_points(self, n: int = 256) -> np.ndarray:
        """Return the target as a single point, shape (1, dim) [m].

        Args:
            n: ignored (an attractor's "curve" is one point).
        """
        return self._target[None, :].copy()

    def region(self) -> Region:
        """Return a box of half-width 5 v_max / k about the target (saturated zone included)."""
        return Region(
            center=self._target.copy(),
            half_widths=np.full(self.dim, 5.0 * self._w),
            excluded="nothing (the field is smooth everywhere)",
        )

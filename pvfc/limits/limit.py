"""The base class of the law's limits: a scaling s of omega_d and its derivative.

A limit maps the kinematic control's omega_d (15) to s omega_d with a factor s in (0, 1] that
depends on omega_d (hence on q), keeping the direction. Because the law (19) feeds forward the
derivative of the commanded velocity along the motion it commands, the scaled velocity's
derivative replaces omega_d*'. With omega_s(q) = s(omega_d(q)) omega_d(q) and a = (d omega_d / dq)
omega_d the unscaled desired acceleration (what the controller computes), along qdot = omega_s::

    d omega_d / dt = (d omega_d / dq) omega_s = s a             (a is linear in the direction)
    d s / dt       = grad s . (s a)
    omega_s*'      = s^2 a + s (grad s . a) omega_d

which :meth:`Limit.apply` evaluates from the subclass's :meth:`Limit.scale`.
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import numpy as np


class Scaling(NamedTuple):
    """The factor of one limit at one omega_d.

    Attributes:
        s: the factor s in (0, 1] (1: the limit does not act).
        grad: ds / d omega_d, shape (n,) [s/rad]; ``None`` where s is locally 1 (zero gradient).
    """

    s: float
    grad: np.ndarray | None


class Limit(abc.ABC):
    """A limit of the law: one abstract method, :meth:`scale`."""

    @abc.abstractmethod
    def scale(self, omega: np.ndarray) -> Scaling:
        """The factor s(omega_d) and its gradient.

        Args:
            omega: the unscaled omega_d, shape (n,) [rad/s].
        """

    def apply(self, omega: np.ndarray, accel: np.ndarray, sc: Scaling
              ) -> tuple[np.ndarray, np.ndarray]:
        """The scaled omega_s = s omega_d [rad/s] and its derivative omega_s*' [rad/s^2].

        Args:
            omega: the unscaled omega_d, shape (n,) [rad/s].
            accel: the unscaled desired acceleration a = (d omega_d/dq) omega_d, (n,) [rad/s^2].
            sc: :meth:`scale` at ``omega``.
        """
        s = sc.s
        if sc.grad is None:
            return s * omega, (s * s) * accel
        return s * omega, (s * s) * accel + (s * float(sc.grad @ accel)) * omega

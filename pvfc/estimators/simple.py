"""Reference estimators, so a comparison changes one part only.

* :class:`MeasuredVelocity` (``velocity``): vartheta = qdot from a (simulated) tachometer: the
  ideal reference, the only estimator that reads a velocity.
* :class:`BackwardDifference` (``difference``): vartheta_k = (q_k - q_{k-1}) / T, plain numerical
  differentiation (discrete only).
* :class:`DirtyDerivative` (``dirty_derivative``): the linear first-order filter
  vartheta = s a / (s + a) q, realised as z' = a (q - z), vartheta = a (q - z); discretized by
  backward Euler, z_k = (z_{k-1} + a T q_k) / (1 + a T): stable at any rate, exact in steady state
  on a ramp (vartheta = qdot), and the backward difference in the limit a T -> infinity. (A
  zero-order-hold discretization would overestimate a ramp's slope by a factor ~ 1 + a T / 2.)

On a continuous joint (:meth:`~pvfc.estimators.Estimator.set_continuous_joints`) the difference
and the dirty derivative take the increment of q on the circle, wrapped into [-pi, pi).

Units: [rad], [rad/s], gains [1/s], times [s].
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from pvfc.capabilities import CONTINUOUS, KERNEL
from pvfc.estimators._params import unwrap_onto
from pvfc.estimators.base import Estimator, positive_gain
from pvfc.exceptions import ConfigError, NonFiniteInputError
from pvfc.kernels.programs import EST_DIFFERENCE, EST_DIRTY_DERIVATIVE


class MeasuredVelocity(Estimator):
    """vartheta = measured qdot (the ideal reference; needs a velocity sensor)."""

    name: ClassVar[str] = "velocity"
    needs_velocity: ClassVar[bool] = True
    capabilities: ClassVar[frozenset[str]] = frozenset({CONTINUOUS})

    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        pass

    def _update(
        self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
    ) -> np.ndarray:
        if qdot is None:
            raise ConfigError(
                "estimator.type 'velocity' reads measured joint velocities, but step() got none "
                "(pass qdot_measured, or choose 'filter', 'difference' or 'dirty_derivative')"
            )
        qdot = np.asarray(qdot, dtype=float)
        if qdot.shape != (self.n,) or not np.all(np.isfinite(qdot)):
            raise NonFiniteInputError(
                f"qdot_measured must be {self.n} finite values [rad/s]; got {qdot!r}"
            )
        return omega_d - qdot

    def xi(self, s: np.ndarray, q: np.ndarray, omega_d: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """xi = omega_d - qdot."""
        return omega_d - qdot


class BackwardDifference(Estimator):
    """vartheta_k = (q_k - q_{k-1}) / T (discrete only: no ``"continuous"`` capability)."""

    name: ClassVar[str] = "difference"
    capabilities = frozenset({KERNEL})

    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        self._q = q0.copy()
        self._theta = qdot0.copy()

    def _update(
        self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
    ) -> np.ndarray:
        if dt > 0.0:
            if self.wrap is not None:  # continuous joints: the increment on the circle
                q = unwrap_onto(q, self._q, self.wrap, np.empty(self.n))
            self._theta = (q - self._q) / dt
            self._q = q.copy()
        return omega_d - self._theta

    def _kernel_export(self) -> tuple[int, np.ndarray, np.ndarray]:
        """The compiled update's (code, params, state): state = (q_prev (n), vartheta (n))."""
        return EST_DIFFERENCE, np.zeros(0), np.concatenate([self._q, self._theta])

    def _kernel_import(self, state: np.ndarray) -> None:
        """Take the state of :meth:`_kernel_export` back from the compiled update."""
        self._q = state[: self.n].copy()
        self._theta = state[self.n :].copy()


class DirtyDerivative(Estimator):
    """Linear first-order dirty derivative vartheta = s a/(s + a) q.

    Args:
        n: number of joints.
        A: bandwidth a, scalar or (n,) [1/s].
    """

    name: ClassVar[str] = "dirty_derivative"
    capabilities: ClassVar[frozenset[str]] = frozenset({CONTINUOUS, KERNEL})

    def __init__(self, n: int, A: float | np.ndarray = 1000.0) -> None:
        super().__init__(n)
        self.A = positive_gain(A, self.n, "estimator.A")
        self.state_size = self.n

    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        self._z = q0 - qdot0 / self.A
        self._dt = -1.0
        self._qu = q0.copy()  # the last reading, unwrapped (continuous joints)

    def _update(
        self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
    ) -> np.ndarray:
        if dt > 0.0:
            if dt != self._dt:  # the coefficients of the period, computed once per T
                self._dt = dt
                self._aT = self.A * dt
                self._den = 1.0 + self._aT
            if self.wrap is not None:  # continuous joints: the increment on the circle
                q = self._qu = unwrap_onto(q, self._qu, self.wrap, np.empty(self.n))
            self._z = (self._z + self._aT * q) / self._den
        elif self.wrap is not None:
            q = self._qu
        return omega_d - self.A * (q - self._z)

    def _kernel_export(self) -> tuple[int, np.ndarray, np.ndarray]:
        """The compiled update's (code, params, state).

        params = a (n); state = (z (n), T_prev, a T (n), 1 + a T (n)).
        """
        n = self.n
        coef = ([*self._aT, *self._den] if self._dt > 0.0 else [0.0] * (2 * n))
        return (EST_DIRTY_DERIVATIVE, self.A.copy(),
                np.array([*self._z.tolist(), self._dt, *coef]))

    def _kernel_import(self, state: np.ndarray) -> None:
        """Take the state of :meth:`_kernel_export` back from the compiled update."""
        n = self.n
        self._z = state[:n].copy()
        self._dt = float(state[n])
        if self._dt > 0.0:
            self._aT = state[n + 1 : 2 * n + 1].copy()
            self._den = state[2 * n + 1 : 3 * n + 1].copy()

    def initial_state(
        self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray | None = None
    ) -> np.ndarray:
        """z(0) = q(0) - qdot0 / a (vartheta(0) = qdot0, default 0)."""
        qdot0 = np.zeros(self.n) if qdot0 is None else np.asarray(qdot0, dtype=float)
        return np.asarray(q0, float) - qdot0 / self.A

    def xi(self, s: np.ndarray, q: np.ndarray, omega_d: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """xi = omega_d - a (q - z)."""
        return omega_d - self.A * (q - s)

    def derivative(
        self, s: np.ndarray, q: np.ndarray, omega_d: np.ndarray, xi: np.ndarray
    ) -> np.ndarray:
        """z' = a (q - z)."""
        return self.A * (q - s)

"""Linear high-gain observer (second order) of joint position and velocity.

Source: H. K. Khalil and L. Praly, "High-gain observers in nonlinear feedback control", Int. J.
Robust Nonlinear Control 24(6), 2014; H. K. Khalil, *Nonlinear Systems*, 3rd ed., Section 14.5.

Continuous form, per joint, with eps > 0 [s] and alpha_1, alpha_2 > 0 (s^2 + alpha_1 s +
alpha_2 Hurwitz; the default alpha = (2, 1) puts a double pole at -1/eps)::

    x1' = x2 + (alpha_1 / eps) (q - x1)
    x2' = (alpha_2 / eps^2) (q - x1)          vartheta = x2

Error dynamics: with e = (q - x1, qdot - x2), e' = A_e e + (0, qddot),
A_e = [[-alpha_1/eps, 1], [-alpha_2/eps^2, 0]]: the error decays like exp(-t/eps) and a
constant acceleration a leaves e = (eps^2 a/alpha_2, eps alpha_1 a/alpha_2). *Peaking*: an
initial position error e1(0) makes x2 peak at ~ alpha_2 e1(0)/eps (the observer is started at
x1 = q_0, so only the quantization error Delta causes it); measurement noise reaches x2
amplified by ~ 1/eps (Delta/eps for an encoder): eps trades lag against noise.

Discrete form at period T: backward (implicit) Euler, stable at any T/eps and exact in steady
state on a ramp: with d = q_k - x1_{k-1} (on the circle for a continuous joint),
e = (d - T x2_{k-1}) / (1 + T alpha_1/eps + T^2 alpha_2/eps^2), x2_k = x2_{k-1} +
(T alpha_2/eps^2) e, x1_k = q_k - e. The error then obeys e_k = (I - T A_e)^-1 e_{k-1} on a ramp.

Start: x1 = q_0, x2 = vartheta_0 = 0. Positions only. Declares the ``continuous`` capability
(state s = (x1, x2)).

``feedforward: true`` (:mod:`pvfc.estimators._feedforward`): the observer runs on the residual
r = q - int omega_d and vartheta = omega_d + x2, so the error dynamics above hold for r, with
r'' = qddot - omega_d' in place of qddot (small while the arm tracks omega_d); the discrete form
by the shared residual, the continuous form in the shifted coordinates of :meth:`derivative`.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from pvfc.capabilities import CONTINUOUS
from pvfc.estimators._params import Param, feedforward_param, joint_vector, wrap_angle
from pvfc.estimators.base import Estimator


class HighGainObserver(Estimator):
    """Second-order linear high-gain observer (Khalil), backward-Euler discretized.

    Args:
        n: number of joints.
        epsilon: the observer's time constant eps, scalar or (n,) [s] (poles at
            -1/eps for the default alphas).
        alpha1: s^1 coefficient of the observer polynomial (dimensionless, > 0).
        alpha2: s^0 coefficient (dimensionless, > 0).
    """

    name: ClassVar[str] = "high_gain"
    capabilities: ClassVar[frozenset[str]] = frozenset({CONTINUOUS})
    description: ClassVar[str] = "linear high-gain observer (Khalil), second order"
    PARAMS: ClassVar[dict[str, Param]] = {
        "epsilon": Param("s", 0.002, "time constant eps (poles at -1/eps)"),
        "alpha1": Param("", 2.0, "observer polynomial s^2 + alpha1 s + alpha2"),
        "alpha2": Param("", 1.0, "observer polynomial s^2 + alpha1 s + alpha2"),
        "feedforward": feedforward_param(True),
    }

    def __init__(self, n: int, epsilon: float | list[float] = 0.002, alpha1: float = 2.0,
                 alpha2: float = 1.0) -> None:
        super().__init__(n)
        self.epsilon = joint_vector(epsilon, self.n, "estimator.params.epsilon")
        self.alpha1 = float(joint_vector(alpha1, 1, "estimator.params.alpha1")[0])
        self.alpha2 = float(joint_vector(alpha2, 1, "estimator.params.alpha2")[0])
        self.k1 = self.alpha1 / self.epsilon  # [1/s]
        self.k2 = self.alpha2 / self.epsilon**2  # [1/s^2]
        self.state_size = 2 * self.n
        n = self.n
        self._x1 = np.zeros(n)
        self._x2 = np.zeros(n)
        self._d = np.empty(n)
        self._t = np.empty(n)
        self._xi = np.empty(n)
        self._dt = -1.0

    def error_matrix(self) -> np.ndarray:
        """A_e per joint, (n, 2, 2) [1/s, 1; 1/s^2, 0]: e' = A_e e + (0, qddot)."""
        A = np.zeros((self.n, 2, 2))
        A[:, 0, 0] = -self.k1
        A[:, 0, 1] = 1.0
        A[:, 1, 0] = -self.k2
        return A

    # ----- discrete ---------------------------------------------------------------------
    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        self._x1[:] = q0
        self._x2[:] = qdot0

    def _update(self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
                ) -> np.ndarray:
        if dt > 0.0:
            if dt != self._dt:
                self._dt = dt
                self._den = 1.0 + dt * self.k1 + dt * dt * self.k2
                self._g2 = dt * self.k2
            x1, x2, d, t = self._x1, self._x2, self._d, self._t
            np.subtract(q, x1, out=d)
            if self.wrap is not None:
                wrap_angle(d, t)
                np.copyto(d, t, where=self.wrap[0])
            x1 += d  # x1 = q_k (unwrapped), then minus e
            np.multiply(x2, dt, out=t)
            np.subtract(d, t, out=d)
            d /= self._den  # e = q_k - x1_k
            x1 -= d
            np.multiply(d, self._g2, out=t)
            x2 += t
        np.subtract(omega_d, self._x2, out=self._xi)
        return self._xi.copy()

    # ----- continuous -------------------------------------------------------------------
    def initial_state(self, q0: np.ndarray, omega_d0: np.ndarray,
                      qdot0: np.ndarray | None = None) -> np.ndarray:
        """s(0) = (q0, vartheta_0) with vartheta_0 = qdot0 (default 0)."""
        qd = np.zeros(self.n) if qdot0 is None else np.asarray(qdot0, dtype=float)
        if self.feedforward:  # x2 estimates r_dot = qdot - omega_d
            qd = qd - np.asarray(omega_d0, dtype=float)
        return np.concatenate([np.asarray(q0, dtype=float), qd])

    def xi(self, s: np.ndarray, q: np.ndarray, omega_d: np.ndarray, qdot: np.ndarray
           ) -> np.ndarray:
        """xi = omega_d - x2 (with the feedforward, vartheta = omega_d + x2: xi = -x2)."""
        if self.feedforward:
            return -s[self.n:]
        return omega_d - s[self.n:]

    def derivative(self, s: np.ndarray, q: np.ndarray, omega_d: np.ndarray, xi: np.ndarray
                   ) -> np.ndarray:
        """(x1', x2') = (x2 + k1 (q - x1), k2 (q - x1)); with the feedforward x1' gains omega_d.

        With the feedforward the observer runs on r = q - int omega_d; in the coordinates
        x1 = (observer of r) + int omega_d the same state size holds: x1' = omega_d + x2 +
        k1 (q - x1), x2' = k2 (q - x1), vartheta = omega_d + x2.
        """
        e = q - s[: self.n]
        d1 = s[self.n:] + self.k1 * e
        if self.feedforward:
            d1 = d1 + omega_d
        return np.concatenate([d1, self.k2 * e])


__all__ = ["HighGainObserver"]

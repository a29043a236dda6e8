"""Kalman velocity estimator on a per-joint white-jerk (constant-acceleration) model.

Source: P. R. Belanger, "Estimation of angular velocity and acceleration from shaft encoder
measurements", Proc. IEEE ICRA 1992, pp. 585-592 (and Belanger, Dobrovolny, Helmy, Zhang,
"Estimation of angular velocity and acceleration from shaft-encoder measurements", IJRR 17(11),
1998): a Kalman filter on a polynomial motion model with the encoder's quantization modelled as
white measurement noise of variance Delta^2/12.

Model, per joint, state x = (p, v, a) [rad, rad/s, rad/s^2], sample period T::

    x_k = F x_{k-1} + w_k,   F = [[1, T, T^2/2], [0, 1, T], [0, 0, 1]]
    z_k = p_k + e_k,         var(e_k) = R = Delta^2/12 + sigma^2

with w_k the exact discretization of a white jerk of power spectral density q [rad^2/s^5]
(Van Loan)::

    Q = q [[T^5/20, T^4/8, T^3/6], [T^4/8, T^3/3, T^2/2], [T^3/6, T^2/2, T]]

The estimate vartheta_k is the filtered v_k (a posteriori). q is the tuning parameter
(``jerk_psd``): a physical property of the motion, so the same value holds at any T.

* ``steady_state: true`` (default): the constant gain K of the steady-state filter, from the
  discrete algebraic Riccati equation (``scipy.linalg.solve_discrete_are``), computed once per
  sample period; one update is a prediction and a gain times the innovation (cheap).
* ``steady_state: false``: the time-varying filter from P_0 = diag(R, (1 rad/s)^2,
  (100 rad/s^2)^2) (the robot at rest, p_0 = q_0 known to the measurement accuracy).

Start: x_0 = (q_0, vartheta_0, 0), vartheta_0 = 0 unless given (CONTRACTS.md). On a continuous
joint the innovation z_k - p_k is taken on the circle. Positions only: no velocity is read.
Discrete only (no ``continuous`` capability: the quantization model is a discrete one).

``feedforward: true`` (:mod:`pvfc.estimators._feedforward`): the filter runs on the residual
r = q - sum(T omega_d) (same measurement noise) and vartheta = omega_d + v: the white jerk then
models the jerk of r, the tracking error's, not the motion's.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from pvfc.estimators._params import (
    MeasurementModel,
    Param,
    feedforward_param,
    joint_vector,
    wrap_angle,
)
from pvfc.estimators.base import Estimator

#: floor of the measurement standard deviation for an ideal sensor [rad] (keeps R > 0)
MIN_MEASUREMENT_STD = 1e-7


def white_jerk_model(T: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of the white-jerk model at sample period T [s], jerk PSD q [rad^2/s^5]."""
    F = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    Q = q * np.array([
        [T**5 / 20.0, T**4 / 8.0, T**3 / 6.0],
        [T**4 / 8.0, T**3 / 3.0, T**2 / 2.0],
        [T**3 / 6.0, T**2 / 2.0, T],
    ])
    return F, Q


def steady_state(T: float, q: float, R: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady-state Kalman filter of the white-jerk model.

    Args:
        T: sample period [s].
        q: jerk power spectral density [rad^2/s^5].
        R: measurement noise variance [rad^2].

    Returns:
        (K, P_prior, P_post): the gain (3,), the a-priori and a-posteriori error covariances
        (3, 3) (P_post = (I - K H) P_prior).
    """
    from scipy.linalg import solve_discrete_are

    F, Q = white_jerk_model(T, q)
    H = np.array([[1.0, 0.0, 0.0]])
    # scale the states so that the Riccati solve is well conditioned at small T
    S = np.diag([1.0, T, T * T])
    Fs = np.linalg.solve(S, F @ S)
    Qs = np.linalg.solve(S, np.linalg.solve(S, Q).T).T
    Hs = H @ S
    Ps = solve_discrete_are(Fs.T, Hs.T, Qs, np.array([[R]]))
    P = S @ Ps @ S
    P = 0.5 * (P + P.T)
    K = P[:, 0] / (P[0, 0] + R)
    P_post = P - np.outer(K, P[0, :])
    return K, P, 0.5 * (P_post + P_post.T)


class KalmanEstimator(Estimator):
    """Kalman filter on a per-joint white-jerk model (Belanger 1992), quantization as noise.

    Args:
        n: number of joints.
        jerk_psd: white-jerk power spectral density q, scalar or (n,) [rad^2/s^5].
        measurement_std: standard deviation of the measurement noise [rad]; ``None``: from the
            sensor, sqrt(Delta^2/12 + sigma^2) (at least 1e-7 rad).
        steady_state: the constant steady-state gain (default) or the time-varying filter.
        measurement: the sensor model (resolution, noise) for the ``None`` default above.
    """

    name: ClassVar[str] = "kalman"
    capabilities: ClassVar[frozenset[str]] = frozenset()
    description: ClassVar[str] = ("Kalman filter, white-jerk model, quantization as noise "
                                  "Delta^2/12 (Belanger 1992)")
    PARAMS: ClassVar[dict[str, Param]] = {
        "jerk_psd": Param("rad^2/s^5", 1.0e6, "power spectral density q of the white jerk",
                          maximum=1e18),
        "measurement_std": Param("rad", None, "measurement noise std (null: "
                                 "sqrt(Delta^2/12 + sigma^2) from the sensor)", nullable=True,
                                 maximum=10.0),
        "steady_state": Param("", True, "constant steady-state gain (DARE) instead of the "
                              "time-varying filter", kind="bool"),
        "feedforward": feedforward_param(False),
    }

    def __init__(self, n: int, jerk_psd: float | list[float] = 1.0e6,
                 measurement_std: float | list[float] | None = None, steady_state: bool = True,
                 measurement: MeasurementModel | None = None) -> None:
        super().__init__(n)
        self.jerk_psd = joint_vector(jerk_psd, self.n, "estimator.params.jerk_psd")
        if measurement_std is None:
            meas = measurement or MeasurementModel.ideal(self.n)
            std = np.sqrt(meas.variance())
        else:
            std = joint_vector(measurement_std, self.n, "estimator.params.measurement_std")
        self.R = np.maximum(std, MIN_MEASUREMENT_STD) ** 2
        self.steady_state = bool(steady_state)
        n = self.n
        self._x = np.zeros((n, 3))  # (p, v, a) per joint
        self._p = self._x[:, 0]
        self._v = self._x[:, 1]
        self._a = self._x[:, 2]
        self._e = np.empty(n)
        self._t = np.empty(n)
        self._xi = np.empty(n)
        self._K = np.zeros((n, 3))
        self._P = np.zeros((n, 3, 3))
        self._buf = np.empty((n, 3, 3))
        self._dt = -1.0

    def _coefficients(self, T: float) -> None:
        """F, Q (and the steady-state gains) of the period T, once per period."""
        self._dt = T
        self._F, _ = white_jerk_model(T, 1.0)
        self._Q = np.stack([white_jerk_model(T, float(qj))[1] for qj in self.jerk_psd])
        if self.steady_state:
            gains: dict[tuple[float, float], np.ndarray] = {}  # one Riccati solve per (q, R)
            for j in range(self.n):
                key = (float(self.jerk_psd[j]), float(self.R[j]))
                if key not in gains:
                    gains[key] = steady_state(T, *key)[0]
                self._K[j] = gains[key]
        self._T, self._T2 = T, 0.5 * T * T

    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        self._p[:] = q0
        self._v[:] = qdot0
        self._a[:] = 0.0
        self._P[:] = 0.0
        self._P[:, 0, 0] = self.R
        self._P[:, 1, 1] = 1.0
        self._P[:, 2, 2] = 1.0e4

    def _update(self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
                ) -> np.ndarray:
        if dt > 0.0:
            if dt != self._dt:
                self._coefficients(dt)
            p, v, a, e, t = self._p, self._v, self._a, self._e, self._t
            # prediction x = F x
            np.multiply(a, self._T2, out=t)
            p += t
            np.multiply(v, self._T, out=t)
            p += t
            np.multiply(a, self._T, out=t)
            v += t
            # innovation (on the circle for a continuous joint)
            np.subtract(q, p, out=e)
            if self.wrap is not None:
                wrap_angle(e, t)
                np.copyto(e, t, where=self.wrap[0])
            if not self.steady_state:
                self._covariance()
            K = self._K
            for i, s in enumerate((p, v, a)):
                np.multiply(K[:, i], e, out=t)
                s += t
        np.subtract(omega_d, self._v, out=self._xi)
        return self._xi.copy()

    def _covariance(self) -> None:
        """P = F P F^T + Q, K = P H^T / (H P H^T + R), P = P - K H P, per joint, in place."""
        P, B, K = self._P, self._buf, self._K
        np.matmul(self._F, P, out=B)
        np.matmul(B, self._F.T, out=P)
        P += self._Q
        np.divide(P[:, :, 0], (P[:, 0, 0] + self.R)[:, None], out=K)
        np.multiply(K[:, :, None], P[:, None, 0, :], out=B)
        P -= B

    @property
    def covariance(self) -> np.ndarray:
        """The a-posteriori error covariance P per joint, (n, 3, 3) (time-varying filter)."""
        return self._P.copy()

    def steady_state_covariance(self, T: float) -> np.ndarray:
        """The steady-state a-posteriori error covariance per joint at period T, (n, 3, 3)."""
        cache: dict[tuple[float, float], np.ndarray] = {}
        for j in range(self.n):
            key = (float(self.jerk_psd[j]), float(self.R[j]))
            if key not in cache:
                cache[key] = steady_state(T, *key)[2]
        return np.stack([cache[(float(q), float(r))] for q, r in zip(self.jerk_psd, self.R,
                                                                     strict=True)])


__all__ = ["KalmanEstimator", "steady_state", "white_jerk_model"]

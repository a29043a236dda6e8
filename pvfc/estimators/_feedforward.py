"""The omega_d feedforward shared by the differencing estimators (``estimator.params.feedforward``).

A differentiator of q alone must follow the whole joint velocity, so its lag (or its noise, if
tuned fast) acts on all of qdot. The joint loop knows what the velocity should be: the desired
joint velocity omega_d (15), computed from the same measurement. With feedforward the estimator
differentiates the *residual* instead of q,

    r_k = q_k - S_k,   S_k = S_{k-1} + T omega_d,k   (S_0 = 0)

(the measured position minus the integral of the commanded velocity, with omega_d,k the value
computed from q_k, the sample's own, as the paper's filter uses it), and returns

    vartheta_k = omega_d,k + (its estimate of r_dot),  so  xi_k = -(its estimate of r_dot).

Exact in the limit where the arm tracks omega_d: r is then constant and every estimator of the
family is exact on constants, whatever its bandwidth; in general it filters only the tracking
error qdot - omega_d, which is small and slow next to qdot. This is the structure of the paper's
filter (23)-(24): with x' = -vartheta (the linear part of (23)), xi = -A (x + q) obeys
xi' = -A xi - A (qdot - omega_d), i.e. vartheta = omega_d + A/(s + A) applied to the derivative
of r: a dirty derivative of the residual, fed forward with omega_d. (So the dirty derivative and
the backward difference do not take the option: the first with it is the linearised filter,
the second is unchanged by it, since (r_k - r_{k-1})/T + omega_d,k = (q_k - q_{k-1})/T.)

Positions only: the velocity estimate uses q and omega_d, never a measured velocity. Start:
the estimator of r is reset with r_0 = q_0 and r_dot_0 = vartheta_0 - omega_d,0, so vartheta(0)
= vartheta_0 (0 by default, CONTRACTS.md). Continuous joints: S is kept wrapped into [-pi, pi)
on the joints whose encoder wraps, and the estimator takes the increments of r on the circle as
it does those of q. Units: [rad] ([m] for prismatic joints), [rad/s], [s].
"""

from __future__ import annotations

import numpy as np

from pvfc.estimators._params import wrap_angle


class Feedforward:
    """The residual r = q - sum(T omega_d) of one estimator (preallocated, no per-step allocation).

    Args:
        n: number of joints.
    """

    def __init__(self, n: int) -> None:
        self.S = np.zeros(n)  # the integral of omega_d [rad]
        self.r = np.zeros(n)  # the residual handed to the estimator [rad]
        self.zero = np.zeros(n)  # the estimator of r sees omega_d = 0, so its xi is -r_dot_hat
        self.rdot0 = np.zeros(n)
        self._t = np.empty(n)

    def reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """Start at S = 0: returns (r_0, r_dot_0) = (q_0, vartheta_0 - omega_d,0)."""
        self.S[:] = 0.0
        np.copyto(self.r, q0)
        np.subtract(qdot0, omega_d0, out=self.rdot0)
        return self.r, self.rdot0

    def residual(self, q: np.ndarray, omega_d: np.ndarray, dt: float,
                 wrap: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        """Advance S by dt omega_d (nothing when dt = 0) and return r = q - S, shape (n,)."""
        if dt > 0.0:
            np.multiply(omega_d, dt, out=self._t)
            self.S += self._t
            if wrap is not None:
                wrap_angle(self.S, self._t)
                np.copyto(self.S, self._t, where=wrap[0])
        np.subtract(q, self.S, out=self.r)
        return self.r


__all__ = ["Feedforward"]

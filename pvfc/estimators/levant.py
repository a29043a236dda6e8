"""Levant's robust exact differentiator (first order, super-twisting), implicitly discretized.

Source: A. Levant, "Robust exact differentiation via sliding mode technique", Automatica
34(3), 1998, pp. 379-384; the form and gains of A. Levant, "Higher-order sliding modes,
differentiation and output-feedback control", Int. J. Control 76(9/10), 2003 (lambda_1 = 1.5,
lambda_0 = 1.1). Implicit discretization as in B. Brogliato, A. Polyakov, D. Efimov, "The
implicit discretization of the super-twisting sliding-mode control algorithm", IEEE TAC 65(8),
2020 (the closed-form implicit step used here, applied to the differentiator).

Continuous form, for a signal f whose second derivative is bounded, |f''| <= L [rad/s^2]::

    z0' = -lambda_1 L^(1/2) |z0 - f|^(1/2) sign(z0 - f) + z1
    z1' = -lambda_0 L sign(z0 - f)

z1 converges in finite time to f' exactly (noise-free) and is the estimate vartheta.

**Discretization** (implicit Euler of both equations, the set-valued sign Sgn(0) = [-1, 1]):
with sigma_k = z0_k - f_k and the predictor residual b = z0_{k-1} - f_k + T z1_{k-1}, the
implicit step is the inclusion sigma + c1 |sigma|^(1/2) sign(sigma) + c0 Sgn(sigma) ∋ b with
c0 = lambda_0 L T^2, c1 = lambda_1 L^(1/2) T, solved in closed form:

* |b| <= c0: sigma_k = 0, u = b / c0 (the discrete sliding set is reached exactly);
* otherwise sigma_k = sign(b) r^2 with r = (-c1 + sqrt(c1^2 + 4 (|b| - c0))) / 2, u = sign(b);

then z1_k = z1_{k-1} - lambda_0 L T u and z0_k = f_k + sigma_k. Unlike the explicit Euler form
(which chatters with an amplitude growing with lambda_0 L T), the implicit step has no
numerical chattering at any T. On the sliding set z1_k is the backward difference of f; the set
is invariant when |f''| <= L and lambda_0 >= 1, so after the convergence time the error is
|z1_k - f'(t_k)| <= L T / 2 (the backward difference's), and with noise the estimate's slew rate
is limited to lambda_0 L (the robustness: L is the filter's only tuning parameter, in
[rad/s^2], a physical bound on the joint acceleration, valid at any T).

Convergence (from z0 = f(0), z1 = 0): while sigma < 0, z1 - f' grows at least at
(lambda_0 - 1) L, so the first reaching phase lasts at most t_1 = |f'(0)| / ((lambda_0 - 1) L);
the super-twisting spiral after it contracts geometrically. :func:`convergence_time` =
2 t_1 + 20 T is the time the tests use (tests/test_estimators_new.py): the proven bound of the
first phase doubled for the spiral's remaining turns, an engineering estimate (checked on the
tested signals, not a proof for every signal).

Start: z0 = q_0, z1 = vartheta_0 = 0. On a continuous joint f_k - z0_{k-1} is taken on the
circle. Positions only. Discrete only (the continuous form's discontinuous right side would
stall an adaptive ODE solver).

``feedforward: true`` (:mod:`pvfc.estimators._feedforward`): the differentiator runs on the
residual r = q - sum(T omega_d) and vartheta = omega_d + z1; L then bounds |r''| =
|qddot - omega_d'|, small while the arm tracks omega_d, so a smaller L (less noise) suffices.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from pvfc.estimators._params import Param, feedforward_param, joint_vector, wrap_angle
from pvfc.estimators.base import Estimator
from pvfc.exceptions import ConfigError


def convergence_time(qdot0: float, L: float, lambda0: float = 1.1, T: float = 0.0) -> float:
    """The time after which the differentiator is inside its band (see the module docstring).

    2 |qdot0| / ((lambda_0 - 1) L) + 20 T [s]: twice the bound of the first reaching phase
    plus the spiral's last turns, for a start at rest (z1 = 0) on a signal of initial slope
    qdot0 [rad/s] with |f''| <= L [rad/s^2].
    """
    return 2.0 * abs(qdot0) / ((lambda0 - 1.0) * L) + 20.0 * T


class LevantDifferentiator(Estimator):
    """First-order robust exact differentiator (super-twisting), implicit discretization.

    Args:
        n: number of joints.
        L: Lipschitz constant of the derivative (bound of |qddot|), scalar or (n,) [rad/s^2].
        lambda0: gain of the integral term (> 1; Levant: 1.1).
        lambda1: gain of the square-root term (Levant: 1.5; the default 1.0 is the study's tuned
            value for the paper's arm).
    """

    name: ClassVar[str] = "levant"
    capabilities: ClassVar[frozenset[str]] = frozenset()
    description: ClassVar[str] = ("Levant's robust exact differentiator (super-twisting), "
                                  "implicit discretization")
    PARAMS: ClassVar[dict[str, Param]] = {
        "L": Param("rad/s^2", 500.0, "bound of |qddot| (Lipschitz constant of the velocity)"),
        "lambda0": Param("", 1.1, "gain of the sign term (> 1)"),
        "lambda1": Param("", 1.0, "gain of the square-root term (Levant: 1.5)"),
        "feedforward": feedforward_param(True),
    }

    def __init__(self, n: int, L: float | list[float] = 500.0, lambda0: float = 1.1,
                 lambda1: float = 1.0) -> None:
        super().__init__(n)
        self.L = joint_vector(L, self.n, "estimator.params.L")
        if not lambda0 > 1.0:
            raise ConfigError(f"estimator.params.lambda0: must be > 1; got {lambda0}")
        self.lambda0 = float(lambda0)
        self.lambda1 = float(joint_vector(lambda1, 1, "estimator.params.lambda1")[0])
        n = self.n
        self._z0 = np.zeros(n)
        self._z1 = np.zeros(n)
        self._b = np.empty(n)
        self._r = np.empty(n)
        self._u = np.empty(n)
        self._s = np.empty(n)
        self._in = np.empty(n, dtype=bool)
        self._xi = np.empty(n)
        self._dt = -1.0

    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        self._z0[:] = q0
        self._z1[:] = qdot0

    def _update(self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
                ) -> np.ndarray:
        if dt > 0.0:
            if dt != self._dt:
                self._dt = dt
                self._c0 = self.lambda0 * self.L * dt * dt
                self._c1 = self.lambda1 * np.sqrt(self.L) * dt
                self._c1sq = self._c1 * self._c1
                self._g = self.lambda0 * self.L * dt
            z0, z1, b, r, u, s, inside = (self._z0, self._z1, self._b, self._r, self._u,
                                          self._s, self._in)
            # b = z0_{k-1} - f_k + T z1_{k-1}; d = f_k - z0_{k-1} (on the circle if wrapping)
            np.subtract(q, z0, out=s)
            if self.wrap is not None:
                wrap_angle(s, r)
                np.copyto(s, r, where=self.wrap[0])
            np.multiply(z1, dt, out=b)
            b -= s
            # outside the sliding set: sigma = sign(b) r^2, r = (-c1 + sqrt(c1^2 + 4(|b|-c0)))/2
            np.abs(b, out=r)
            np.less_equal(r, self._c0, out=inside)
            r -= self._c0
            np.maximum(r, 0.0, out=r)
            r *= 4.0
            r += self._c1sq
            np.sqrt(r, out=r)
            r -= self._c1
            r *= 0.5
            np.square(r, out=r)
            np.sign(b, out=u)
            r *= u  # sigma_k (0 inside the set, where |b| - c0 <= 0 gave r = 0)
            np.divide(b, self._c0, out=b)
            np.copyto(u, b, where=inside)
            # z1 -= lambda0 L T u; z0_k = f_k + sigma_k = z0_{k-1} + d + sigma_k
            np.multiply(u, self._g, out=u)
            z1 -= u
            z0 += s
            z0 += r
        np.subtract(omega_d, self._z1, out=self._xi)
        return self._xi.copy()


__all__ = ["LevantDifferentiator", "convergence_time"]

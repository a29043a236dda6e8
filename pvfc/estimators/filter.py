"""The paper's position-only nonlinear filter, eqs. (23)-(24), and its discretizations.

Continuous form (23)-(24), with state x in R^n and diagonal gain A > 0 [1/s]::

    x' = tanh(omega_d - vartheta) - omega_d            (23)
    vartheta = omega_d + A x + A q                     (24)

so that xi = omega_d - vartheta = -A (x + q) and, along any motion, the error dynamics (26) hold:
xi' = -A tanh(xi) + A omega_tilde with omega_tilde = omega_d - qdot. vartheta estimates qdot from
positions only (no differentiation of q).

Discrete forms at sample period T (selectable with ``discretization``):

* ``"euler"``: explicit (forward) Euler of (23) as written, the tanh term taken at the start of
  the period: x_k = x_{k-1} + T (tanh xi_{k-1} - omega_d,k), so
  xi_k = xi_{k-1} - a_i T tanh(xi_{k-1}) + a_i (T omega_d,k - (q_k - q_{k-1})).
  Linearised, xi_k = (1 - a_i T) xi_{k-1} + ..., stable only for a_i T < 2; at a_i T = 1 it is
  the backward difference of q up to xi - tanh xi ~ xi^3/3. Past a_i T = 2 the tanh keeps it
  bounded, but xi chatters with an amplitude of order one.
* ``"implicit"``: backward Euler of the error dynamics (26) with the measured increment,
  xi_k + a_i T tanh(xi_k) = xi_{k-1} + a_i (T omega_d,k - (q_k - q_{k-1})),
  solved per joint by a safeguarded Newton iteration (the left side is strictly increasing, so the
  solution is unique). The map xi_{k-1} -> xi_k is a contraction for every a_i T > 0: stable at
  any sample rate. For small a_i T both forms agree to O(T^2) per step.

The desired velocity in both is omega_d,k, the one computed from the k-th measurement q_k before
the filter is updated (causal: it is known at that instant). Taking the previous sample's
omega_d instead (the input held over the period, forward Euler in the strict sense) lags the
estimate by one sample: the benchmark study measured about twice the contour error at T = 1 ms.

Both forms use only q (and the controller's omega_d); neither reads a velocity. On a continuous
joint (:meth:`~pvfc.estimators.Estimator.set_continuous_joints`) the increment q_k - q_{k-1} is
taken on the circle, wrapped into [-pi, pi).
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np

from pvfc.capabilities import CONTINUOUS, KERNEL
from pvfc.estimators.base import Estimator, positive_gain
from pvfc.exceptions import ConfigError, NotResetError

Discretization = Literal["euler", "implicit"]
_tanh = math.tanh
_TWO_PI = 2.0 * math.pi


class PositionFilter(Estimator):
    """The nonlinear position filter (23)-(24).

    Args:
        n: number of joints.
        A: filter gain, a scalar or the diagonal of A (n,) [1/s] (the paper uses 1000).
        discretization: ``"euler"`` (the paper's equations by forward Euler) or ``"implicit"``
            (unconditionally stable; see the module docstring).
        newton_tol: relative tolerance of the last Newton correction of the implicit solve
            (quadratic convergence: the error after it is ~ its square).
    """

    name: ClassVar[str] = "filter"
    capabilities: ClassVar[frozenset[str]] = frozenset({CONTINUOUS, KERNEL})
    _kernel_evaluations = ("_update_floats", "_solve_implicit")

    def __init__(
        self,
        n: int,
        A: float | np.ndarray = 1000.0,
        discretization: Discretization = "implicit",
        newton_tol: float = 1e-9,
    ) -> None:
        super().__init__(n)
        self.A = positive_gain(A, self.n, "estimator.A")
        if discretization not in ("euler", "implicit"):
            raise ConfigError(
                f"estimator.discretization: unknown value {discretization!r}; "
                "valid: 'euler', 'implicit'"
            )
        self.discretization: Discretization = discretization
        self.newton_tol = float(newton_tol)
        self.state_size = self.n
        self._reset(np.zeros(self.n), np.zeros(self.n), np.zeros(self.n))

    # ----- discrete -------------------------------------------------------------------------
    # The discrete state is kept as plain Python floats: for the handful of joints of an arm,
    # per-joint scalar math is several times faster than NumPy calls on tiny arrays (and the
    # implicit form needs a scalar Newton iteration per joint anyway).
    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        self._xi = (omega_d0 - qdot0).tolist()
        self._q = q0.tolist()
        self._wd = omega_d0.tolist()
        self._a = self.A.tolist()
        self._dt = -1.0
        self._c: list[float] = []
        # continuous joints (encoder wrapping at 2 pi): their increments are taken on the circle
        self._wrap_idx = [] if self.wrap is None else np.flatnonzero(self.wrap[0]).tolist()

    @property
    def state(self) -> np.ndarray:
        """The filter state x of (23), shape (n,) [rad], at the last sample: x = -xi/A - q."""
        self._kernel_release()
        return -np.array(self._xi) / self.A - np.array(self._q)

    def _update(
        self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
    ) -> np.ndarray:
        return np.array(self._update_floats(q.tolist(), omega_d.tolist(), dt))

    def _update_floats(self, ql: list[float], wl: list[float], dt: float) -> list[float]:
        """:meth:`update` on plain Python lists: q_k [rad] and omega_d,k [rad/s] in, xi out.

        The one implementation of the discrete update (``update`` converts and calls it); the
        scalar controller step calls it directly. Returns xi_k as a list of floats [rad/s] (the
        filter's own state list: do not modify it).

        Raises:
            NotResetError: :meth:`reset` was not called first.
        """
        if not self._ready:
            raise NotResetError(f"estimator '{self.name}': call reset(q0, omega_d0) before update")
        # omega_d,k is known when the k-th measurement arrives (it is computed from q_k): the
        # update over [t_{k-1}, t_k] uses it (see the module docstring)
        self._wd = wl
        if dt > 0.0:
            if self._wrap_idx:  # q_k unwrapped next to q_{k-1}: the increment on the circle
                ql = list(ql)
                for i in self._wrap_idx:
                    p = self._q[i]
                    ql[i] = p + (ql[i] - p + math.pi) % _TWO_PI - math.pi
            if self.discretization == "euler":
                # x_k = x_{k-1} + T (tanh xi_{k-1} - omega_d,k), xi_k = -A (x_k + q_k)
                tanh = math.tanh
                self._xi = [
                    z - a * (dt * (tanh(z) - w) + (qk - qp))
                    for z, a, w, qk, qp in zip(self._xi, self._a, wl, ql, self._q, strict=True)
                ]
            else:
                if dt != self._dt:
                    self._dt = dt
                    self._c = [a * dt for a in self._a]
                self._xi = self._solve_implicit(ql, dt)
            self._q = ql
        return self._xi

    def _solve_implicit(self, ql: list[float], dt: float) -> list[float]:
        """Solve z + c tanh(z) = b per joint (c = a T > 0) by :func:`_implicit_root`.

        b = xi_{k-1} + a (T omega_d,k - (q_k - q_{k-1})) per joint; the previous xi is the
        Newton start. Scalar math: for the handful of joints of an arm it is several times
        faster than NumPy here.
        """
        tol = self.newton_tol
        state = zip(self._xi, self._a, self._c, self._wd, ql, self._q, strict=True)
        return [
            _implicit_root(z, z + a * (dt * w - (qk - qp)), ci, tol)
            for z, a, ci, w, qk, qp in state
        ]

    def _kernel_export(self) -> tuple[int, np.ndarray, np.ndarray]:
        """The compiled update's (code, params, state) (:mod:`pvfc.kernels`).

        params = (A (n), newton_tol); state = (xi (n), q_prev (n), T_prev, a T (n)).
        """
        from pvfc.kernels.programs import EST_FILTER_EULER, EST_FILTER_IMPLICIT

        n = self.n
        c = self._c if len(self._c) == n else [0.0] * n
        code = EST_FILTER_EULER if self.discretization == "euler" else EST_FILTER_IMPLICIT
        return (code, np.array([*self._a, self.newton_tol]),
                np.array([*self._xi, *self._q, self._dt, *c]))

    def _kernel_import(self, state: np.ndarray) -> None:
        """Take the state of :meth:`_kernel_export` back from the compiled update."""
        n = self.n
        self._xi = state[:n].tolist()
        self._q = state[n : 2 * n].tolist()
        self._dt = float(state[2 * n])
        self._c = state[2 * n + 1 : 3 * n + 1].tolist() if self._dt > 0.0 else []

    # ----- continuous -----------------------------------------------------------------------
    def initial_state(
        self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray | None = None
    ) -> np.ndarray:
        """x(0) = -q(0) - A^-1 (omega_d(0) - qdot0), i.e. vartheta(0) = qdot0 (default 0)."""
        qdot0 = np.zeros(self.n) if qdot0 is None else np.asarray(qdot0, dtype=float)
        return -np.asarray(q0, float) - (np.asarray(omega_d0, float) - qdot0) / self.A

    def xi(self, s: np.ndarray, q: np.ndarray, omega_d: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """xi = omega_d - vartheta = -A (x + q), from (24)."""
        return -self.A * (s + q)

    def derivative(
        self, s: np.ndarray, q: np.ndarray, omega_d: np.ndarray, xi: np.ndarray
    ) -> np.ndarray:
        """x' = tanh(xi) - omega_d, eq. (23)."""
        return np.tanh(xi) - omega_d


def _implicit_root(z: float, b: float, c: float, tol: float) -> float:
    """The root of z + c tanh(z) = b (c > 0) by safeguarded Newton from the start z.

    The root lies between b/(1 + c) and b (tanh(z)/z is in (0, 1]). The first iterate is the
    solution of the equation linearised at the start (the previous xi), which in steady
    operation is already within rounding of the root, so one or two corrections suffice;
    each iterate is clamped to the bracket. Stops when the last correction is below
    ``tol (1 + |z|)`` (quadratic convergence: the error is then ~ its square), at most 60.
    """
    lo = b / (1.0 + c)
    if lo > b:
        lo, hi = b, lo
    else:
        hi = b
    t = _tanh(z)
    s = 1.0 - t * t
    z = (b - c * (t - s * z)) / (1.0 + c * s)
    left = 60  # iteration cap (a while loop: cheaper than a range)
    while left:
        left -= 1
        z = lo if z < lo else hi if z > hi else z
        t = _tanh(z)
        dz = (z + c * t - b) / (1.0 + c * (1.0 - t * t))
        z -= dz
        if abs(dz) <= tol * (1.0 + abs(z)):
            break
    return lo if z < lo else hi if z > hi else z

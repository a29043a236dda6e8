"""Least-squares polynomial end-point derivative over a sliding window (Savitzky-Golay).

Source: A. Savitzky and M. J. E. Golay, "Smoothing and differentiation of data by simplified
least squares procedures", Analytical Chemistry 36(8), 1964 (the end-point weights of a
polynomial fit); for encoders, R. H. Brown, S. C. Schneider, M. G. Mulligan, "Analysis of
algorithms for velocity estimation from discrete position versus time data", IEEE Trans.
Industrial Electronics 39(1), 1992 (the least-squares fit as the classical encoder estimator).

At each sample the polynomial of degree ``order`` (1: a line, 2: a parabola) is fitted by least
squares to the last N readings q_{k-N+1}, ..., q_k at times -jT, and vartheta_k is its slope
at the newest sample: vartheta_k = sum_j w_j q_{k-j} with weights w (N,) fixed by N, the order
and T (row 1 of the fit's pseudoinverse, divided by T). The estimate is *exact* on polynomials of
degree <= ``order`` (the defining property, tested), and averages quantization over the window
at the price of a lag of about (N - 1) T / 2 for order 1 (less for order 2, which is noisier).

The window is given in seconds (``window``), so it means the same at any T:
N = max(order + 1, round(window / T) + 1) samples. Start: the history is filled with the past of
a motion at vartheta_0 (default 0: q_0 throughout, the robot at rest). On a continuous joint
each reading is unwrapped next to the previous one (the increment on the circle).
Positions only; discrete only.

``feedforward: true`` (:mod:`pvfc.estimators._feedforward`): the fit runs on the residual
r = q - sum(T omega_d) and vartheta = omega_d + its slope: exact on r polynomial of degree <=
``order``, i.e. on q = sum(T omega_d) + such a polynomial.

Update cost: one dot product of w with the window, a view into a doubled ring buffer (no
allocation).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from pvfc.estimators._params import Param, feedforward_param, fill_history, unwrap_onto
from pvfc.estimators.base import Estimator
from pvfc.exceptions import ConfigError


def endpoint_weights(samples: int, order: int, T: float) -> np.ndarray:
    """Weights w (samples,) of the end-point derivative: vartheta = w @ (q_k, q_{k-1}, ...).

    Args:
        samples: window length N (>= order + 1).
        order: polynomial degree, 1 or 2.
        T: sample period [s].

    Returns:
        w [1/s], newest sample first; sum(w) = 0 and sum(w_j (-j T)) = 1.
    """
    if samples < order + 1:
        raise ConfigError(f"estimator.params.window: {samples} samples cannot fit a degree-"
                          f"{order} polynomial (need >= {order + 1})")
    tau = -np.arange(samples, dtype=float)  # times in units of T, newest first
    V = np.vander(tau, order + 1, increasing=True)
    return np.linalg.pinv(V)[1] / T


class LeastSquaresEndpoint(Estimator):
    """Savitzky-Golay end-point derivative of order 1 or 2 over a window in seconds.

    Args:
        n: number of joints.
        window: length of the window (N - 1) T [s].
        order: polynomial degree, 1 (line) or 2 (parabola).
    """

    name: ClassVar[str] = "least_squares"
    capabilities: ClassVar[frozenset[str]] = frozenset()
    description: ClassVar[str] = ("least-squares polynomial end-point derivative over the last "
                                  "samples (Savitzky-Golay)")
    PARAMS: ClassVar[dict[str, Param]] = {
        "window": Param("s", 0.01, "window length (N - 1) T", maximum=10.0),
        "order": Param("", 2, "polynomial degree", kind="int", choices=(1, 2)),
        "feedforward": feedforward_param(False),
    }

    def __init__(self, n: int, window: float = 0.01, order: int = 2) -> None:
        super().__init__(n)
        if order not in (1, 2):
            raise ConfigError(f"estimator.params.order: must be 1 or 2; got {order!r}")
        if not (isinstance(window, (int, float)) and window > 0):
            raise ConfigError(f"estimator.params.window: must be > 0 [s]; got {window!r}")
        self.window = float(window)
        self.order = int(order)
        self._dt = -1.0
        self._N = 0
        self._theta = np.zeros(self.n)
        self._qu = np.zeros(self.n)
        self._xi = np.empty(self.n)
        self._q0 = np.zeros(self.n)

    def samples(self, T: float) -> int:
        """Window length N in samples at period T [s]."""
        return max(self.order + 1, int(round(self.window / T)) + 1)

    def _setup(self, T: float) -> None:
        N = self.samples(T)
        self._dt, self._N = T, N
        self._w = endpoint_weights(N, self.order, T)
        self._buf = np.empty((2 * N, self.n))
        fill_history(self._buf, self._qu, self._theta, T)  # the past at vartheta (0: at rest)
        self._pos = 0

    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        self._qu[:] = q0
        self._theta[:] = qdot0
        self._dt = -1.0  # the buffer is (re)filled with q0 at the first period

    def _update(self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
                ) -> np.ndarray:
        if dt > 0.0:
            if dt != self._dt:
                self._setup(dt)
            N = self._N
            unwrap_onto(q, self._qu, self.wrap, self._qu, self._xi)
            p = self._pos = (self._pos - 1) % N
            self._buf[p] = self._qu
            self._buf[p + N] = self._qu
            np.dot(self._w, self._buf[p:p + N], out=self._theta)
        np.subtract(omega_d, self._theta, out=self._xi)
        return self._xi.copy()


__all__ = ["LeastSquaresEndpoint", "endpoint_weights"]

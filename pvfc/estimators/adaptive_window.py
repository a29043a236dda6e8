"""Adaptive windowing velocity estimator (first-order adaptive window, FOAW).

Source: F. Janabi-Sharifi, V. Hayward, C.-S. J. Chen, "Discrete-time adaptive windowing for
velocity estimation", IEEE Trans. Control Systems Technology 8(6), 2000 (the end-fit and the
best-fit first-order adaptive windows).

At each sample the window grows, m = 1, 2, ..., while a straight line over the last m + 1
readings stays within the uncertainty band d of every reading in the window, and stops at the
first m that fails (or at the largest window M); vartheta_k = the slope b_m of the last window
that passed. Slow motion gets a long window (quantization averaged out), fast or accelerating
motion a short one (little lag): no fixed window trades them off. The line is

* ``fit: end`` (end-fit FOAW): the line through the newest reading q_k and q_{k-m},
  b_m = (q_k - q_{k-m}) / (m T), tested on the readings between them::

      | q_{k-j} - (q_k - b_m j T) | <= d   for all 0 < j < m

* ``fit: best`` (best-fit FOAW, the default): the least-squares line through the m + 1
  readings, intercept a_m and slope b_m, tested on all of them,
  | q_{k-j} - (a_m - b_m j T) | <= d for 0 <= j <= m (less noisy: the slope averages the
  whole window).

Parameters: ``max_window`` (M T) [s] and ``band`` d [rad] (default: Delta/2 + 2 sigma from
the sensor, the half count of quantization plus the noise; at least 1e-9 rad for an ideal
sensor). Start: history filled with the past of a motion at vartheta_0 (default 0: q_0
throughout). On a continuous joint each reading is unwrapped next to the previous one.
Positions only; discrete only.

``feedforward: true`` (:mod:`pvfc.estimators._feedforward`): the windows are fitted to the
residual r = q - sum(T omega_d), nearly constant while the arm tracks omega_d (long windows),
and vartheta = omega_d + the slope.

Update: the band test of all (m, j) pairs at once on preallocated (M, M + 1, n) buffers
(O(M^2 n) per sample, no allocation).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from pvfc.estimators._params import (
    MeasurementModel,
    Param,
    feedforward_param,
    fill_history,
    joint_vector,
    unwrap_onto,
)
from pvfc.estimators.base import Estimator
from pvfc.exceptions import ConfigError

#: band floor for an ideal sensor [rad]
MIN_BAND = 1e-9


class AdaptiveWindow(Estimator):
    """First-order adaptive windowing, best-fit (default) or end-fit (Janabi-Sharifi et al. 2000).

    Args:
        n: number of joints.
        max_window: the longest window M T [s].
        band: uncertainty band d of a reading, scalar or (n,) [rad]; ``None``: from the sensor.
        fit: ``"best"`` (least-squares line) or ``"end"`` (line through the end points).
        measurement: the sensor model for the ``None`` default of ``band``.
    """

    name: ClassVar[str] = "adaptive_window"
    capabilities: ClassVar[frozenset[str]] = frozenset()
    description: ClassVar[str] = ("adaptive windowing, best-fit or end-fit FOAW (Janabi-Sharifi, "
                                  "Hayward & Chen 2000)")
    PARAMS: ClassVar[dict[str, Param]] = {
        "max_window": Param("s", 0.003, "longest window M T", maximum=10.0),
        "band": Param("rad", None, "uncertainty band d of a reading (null: Delta/2 + 2 sigma "
                      "from the sensor)", nullable=True),
        "fit": Param("", "best", "the window's line: least-squares ('best') or through its "
                     "end points ('end')", kind="choice", choices=("best", "end")),
        "feedforward": feedforward_param(True),
    }

    def __init__(self, n: int, max_window: float = 0.003, band: float | list[float] | None = None,
                 fit: str = "best", measurement: MeasurementModel | None = None) -> None:
        super().__init__(n)
        if fit not in ("best", "end"):
            raise ConfigError(f"estimator.params.fit: must be 'best' or 'end'; got {fit!r}")
        self.fit = fit
        if not (isinstance(max_window, (int, float)) and max_window > 0):
            raise ConfigError(f"estimator.params.max_window: must be > 0 [s]; got {max_window!r}")
        self.max_window = float(max_window)
        if band is None:
            b = (measurement or MeasurementModel.ideal(self.n)).band()
        else:
            b = joint_vector(band, self.n, "estimator.params.band")
        self.band = np.maximum(np.broadcast_to(b, (self.n,)), MIN_BAND).astype(float)
        self._dt = -1.0
        self._qu = np.zeros(self.n)
        self._theta = np.zeros(self.n)
        self._xi = np.empty(self.n)

    def samples(self, T: float) -> int:
        """The largest window M in samples at period T [s] (at least 1)."""
        return max(1, int(round(self.max_window / T)))

    def _setup(self, T: float) -> None:
        M, n = self.samples(T), self.n
        self._dt, self._M = T, M
        self._buf = np.empty((2 * (M + 1), n))
        fill_history(self._buf, self._qu, self._theta, T)
        self._pos = 0
        m = np.arange(1, M + 1, dtype=float)[:, None]  # window m (rows)
        j = np.arange(1, M + 1, dtype=float)[None, :]  # intermediate sample j (columns)
        self._R = np.where(j < m, j / m, 0.0)[:, :, None]  # j/m for j < m
        self._mask = np.broadcast_to((j < m)[:, :, None], (M, M, n)).copy()
        self._band3 = np.broadcast_to(self.band, (M, M, n)).copy()
        self._g = np.empty((M, n))
        self._D = np.empty((M, M, n))
        self._B = np.empty((M, M, n), dtype=bool)
        self._fail = np.empty((M, n), dtype=bool)
        self._count = np.empty(n, dtype=np.intp)
        self._idx = np.empty(n, dtype=np.intp)
        self._cols = np.arange(n, dtype=np.intp)
        self._slope = np.empty(n)
        self._inv_mT = 1.0 / (np.arange(1, M + 1, dtype=float) * T)
        self._scale = np.empty(n)
        if self.fit == "best":
            # least-squares line over samples j = 0..m (times -j T) for every window m
            Wa = np.zeros((M, M + 1))
            Wb = np.zeros((M, M + 1))
            for mm in range(1, M + 1):
                V = np.vander(-np.arange(mm + 1, dtype=float) * T, 2, increasing=True)
                P = np.linalg.pinv(V)
                Wa[mm - 1, : mm + 1] = P[0]
                Wb[mm - 1, : mm + 1] = P[1]
            self._Wa, self._Wb = Wa, Wb
            jj = np.arange(M + 1, dtype=float)[None, :]
            self._jT = (jj * T)[:, :, None]  # (1, M + 1, 1)
            self._mask_b = np.broadcast_to((jj <= m)[:, :, None], (M, M + 1, n)).copy()
            self._band_b = np.broadcast_to(self.band, (M, M + 1, n)).copy()
            self._A = np.empty((M, n))
            self._Bs = np.empty((M, n))
            self._Db = np.empty((M, M + 1, n))
            self._Bb = np.empty((M, M + 1, n), dtype=bool)

    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        self._qu[:] = q0
        self._theta[:] = qdot0
        self._dt = -1.0

    def _update(self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
                ) -> np.ndarray:
        if dt > 0.0:
            if dt != self._dt:
                self._setup(dt)
            self._estimate(q)
        np.subtract(omega_d, self._theta, out=self._xi)
        return self._xi.copy()

    def _estimate(self, q: np.ndarray) -> None:
        M, n = self._M, self.n
        W = M + 1
        unwrap_onto(q, self._qu, self.wrap, self._qu, self._xi)
        p = self._pos = (self._pos - 1) % W
        self._buf[p] = self._qu
        self._buf[p + W] = self._qu
        h = self._buf[p:p + W]  # newest first: h[j] = q_{k-j}
        if self.fit == "best":
            self._best_fit(h)
            return
        g, D, B, fail = self._g, self._D, self._B, self._fail
        np.subtract(h[1:], h[0], out=g)  # g[j-1] = q_{k-j} - q_k
        # deviation of q_{k-j} from the line through q_k and q_{k-m}: g_j - (j/m) g_m
        np.multiply(self._R, g[:, None, :], out=D)
        np.subtract(g[None, :, :], D, out=D)
        np.abs(D, out=D)
        np.greater(D, self._band3, out=B)
        np.logical_and(B, self._mask, out=B)
        np.logical_or.reduce(B, axis=1, out=fail)  # window m fails somewhere
        np.logical_or.accumulate(fail, axis=0, out=fail)  # ... or a shorter one did
        np.logical_not(fail, out=fail)
        np.sum(fail, axis=0, out=self._count)  # the passing windows: m = 1..count
        # slope b_m = -g_m / (m T) of the longest passing window (m = count >= 1)
        np.subtract(self._count, 1, out=self._idx)
        np.take(self._inv_mT, self._idx, out=self._scale)
        self._idx *= n
        self._idx += self._cols
        np.take(g.reshape(-1), self._idx, out=self._slope)
        np.multiply(self._slope, self._scale, out=self._theta)
        np.negative(self._theta, out=self._theta)

    def _best_fit(self, h: np.ndarray) -> None:
        """Best-fit FOAW: least-squares lines of every window, the band test on all samples."""
        A, Bs, D, B, fail, n = self._A, self._Bs, self._Db, self._Bb, self._fail, self.n
        np.matmul(self._Wa, h, out=A)  # intercepts a_m (M, n)
        np.matmul(self._Wb, h, out=Bs)  # slopes b_m (M, n) [rad/s]
        # deviation of q_{k-j} from the line a_m + b_m (-j T): h_j - a_m + b_m j T
        np.multiply(Bs[:, None, :], self._jT, out=D)
        D += h[None, :, :]
        D -= A[:, None, :]
        np.abs(D, out=D)
        np.greater(D, self._band_b, out=B)
        np.logical_and(B, self._mask_b, out=B)
        np.logical_or.reduce(B, axis=1, out=fail)
        np.logical_or.accumulate(fail, axis=0, out=fail)
        np.logical_not(fail, out=fail)
        np.sum(fail, axis=0, out=self._count)
        np.subtract(self._count, 1, out=self._idx)
        self._idx *= n
        self._idx += self._cols
        np.take(Bs.reshape(-1), self._idx, out=self._theta)

    def window_samples(self) -> np.ndarray:
        """The window m chosen at the last sample, per joint (n,)."""
        return self._count.copy()


__all__ = ["AdaptiveWindow"]

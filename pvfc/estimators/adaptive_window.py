"""Adaptive windowing velocity estimator (first-order end-fit FOAW).

Source: F. Janabi-Sharifi, V. Hayward, C.-S. J. Chen, "Discrete-time adaptive windowing for
velocity estimation", IEEE Trans. Control Systems Technology 8(6), 2000 (the end-fit
first-order adaptive window).

At each sample the window grows, m = 1, 2, ..., while the straight line through the newest
reading q_k and the reading m samples back, q_{k-m}, stays within the uncertainty band d of
every reading between them::

    | q_{k-j} - (q_k - b_m j T) | <= d   for all 0 < j < m,    b_m = (q_k - q_{k-m}) / (m T)

and stops at the first m that fails (or at the largest window M); vartheta_k = b_m of the last
window that passed. Slow motion gets a long window (quantization averaged out), fast or
accelerating motion a short one (little lag): no fixed window trades them off.

Parameters: ``max_window`` (M T) [s] and ``band`` d [rad] (default: Delta/2 + 2 sigma from
the sensor, the half count of quantization plus the noise; at least 1e-9 rad for an ideal
sensor). Start: history filled with q_0 (vartheta_0 = 0). On a continuous joint each reading is
unwrapped next to the previous one. Positions only; discrete only.

Update: the band test of all (m, j) pairs at once on preallocated (M, M, n) buffers (O(M^2 n)
per sample, no allocation).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from pvfc.estimators._params import MeasurementModel, Param, joint_vector, unwrap_onto
from pvfc.estimators.base import Estimator
from pvfc.exceptions import ConfigError

#: band floor for an ideal sensor [rad]
MIN_BAND = 1e-9


class AdaptiveWindow(Estimator):
    """End-fit first-order adaptive windowing (Janabi-Sharifi, Hayward & Chen 2000).

    Args:
        n: number of joints.
        max_window: the longest window M T [s].
        band: uncertainty band d of a reading, scalar or (n,) [rad]; ``None``: from the sensor.
        measurement: the sensor model for the ``None`` default of ``band``.
    """

    name: ClassVar[str] = "adaptive_window"
    capabilities: ClassVar[frozenset[str]] = frozenset()
    description: ClassVar[str] = ("adaptive windowing, end-fit FOAW (Janabi-Sharifi, Hayward "
                                  "& Chen 2000)")
    PARAMS: ClassVar[dict[str, Param]] = {
        "max_window": Param("s", 0.02, "longest window M T"),
        "band": Param("rad", None, "uncertainty band d of a reading (null: Delta/2 + 2 sigma "
                      "from the sensor)", nullable=True),
    }

    def __init__(self, n: int, max_window: float = 0.02, band: float | list[float] | None = None,
                 measurement: MeasurementModel | None = None) -> None:
        super().__init__(n)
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
        self._buf[:] = self._qu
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

    def window_samples(self) -> np.ndarray:
        """The window m chosen at the last sample, per joint (n,)."""
        return self._count.copy()


__all__ = ["AdaptiveWindow"]

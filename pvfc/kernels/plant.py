"""The plant's RK4 stage arithmetic as one compiled kernel between Pinocchio's ABA calls.

:meth:`pvfc.sim.plant.Plant.rk4` integrates (2) by classical RK4 with the torque held; each of
the four stages is one ABA call (Pinocchio, unchanged) and a few n-vector updates. The updates
are the same formulas as the NumPy form of ``Plant.rk4`` in the same order (so equal to the
last bit: no FMA contraction without fastmath), fused into :func:`_stage`, which also forms the
next stage's net torque tau - F_v v (- F_c tanh(v / v_eps)).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pvfc.kernels import numba_module

_nb = numba_module()
_jit = _nb.njit(cache=True, error_model="numpy", nogil=True)

__all__ = ["CompiledRK4"]


@_jit
def _net(tau, v, fv, fc, veps, coulomb, out):
    n = tau.shape[0]
    for i in range(n):
        t = tau[i] - fv[i] * v[i]
        if coulomb:
            t = t - fc[i] * math.tanh(v[i] / veps)
        out[i] = t


@_jit
def _start(q, qd, tau, fv, fc, veps, coulomb, S, qs, vs, ts):
    """Stage 1's inputs: (q, qd, net torque); S rows: q, qd, v2, v3, v4, a1, a2, a3."""
    n = q.shape[0]
    for i in range(n):
        S[0, i] = q[i]
        S[1, i] = qd[i]
        qs[i] = q[i]
        vs[i] = qd[i]
    _net(tau, vs, fv, fc, veps, coulomb, ts)


@_jit
def _stage(k, a, h, tau, fv, fc, veps, coulomb, S, qs, vs, ts):
    """After stage k's acceleration a: the next stage's (q, v, net torque), or the RK4 update.

    Returns 1 after stage 4 (S[0], S[1] hold the new q, qd; qs, vs, ts stage 1 of the next
    step), else 0.
    """
    n = a.shape[0]
    h2 = 0.5 * h
    h6 = h / 6.0
    q, qd = S[0], S[1]
    if k == 0:
        for i in range(n):
            S[5, i] = a[i]
            S[2, i] = qd[i] + h2 * a[i]  # v2
            qs[i] = q[i] + h2 * qd[i]
            vs[i] = S[2, i]
    elif k == 1:
        for i in range(n):
            S[6, i] = a[i]
            S[3, i] = qd[i] + h2 * a[i]  # v3
            qs[i] = q[i] + h2 * S[2, i]
            vs[i] = S[3, i]
    elif k == 2:
        for i in range(n):
            S[7, i] = a[i]
            S[4, i] = qd[i] + h * a[i]  # v4
            qs[i] = q[i] + h * S[3, i]
            vs[i] = S[4, i]
    else:
        for i in range(n):
            qn = q[i] + h6 * (qd[i] + 2.0 * (S[2, i] + S[3, i]) + S[4, i])
            vn = qd[i] + h6 * (S[5, i] + 2.0 * (S[6, i] + S[7, i]) + a[i])
            S[0, i] = qn
            S[1, i] = vn
            qs[i] = qn
            vs[i] = vn
    _net(tau, vs, fv, fc, veps, coulomb, ts)
    return 1 if k == 3 else 0


class CompiledRK4:
    """``Plant.rk4`` on the compiled stage kernel (four ABA calls per step, as before).

    Args:
        plant: the :class:`pvfc.sim.plant.Plant`.
    """

    def __init__(self, plant: Any) -> None:
        n = plant.n
        self._aba = plant._ws.forward_dynamics_at
        self._fv = np.ascontiguousarray(plant.F_v, dtype=np.float64)
        self._fc = np.ascontiguousarray(plant.F_c, dtype=np.float64)
        self._veps = float(plant.v_eps)
        self._coulomb = bool(plant._coulomb)
        self._S = np.zeros((8, n))
        self._n = n

    def __call__(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float,
                 steps: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Advance (q [rad], qd [rad/s]) by ``steps`` RK4 steps of h [s] under tau [N m]."""
        n = self._n
        S, fv, fc, veps, cl, aba = self._S, self._fv, self._fc, self._veps, self._coulomb, self._aba
        f8 = np.float64
        tau = np.ascontiguousarray(tau, dtype=f8)
        qs, vs, ts = np.empty(n), np.empty(n), np.empty(n)
        _start(np.ascontiguousarray(q, dtype=f8), np.ascontiguousarray(qd, dtype=f8), tau,
               fv, fc, veps, cl, S, qs, vs, ts)
        for _ in range(steps):
            for k in range(4):
                # ABA reads its inputs before returning: the buffers are rewritten next
                _stage(k, aba(qs, vs, ts), h, tau, fv, fc, veps, cl, S, qs, vs, ts)
        return S[0].copy(), S[1].copy()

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
_jit = _nb.njit(cache=True, error_model="numpy")

__all__ = ["CompiledRK4"]


@_jit
def _net(tau, v, P, out):
    """out = tau - F_v v (- F_c tanh(v / v_eps)); P rows: F_v, F_c, (v_eps, coulomb, ...)."""
    n = tau.shape[0]
    veps = P[2, 0]
    coulomb = P[2, 1] != 0.0
    for i in range(n):
        t = tau[i] - P[0, i] * v[i]
        if coulomb:
            t = t - P[1, i] * math.tanh(v[i] / veps)
        out[i] = t


@_jit
def _start(q, qd, tau, S, P):
    """Stage 1's inputs. S rows: q, qd, v2, v3, v4, a1, a2, a3, then the stage's q, v, tau."""
    n = q.shape[0]
    for i in range(n):
        S[0, i] = q[i]
        S[1, i] = qd[i]
        S[8, i] = q[i]
        S[9, i] = qd[i]
    _net(tau, S[9], P, S[10])


@_jit
def _stage(k, a, tau, h, S, P):
    """After stage k's acceleration a: the next stage's (q, v, net torque) in S[8:11].

    After stage 4 (k = 3) S[0], S[1] hold the new q, qd and S[8:11] the next step's stage 1.
    """
    n = a.shape[0]
    h2 = 0.5 * h
    h6 = h / 6.0
    q, qd, qs, vs = S[0], S[1], S[8], S[9]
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
    _net(tau, vs, P, S[10])


class CompiledRK4:
    """``Plant.rk4`` on the compiled stage kernel (four ABA calls per step, as before).

    Args:
        plant: the :class:`pvfc.sim.plant.Plant`.
    """

    def __init__(self, plant: Any) -> None:
        n = plant.n
        ws = plant._ws
        if ws._identity:  # angles are Pinocchio's configuration: call ABA itself
            import functools

            import pinocchio as pin

            self._aba = functools.partial(pin.aba, ws._model, ws._data)
        else:
            self._aba = ws.forward_dynamics_at
        P = np.zeros((3, max(n, 2)))
        P[0, :n] = plant.F_v
        P[1, :n] = plant.F_c
        P[2, 0] = float(plant.v_eps)
        P[2, 1] = 1.0 if plant._coulomb else 0.0
        self._P = P
        self._S = S = np.zeros((11, n))
        self._stage_views = (S[8], S[9], S[10])  # ABA's inputs: rows of S, made once

    def __call__(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float,
                 steps: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Advance (q [rad], qd [rad/s]) by ``steps`` RK4 steps of h [s] under tau [N m]."""
        S, P, aba = self._S, self._P, self._aba
        qs, vs, ts = self._stage_views
        f8 = np.float64
        tau = np.ascontiguousarray(tau, dtype=f8)
        _start(np.ascontiguousarray(q, dtype=f8), np.ascontiguousarray(qd, dtype=f8), tau, S, P)
        h = float(h)
        for _ in range(steps):
            # ABA reads its inputs before returning: the stage rows are rewritten next
            _stage(0, aba(qs, vs, ts), tau, h, S, P)
            _stage(1, aba(qs, vs, ts), tau, h, S, P)
            _stage(2, aba(qs, vs, ts), tau, h, S, P)
            _stage(3, aba(qs, vs, ts), tau, h, S, P)
        return S[0].copy(), S[1].copy()

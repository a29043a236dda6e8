"""The plant's RK4 stage arithmetic as one compiled kernel between Pinocchio's ABA calls.

:meth:`pvfc.sim.plant.Plant.rk4` integrates (2) by classical RK4 with the torque held; each of
the four stages is one ABA call (Pinocchio, unchanged) and a few n-vector updates. The updates
are the same formulas as the NumPy form of ``Plant.rk4`` in the same order (so equal to the
last bit: no FMA contraction without fastmath), fused into :func:`stage`, which also forms the
next stage's net torque tau - F_v v (- F_c tanh(v / v_eps)).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pvfc.kernels._numba import decorators

_jit, _ = decorators()

__all__ = ["CompiledRK4"]


#: rows of the RK4 state S (one (ROWS, max(n, 5)) array; a stage kernel's only array)
(R_Q, R_QD, R_V2, R_V3, R_V4, R_A1, R_A2, R_A3, R_QS, R_VS, R_TS, R_TAU, R_FV, R_FC,
 R_PAR) = range(15)
R_Z = 15  # the sensor's reading of q (the fused loop, pvfc.kernels.period)
R_VEPS = 16  # v_eps per joint [rad/s] (issue 28: widened on a joint too light for it)
ROWS = 17
#: R_PAR row: the step h [s], v_eps [rad/s], Coulomb on (1.0) / off (0.0); the fused loop's
#: control period T [s] and its sample counter k (pvfc.kernels.period)
P_H, P_VEPS, P_COULOMB, P_PERIOD, P_SAMPLE = 0, 1, 2, 3, 4


@_jit
def _net(S, n):
    """S[R_TS] = tau - F_v v (- F_c tanh(v / v_eps)) at the stage velocity v = S[R_VS]."""
    coulomb = S[R_PAR, P_COULOMB] != 0.0
    for i in range(n):
        t = S[R_TAU, i] - S[R_FV, i] * S[R_VS, i]
        if coulomb:
            t = t - S[R_FC, i] * math.tanh(S[R_VS, i] / S[R_VEPS, i])
        S[R_TS, i] = t


@_jit
def start(q, qd, tau, S):
    """A step from (q, qd) under the held tau: stage 1's inputs (q, qd, net torque) in S."""
    n = q.shape[0]
    for i in range(n):
        S[R_Q, i] = q[i]
        S[R_QD, i] = qd[i]
        S[R_QS, i] = q[i]
        S[R_VS, i] = qd[i]
        S[R_TAU, i] = tau[i]
    _net(S, n)


@_jit
def stage(k, a, S):
    """After stage k's acceleration a: the next stage's (q, v, net torque) in S.

    After stage 4 (k = 3) S[R_Q], S[R_QD] hold the new q, qd and the stage rows the next
    step's stage 1 (same held torque).
    """
    n = a.shape[0]
    h = S[R_PAR, P_H]
    h2 = 0.5 * h
    h6 = h / 6.0
    q, qd, qs, vs = S[R_Q], S[R_QD], S[R_QS], S[R_VS]
    if k == 0:
        for i in range(n):
            S[R_A1, i] = a[i]
            S[R_V2, i] = qd[i] + h2 * a[i]  # v2
            qs[i] = q[i] + h2 * qd[i]
            vs[i] = S[R_V2, i]
    elif k == 1:
        for i in range(n):
            S[R_A2, i] = a[i]
            S[R_V3, i] = qd[i] + h2 * a[i]  # v3
            qs[i] = q[i] + h2 * S[R_V2, i]
            vs[i] = S[R_V3, i]
    elif k == 2:
        for i in range(n):
            S[R_A3, i] = a[i]
            S[R_V4, i] = qd[i] + h * a[i]  # v4
            qs[i] = q[i] + h * S[R_V3, i]
            vs[i] = S[R_V4, i]
    else:
        for i in range(n):
            qn = q[i] + h6 * (qd[i] + 2.0 * (S[R_V2, i] + S[R_V3, i]) + S[R_V4, i])
            vn = qd[i] + h6 * (S[R_A1, i] + 2.0 * (S[R_A2, i] + S[R_A3, i]) + a[i])
            S[R_Q, i] = qn
            S[R_QD, i] = vn
            qs[i] = qn
            vs[i] = vn
    _net(S, n)


def aba_function(ws: Any) -> Any:
    """ABA (q, v, tau) -> qddot of a robot workspace.

    Pinocchio's own where the joint angles are its configuration, else the workspace's map.
    """
    if ws._identity:
        import functools

        import pinocchio as pin

        return functools.partial(pin.aba, ws._model, ws._data)
    return ws.forward_dynamics_at


def state_array(plant: Any) -> np.ndarray:
    """A zeroed RK4 state S (see the ``R_*`` rows) holding the plant's friction parameters."""
    n = plant.n
    S = np.zeros((ROWS, max(n, 5)))
    S[R_FV, :n] = plant.F_v
    S[R_FC, :n] = plant.F_c
    veps = np.broadcast_to(np.asarray(plant.v_eps, dtype=float), (n,))
    S[R_VEPS, :n] = veps
    S[R_PAR, P_VEPS] = float(np.min(veps))
    S[R_PAR, P_COULOMB] = 1.0 if plant._coulomb else 0.0
    return S


class CompiledRK4:
    """``Plant.rk4`` on the compiled stage kernel (four ABA calls per step, as before).

    Args:
        plant: the :class:`pvfc.sim.plant.Plant`.
    """

    def __init__(self, plant: Any) -> None:
        n = plant.n
        self._aba = aba_function(plant._ws)
        self._S = S = state_array(plant)
        # ABA's inputs: rows of S, made once
        self._stage_views = (S[R_QS, :n], S[R_VS, :n], S[R_TS, :n])
        self._rows = (S[R_Q, :n], S[R_QD, :n])
        self._h = 0.0

    def __call__(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float,
                 steps: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Advance (q [rad], qd [rad/s]) by ``steps`` RK4 steps of h [s] under tau [N m]."""
        S, aba = self._S, self._aba
        qs, vs, ts = self._stage_views
        f8 = np.float64
        if h != self._h:
            S[R_PAR, P_H] = self._h = float(h)
        start(np.ascontiguousarray(q, dtype=f8), np.ascontiguousarray(qd, dtype=f8),
              np.ascontiguousarray(tau, dtype=f8), S)
        for _ in range(steps):
            # ABA reads its inputs before returning: the stage rows are rewritten next
            stage(0, aba(qs, vs, ts), S)
            stage(1, aba(qs, vs, ts), S)
            stage(2, aba(qs, vs, ts), S)
            stage(3, aba(qs, vs, ts), S)
        q_new, qd_new = self._rows
        return q_new.copy(), qd_new.copy()

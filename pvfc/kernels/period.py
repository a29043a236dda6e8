"""The sampled simulation's control period as Pinocchio calls and a few compiled kernels.

:func:`pvfc.sim.loop.simulate` (sampled mode) calls, every period T, the plant's
:meth:`~pvfc.sim.plant_base.PlantBase.advance`, the sensor's ``read`` and the controller's
``step``, then logs the sample. Each of those is a Python call that unpacks its inputs,
allocates its outputs and dispatches its own kernels; together they cost several times the
Pinocchio calls of the period for a small arm. :class:`FusedLoop` runs the same period on
shared, persistent arrays:

1. the plant's RK4 (:mod:`pvfc.kernels.plant`: four ABA calls per step, each followed by the
   ``stage`` kernel); the last stage of the period (:func:`stage_end`) also checks the state
   (finite, joint speed under ``simulation.max_joint_speed``) and forms the encoder reading
   z = round(q / r) r (:meth:`pvfc.sim.sensor.Encoder.quantize`);
2. the controller's step at z (:mod:`pvfc.kernels.step`: frame Jacobian and placement,
   ``resolve``, the Jacobian's time variation, ``accelerate``, RNEA);
3. :func:`handoff`: the torque (19), the next period's held torque in the plant's RK4 state,
   and the sample's log row.

The kernels are the same functions the general path calls (``stage``, ``resolve``,
``accelerate``, ``torque``), composed, so the fused period computes exactly what the general
loop computes (``tests/test_fused_loop.py`` requires equal results to the last bit). It is
used only where it stands for the general loop: the compiled step with a kernel for the field
and the estimator (RNEA path), the Pinocchio plant with its compiled RK4 and no disturbance,
a noise-free encoder without delay, every sample logged, no safety layer and no real-time
clock (:func:`fused_loop`); everything else runs the general loop.

The log row layout (``block``, one row per sample) is :class:`pvfc.sim.record._Log`'s:
``t | q (n) | qdot (n) | z (n) | omega_d (n) | xi (n) | tau (n) | v (m) | saturated | scale``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

import pvfc.kernels._lawk as K
import pvfc.kernels.plant as P
from pvfc.capabilities import own_method
from pvfc.exceptions import PvfcError
from pvfc.kernels._numba import decorators, entry
from pvfc.kernels.step import CONTROLLER

_jit, _ = decorators()

__all__ = ["FusedLoop", "fused_loop"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@_jit
def stage_end(a, S, sens):
    """The period's last RK4 stage, the state check and the encoder reading (into S[R_Z]).

    ``sens``: (max joint speed [rad/s], 1.0 if quantized else 0.0, resolution (n) [rad]).
    Returns 0, 1 (a joint speed above the limit) or 2 (the state is not finite).
    """
    P.stage(3, a, S)
    n = a.shape[0]
    total = 0.0
    for i in range(n):
        total += S[P.R_QD, i]
    for i in range(n):
        total += S[P.R_Q, i]
    if not math.isfinite(total):
        return 2
    speed = 0.0
    for i in range(n):
        s = abs(S[P.R_QD, i])
        if s > speed:
            speed = s
    if not speed <= sens[0]:
        return 1
    if sens[1] != 0.0:
        for i in range(n):
            r = sens[2 + i]
            S[P.R_Z, i] = np.round(S[P.R_Q, i] / r) * r
    else:
        for i in range(n):
            S[P.R_Z, i] = S[P.R_Q, i]
    return 0


@_jit
def handoff(buf, io, tau_ff, S, L):
    """Torque (19) into ``io``; the next period's held torque in S; the log row of sample k.

    k = S[R_PAR, P_SAMPLE] + 1 (counted here), its time k T (T = S[R_PAR, P_PERIOD]), its row
    ``L[k]``. Returns the torque kernel's status (0, 1 saturated, -1 not finite: nothing else
    is done, k is not counted).
    """
    sat = int(K.torque(buf, tau_ff, io)[0])
    if sat < 0:
        return sat
    row = int(S[P.R_PAR, P.P_SAMPLE]) + 1
    S[P.R_PAR, P.P_SAMPLE] = row
    t = row * S[P.R_PAR, P.P_PERIOD]
    n, m = int(buf[K.I_N]), int(buf[K.I_M])
    b = m + int(buf[K.I_NY])
    for i in range(n):  # pvfc.kernels.plant.start from the state in S
        S[P.R_TAU, i] = io[b + 3 * n + i]
        S[P.R_QS, i] = S[P.R_Q, i]
        S[P.R_VS, i] = S[P.R_QD, i]
    P._net(S, n)
    r = L[row]
    r[0] = t
    for i in range(n):
        r[1 + i] = S[P.R_Q, i]
        r[1 + n + i] = S[P.R_QD, i]
        r[1 + 2 * n + i] = S[P.R_Z, i]
        r[1 + 3 * n + i] = io[b + i]  # omega_d
        r[1 + 4 * n + i] = io[b + 2 * n + i]  # xi
        r[1 + 5 * n + i] = io[b + 3 * n + i]  # tau
    for i in range(m):
        r[1 + 6 * n + i] = io[i]  # v
    r[1 + 6 * n + m] = float(sat)
    r[2 + 6 * n + m] = buf[int(buf[K.I_CFLEN]) + K.W_SCALE]
    return sat


def fused_loop(controller: Any, plant: Any, sensor: Any, log_every: int) -> FusedLoop | None:
    """The fused period for this (reset) controller, plant and sensor, or None (general loop).

    None unless every part is one the kernels stand for: the controller's compiled step with
    kernels for its field and estimator on the RNEA path (angles are Pinocchio's
    configuration, n >= 2), :meth:`step` not overridden or wrapped; the Pinocchio plant's
    compiled RK4 (:func:`pvfc.kernels.plant_rk4`) with no disturbance and its protocol
    methods not overridden; a noise-free :class:`~pvfc.sim.sensor.Encoder` without delay; every
    sample logged (``log_every`` = 1).
    """
    cs = getattr(controller, "_compiled", None)
    if cs is None or log_every != 1:
        return None
    if (not own_method(controller, "step", CONTROLLER)
            or cs.estimator_code == 0 or cs.field_program is None or cs._explicit or cs._n1
            or cs._cmap is not None):
        return None
    if getattr(plant, "disturbance", None) is not None or getattr(
            plant, "_compiled_rk4", None) is None or not plant._ws._identity or not all(
            own_method(plant, name, owner) for name, owner in (
                ("advance", "pvfc.sim.plant_base.PlantBase"), ("integrate", "pvfc.sim.plant.Plant"),
                ("rk4", "pvfc.sim.plant.Plant"))):
        return None
    if not all(own_method(sensor, name, "pvfc.sim.sensor.Encoder") for name in ("read", "quantize")
               ) or sensor._noisy or sensor.delay:
        return None
    return FusedLoop(cs, plant, sensor)


class FusedLoop:
    """One sampled run's control periods on persistent arrays (see the module docstring).

    Args:
        cstep: the controller's :class:`~pvfc.kernels.step.CompiledStep` (after ``reset``).
        plant: the :class:`~pvfc.sim.plant.Plant` (its robot may differ from the controller's).
        sensor: the :class:`~pvfc.sim.sensor.Encoder` (noise-free, no delay).
    """

    def __init__(self, cstep: Any, plant: Any, sensor: Any) -> None:
        self._cs = cstep
        self._plant = plant
        n = plant.n
        self.n = n
        self._S = P.state_array(plant)
        res = sensor.resolution
        self._sens = np.zeros(2 + n)
        self._sens[1] = 0.0 if res is None else 1.0
        if res is not None:
            self._sens[2:] = res
        self._io = np.zeros(cstep.io_width)

    def run(self, block: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
            steps: int, T: float, substeps: int, vmax: float, progress: Any = None,
            report: int = 1) -> tuple[int, str | None, Any]:
        """Periods 1..steps from the state (q [rad], qd [rad/s]) under the first torque [N m].

        Row k of ``block`` receives sample k (row 0, the start, is the caller's).

        Returns:
            (k, stop, detail): the last period reached and why it ended: ``None`` (all
            done), ``"speed"`` (detail: the joint speed [rad/s], nan if the state is not
            finite; row k holds the state with the previous sample's reading and outputs
            when the speed is finite), ``"error"`` (detail: the :class:`PvfcError` the step
            raised; row k not written) or ``"interrupt"`` (Ctrl-C; detail: the last period whose
            row was written).
        """
        cs, S, io, n = self._cs, self._S, self._io, self.n
        (_, _, _, ci, buf, _, model, data, fid, _, _, est, _, _, _, _, _, _, wfree,
         _, slices, _, _) = cs._ctx
        if est._kernel_owner is not cs:
            cs._claim_estimator()
        pm, pd = self._plant._ws._model, self._plant._ws._data
        sens = self._sens
        sens[0] = vmax
        S[P.R_PAR, P.P_H] = T / substeps
        S[P.R_PAR, P.P_PERIOD] = T
        S[P.R_PAR, P.P_SAMPLE] = 0.0
        f8 = np.float64
        P.start(np.ascontiguousarray(q, dtype=f8), np.ascontiguousarray(qd, dtype=f8),
                np.ascontiguousarray(tau, dtype=f8), S)
        qs, vs, ts, z = S[P.R_QS, :n], S[P.R_VS, :n], S[P.R_TS, :n], S[P.R_Z, :n]
        wd, acc = cs._wd_view, cs._acc_view  # the work's io block (the kernels write them)
        aba, cfj, jjtv, gfjtv, rnea = (pin.aba, pin.computeFrameJacobian,
                                      pin.computeJointJacobiansTimeVariation,
                                      pin.getFrameJacobianTimeVariation, pin.rnea)
        # the kernels' entry points for these arrays' types (pvfc.kernels.entry): ABA's and
        # RNEA's results sampled here, the rest are this loop's own arrays
        a0 = aba(pm, pd, qs, vs, ts)
        stage, end = entry(P.stage, 0, a0, S), entry(stage_end, a0, S, sens)
        hand = entry(handoff, buf, io, rnea(model, data, z, wd, acc), S, block)
        resolve, accelerate = cs.resolve, cs.accelerate
        Pf, live = cs._P, cs._live
        # J' along the unscaled omega_d (resolve keeps it in wfree: equal to omega_d where the
        # velocity limit does not act), as the compiled step does
        wj = wd if wfree is None else wfree
        sub1 = range(substeps - 1)
        k = done = 0
        try:
            for k in range(1, steps + 1):
                for _ in sub1:
                    stage(0, aba(pm, pd, qs, vs, ts), S)
                    stage(1, aba(pm, pd, qs, vs, ts), S)
                    stage(2, aba(pm, pd, qs, vs, ts), S)
                    stage(3, aba(pm, pd, qs, vs, ts), S)
                stage(0, aba(pm, pd, qs, vs, ts), S)
                stage(1, aba(pm, pd, qs, vs, ts), S)
                stage(2, aba(pm, pd, qs, vs, ts), S)
                st = end(aba(pm, pd, qs, vs, ts), S, sens)
                if st:
                    return k, "speed", self._diverged(block, k, T, st)
                J6 = cfj(model, data, z, fid, _LWA)
                # the frame's placement, updated by computeFrameJacobian
                st = resolve(buf, z, J6, Pf if live else cs.placement())
                if st:
                    try:
                        cs._resolve_failed(st, z.copy(), J6)
                    except PvfcError as exc:
                        return k, "error", exc
                jjtv(model, data, z, wj)
                accelerate(buf, gfjtv(model, data, fid, _LWA), T)
                if hand(buf, io, rnea(model, data, z, wd, acc), S, block) < 0:
                    return k, "error", cs.torque_error(io[slices[5]], z)
                done = k
                if progress is not None and k % report == 0:
                    progress(k / steps)
        except KeyboardInterrupt:
            return k, "interrupt", done
        finally:
            self._settle(k)
        return steps, None, None

    def _diverged(self, block: np.ndarray, k: int, T: float, status: int) -> float:
        """Row k after a stop on the state check: the state with the last reading/outputs."""
        n, S = self.n, self._S
        qd = S[P.R_QD, :n]
        if status == 2:
            return math.nan
        block[k] = block[k - 1]
        block[k, 0] = k * T
        block[k, 1 : 1 + n] = S[P.R_Q, :n]
        block[k, 1 + n : 1 + 2 * n] = qd
        return float(np.max(np.abs(qd)))

    def _settle(self, k: int) -> None:
        """Hand the state back: the plant's (q, qdot, tick) and the workspace's last q."""
        n, S, plant = self.n, self._S, self._plant
        plant._q, plant._qd = S[P.R_Q, :n].copy(), S[P.R_QD, :n].copy()
        plant._tick += k
        self._cs._ws._qp[:] = S[P.R_Z, :n]  # in place: the compiled step's q block

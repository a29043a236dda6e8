"""The robot plant (2): M(q) qddot + C(q, qdot) qdot + g(q) + F_v qdot (+ F_c sgn) = tau.

Integrated with Pinocchio's ABA (through the robot layer) by fixed-step classical Runge-Kutta 4
with the torque held constant (zero-order hold) over each step. Coulomb friction, when set, is the
smooth F_c tanh(qdot / v_eps) so that a fixed-step integrator stays accurate (v_eps is the robot's
``coulomb_smoothing``, 0.01 rad/s by default).

A plant can differ from the controller's model (model mismatch): it is built from its own robot
object, e.g. ``robot.with_payload(...)`` or :func:`pvfc.sim.mismatch.mismatched_robot`, and its
own friction. It implements the plant protocol of :mod:`pvfc.sim.plant_base` (engine
``pinocchio``; the MuJoCo engine is :mod:`pvfc.sim.plant_mujoco`).
"""

from __future__ import annotations

import math

import numpy as np

from pvfc import kernels as _kernels
from pvfc.exceptions import ConfigError
from pvfc.sim.plant_base import PlantBase


class Plant(PlantBase):
    """Rigid-body arm with viscous (and optional Coulomb) joint friction.

    Args:
        robot: the robot whose dynamics are simulated (a :class:`pvfc.robot.Robot`).
        friction_viscous: F_v (n,) [N m s/rad]; default the robot's.
        friction_coulomb: F_c (n,) [N m]; default the robot's (often zero).
        coulomb_velocity: v_eps of the tanh smoothing [rad/s].
        disturbance: a process force (:class:`pvfc.sim.disturbance.Disturbance`) or None.
    """

    name = "pinocchio"
    #: ``kernel``: the compiled RK4 stages (pvfc.kernels.plant) stand for :meth:`acceleration`;
    #: a subclass overriding it without declaring ``kernel`` again integrates in NumPy
    capabilities = frozenset({"continuous", "kernel"})

    def __init__(
        self,
        robot,
        friction_viscous: np.ndarray | float | None = None,
        friction_coulomb: np.ndarray | float | None = None,
        coulomb_velocity: float | None = None,
        disturbance=None,
    ) -> None:
        n = robot.n
        self.disturbance = disturbance
        self.robot = robot
        self.n = n
        self._set_friction(robot, friction_viscous, friction_coulomb)
        if coulomb_velocity is None:
            coulomb_velocity = float(getattr(robot, "coulomb_smoothing", 0.01))
        if np.any(self.F_v < 0) or np.any(self.F_c < 0) or coulomb_velocity <= 0:
            raise ConfigError(
                "plant friction must be >= 0 (viscous [N m s/rad], Coulomb [N m]) and the "
                f"Coulomb smoothing velocity > 0; got F_v={self.F_v}, F_c={self.F_c}, "
                f"v_eps={coulomb_velocity}"
            )
        self._coulomb = bool(np.any(self.F_c))
        self.v_eps = float(coulomb_velocity)
        self._ws = robot.workspace()
        self._fv = self.F_v.tolist()
        self._fc = self.F_c.tolist()
        self._compiled_rk4 = _kernels.plant_rk4(self)  # None: the NumPy / plain-float forms

    def acceleration(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """qddot [rad/s^2] from (2) at state (q [rad], qd [rad/s]) under torque tau [N m]."""
        t = tau - self.F_v * qd
        if self._coulomb:
            t = t - self.F_c * np.tanh(qd / self.v_eps)
        return self._ws.forward_dynamics_at(q, qd, t)

    def integrate(
        self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float, steps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """The protocol's integration step: :meth:`rk4`."""
        return self.rk4(q, qd, tau, h, steps)

    def rk4(
        self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float, steps: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance (q, qd) by ``steps`` RK4 steps of length h [s] under constant tau [N m].

        Returns:
            The new (q [rad], qd [rad/s]), new arrays.
        """
        if self._compiled_rk4 is not None:
            return self._compiled_rk4(q, qd, tau, h, steps)
        if self.n == 2 and not self._coulomb:
            return self._rk4_two(q, qd, tau, h, steps)
        if self.n <= SCALAR_MAX_N:
            return self._rk4_scalar(q, qd, tau, h, steps)
        acc = self.acceleration
        h2 = 0.5 * h
        h6 = h / 6.0
        for _ in range(steps):
            a1 = acc(q, qd, tau)
            v2 = qd + h2 * a1
            a2 = acc(q + h2 * qd, v2, tau)
            v3 = qd + h2 * a2
            a3 = acc(q + h2 * v2, v3, tau)
            v4 = qd + h * a3
            a4 = acc(q + h * v3, v4, tau)
            q = q + h6 * (qd + 2.0 * (v2 + v3) + v4)
            qd = qd + h6 * (a1 + 2.0 * (a2 + a3) + a4)
        return q, qd

    def _rk4_two(
        self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float, steps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_rk4_scalar` written out for two joints without Coulomb friction.

        The paper's arm: the same formulas in the same order, with plain float variables.
        """
        aba = self._ws.forward_dynamics_at
        arr = np.array
        f1, f2 = self._fv
        (x1, x2), (v1, v2), (t1, t2) = q.tolist(), qd.tolist(), tau.tolist()
        h2 = 0.5 * h
        h6 = h / 6.0
        for _ in range(steps):
            a1, b1 = aba(arr((x1, x2)), arr((v1, v2)), arr((t1 - f1 * v1, t2 - f2 * v2))).tolist()
            p1, p2 = v1 + h2 * a1, v2 + h2 * b1  # stage 2 velocity
            a2, b2 = aba(arr((x1 + h2 * v1, x2 + h2 * v2)), arr((p1, p2)),
                         arr((t1 - f1 * p1, t2 - f2 * p2))).tolist()
            r1, r2 = v1 + h2 * a2, v2 + h2 * b2  # stage 3
            a3, b3 = aba(arr((x1 + h2 * p1, x2 + h2 * p2)), arr((r1, r2)),
                         arr((t1 - f1 * r1, t2 - f2 * r2))).tolist()
            s1, s2 = v1 + h * a3, v2 + h * b3  # stage 4
            a4, b4 = aba(arr((x1 + h * r1, x2 + h * r2)), arr((s1, s2)),
                         arr((t1 - f1 * s1, t2 - f2 * s2))).tolist()
            x1 = x1 + h6 * (v1 + 2.0 * (p1 + r1) + s1)
            x2 = x2 + h6 * (v2 + 2.0 * (p2 + r2) + s2)
            v1 = v1 + h6 * (a1 + 2.0 * (a2 + a3) + a4)
            v2 = v2 + h6 * (b1 + 2.0 * (b2 + b3) + b4)
        return arr((x1, x2)), arr((v1, v2))

    def _rk4_scalar(
        self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float, steps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`rk4` with the stage arithmetic in plain floats (same formulas, same rounding).

        For a few joints one NumPy call on a tiny array costs more than the whole elementwise
        formula, and RK4 needs ~30 of them per step besides its four ABA calls.
        """
        aba = self._ws.forward_dynamics_at
        arr = np.array
        fv = self._fv
        ql, vl, tl = q.tolist(), qd.tolist(), tau.tolist()
        if self._coulomb:
            fc, th, ve = self._fc, math.tanh, self.v_eps
            tl_base = tl

            def net(v: list[float]) -> np.ndarray:
                return arr([t - f * x - c * th(x / ve)
                            for t, f, c, x in zip(tl_base, fv, fc, v, strict=True)])
        else:

            def net(v: list[float]) -> np.ndarray:
                return arr([t - f * x for t, f, x in zip(tl, fv, v, strict=True)])

        h2 = 0.5 * h
        h6 = h / 6.0
        for _ in range(steps):
            a1 = aba(arr(ql), arr(vl), net(vl)).tolist()
            v2 = [v + h2 * a for v, a in zip(vl, a1, strict=True)]
            q2 = [x + h2 * v for x, v in zip(ql, vl, strict=True)]
            a2 = aba(arr(q2), arr(v2), net(v2)).tolist()
            v3 = [v + h2 * a for v, a in zip(vl, a2, strict=True)]
            q3 = [x + h2 * v for x, v in zip(ql, v2, strict=True)]
            a3 = aba(arr(q3), arr(v3), net(v3)).tolist()
            v4 = [v + h * a for v, a in zip(vl, a3, strict=True)]
            q4 = [x + h * v for x, v in zip(ql, v3, strict=True)]
            a4 = aba(arr(q4), arr(v4), net(v4)).tolist()
            ql = [x + h6 * (v + 2.0 * (b + c) + d)
                  for x, v, b, c, d in zip(ql, vl, v2, v3, v4, strict=True)]
            vl = [v + h6 * (p + 2.0 * (b + c) + d)
                  for v, p, b, c, d in zip(vl, a1, a2, a3, a4, strict=True)]
        return arr(ql), arr(vl)


#: joints up to which :meth:`Plant.rk4` does its stage arithmetic in plain floats (above it,
#: NumPy's per-call overhead is repaid by the vector length).
SCALAR_MAX_N = 4

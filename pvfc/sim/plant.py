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
        self._compiled_rk4 = _kernels.plant_rk4(self)  # None: the NumPy reference form

    @property
    def friction_smoothing(self) -> float:
        """The plant's own Coulomb smoothing v_eps [rad/s] (friction F_c tanh(q' / v_eps)).

        The robot's value (the smallest, where :meth:`widen_coulomb` widened some joints).
        """
        return float(np.min(self.v_eps))

    def widen_coulomb(self, v_eps: np.ndarray) -> None:
        """Raise the Coulomb smoothing per joint to at least ``v_eps`` (n,) [rad/s].

        For a joint whose friction F_c tanh(q' / v_eps) is too stiff for the integration step
        on its inertia (:func:`pvfc.runner.auto_substeps`); the compiled stages are rebuilt.
        """
        self.v_eps = np.maximum(np.broadcast_to(self.v_eps, (self.n,)), v_eps)
        self._compiled_rk4 = _kernels.plant_rk4(self)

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
        # the readable reference (PVFC_NO_JIT=1, or a subclass with its own acceleration)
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

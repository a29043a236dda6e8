"""The plant protocol: what the closed loop needs from a simulated arm, whatever the engine.

A plant owns its state (joint angles q [rad], velocities qdot [rad/s], time t [s]). The loop
calls :meth:`PlantBase.reset` once, then :meth:`PlantBase.advance` once per control period with
the torque it holds (zero-order hold); the metrics read the state it returns. The loop never
calls an engine directly, so the Pinocchio plant (:mod:`pvfc.sim.plant`) and the MuJoCo plant
(:mod:`pvfc.sim.plant_mujoco`) are interchangeable.

An optional process force (:class:`pvfc.sim.disturbance.Disturbance`: an end-effector wrench
in the world frame) is added to the held torque as J(q_k)^T w(t_k), evaluated at the start of
each period and held over it, like the torque (the same on every engine).

Engines declare capabilities (``pvfc.capabilities``): ``continuous`` when they can also serve
the continuous-time mode (an ``acceleration(q, qdot, tau)`` of eq. (2) for an ODE solver).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np


class PlantBase(ABC):
    """A simulated arm advanced one control period at a time under a held torque.

    Subclasses set ``n`` (joints), ``robot`` (the plant's :class:`pvfc.robot.Robot`, used for
    the metrics' kinematics and for the disturbance's Jacobian) and implement
    :meth:`integrate`.

    Attributes:
        name: engine name as in ``simulation.plant`` (``pinocchio``, ``mujoco``).
        disturbance: the process force, or None.
    """

    name: ClassVar[str] = ""
    capabilities: ClassVar[frozenset[str]] = frozenset()
    disturbance = None

    @property
    def friction_smoothing(self) -> float | None:
        """eps [rad/s] of the smooth sign tanh(q' / eps) that models this engine's Coulomb friction.

        What the law's compensation F_c tanh(omega_d / eps) should use on this plant (``pvfc
        identify`` records it in ``dynamics.yaml``); None: the engine does not say.
        """
        return None

    def _set_friction(self, robot, friction_viscous, friction_coulomb) -> None:
        """``F_v`` [N m s/rad] and ``F_c`` [N m], shape (n,): the given values, else the robot's."""
        n = robot.n
        fv = robot.F_v if friction_viscous is None else friction_viscous
        fc = robot.F_c if friction_coulomb is None else friction_coulomb
        self.F_v = np.broadcast_to(np.asarray(fv, dtype=float), (n,)).copy()
        self.F_c = np.broadcast_to(np.asarray(fc, dtype=float), (n,)).copy()

    # -- the protocol ---------------------------------------------------------------------
    def reset(self, q0: np.ndarray, qdot0: np.ndarray, period: float, substeps: int = 1) -> None:
        """Start at q0 (n,) [rad], qdot0 (n,) [rad/s], t = 0, with control period [s].

        Args:
            q0: initial joint angles (n,) [rad].
            qdot0: initial joint velocities (n,) [rad/s].
            period: the control period T [s] one :meth:`advance` tick spans.
            substeps: integration steps per period (step h = T / substeps).
        """
        self._q = np.asarray(q0, dtype=float).copy()
        self._qd = np.asarray(qdot0, dtype=float).copy()
        self._period = float(period)
        self._substeps = int(substeps)
        self._h = self._period / self._substeps
        self._tick = 0
        if self.disturbance is not None:
            self.disturbance.reset(self._period)

    def advance(self, tau: np.ndarray, ticks: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``ticks`` control periods under the held torque tau (n,) [N m].

        Returns:
            The new state (q [rad], qdot [rad/s]) (arrays the caller may keep).
        """
        dist = self.disturbance
        if ticks == 1 and dist is None:  # the common case, kept lean (one call per period)
            self._q, self._qd = s = self.integrate(self._q, self._qd, tau, self._h,
                                                   self._substeps)
            self._tick += 1
            return s
        q, qd = self._q, self._qd
        for _ in range(ticks):
            t_held = tau
            if dist is not None:
                t_held = tau + dist.joint_torque(self._tick * self._period, q)
            q, qd = self.integrate(q, qd, t_held, self._h, self._substeps)
            self._tick += 1
        self._q, self._qd = q, qd
        return q, qd

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The current (q [rad], qdot [rad/s])."""
        return self._q, self._qd

    @property
    def time(self) -> float:
        """Simulated time since :meth:`reset` [s]."""
        return self._tick * self._period

    @abstractmethod
    def integrate(
        self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float, steps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance (q [rad], qd [rad/s]) by ``steps`` steps of h [s] under constant tau [N m]."""

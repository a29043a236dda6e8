"""A fake driver: pvfc's own Pinocchio plant behind the driver protocol, with faults on demand.

It makes every path of :func:`pvfc.drivers.loop.run_driver` and of ``pvfc drive`` testable
without a robot: a robot in a wrong mode or with errors (neither simulator can be put there), a
client-library exception at cycle k, a late cycle (the robot's clock jumps), a robot that adds
its own gravity (as a Franka does) or not. Every command it is sent is kept in :attr:`sent`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pvfc.drivers.base import (
    Driver,
    DriverError,
    DriverFault,
    DriverState,
    RobotLimits,
    quintic_move_time,
)


class FakeDriver(Driver):
    """A simulated arm that speaks the driver protocol.

    Args:
        robot: the arm simulated (a :class:`pvfc.robot.Robot`; the plant integrates it).
        q0: its start posture (n,) [rad] (default ``robot.q_ref``).
        adds_gravity: like a Franka, add the plant's g(q) to what it is sent.
        mode, errors: what :meth:`read` reports (``idle`` and none: ready).
        fail_at: raise :class:`~pvfc.drivers.base.DriverFault` at this cycle (None: never).
        late: {cycle: extra seconds} the robot's clock jumps at those cycles.
        unreachable: :meth:`connect` raises :class:`~pvfc.drivers.base.DriverError`.
        limits: the robot's own limits (default: none of its own).
        substeps: plant RK4 steps per period.
    """

    name = "fake"

    def __init__(self, robot, q0=None, *, adds_gravity: bool = True, mode: str = "idle",
                 errors: tuple[str, ...] = (), fail_at: int | None = None,
                 late: dict[int, float] | None = None, unreachable: bool = False,
                 limits: RobotLimits | None = None, substeps: int = 4,
                 period: float = 1e-3) -> None:
        from pvfc.sim.plant import Plant

        self.robot = robot
        self.n = robot.n
        self.period = float(period)
        self.adds_gravity = bool(adds_gravity)  # an instance attribute: per fake
        self.mode, self.errors = mode, tuple(errors)
        self.fail_at, self.late = fail_at, dict(late or {})
        self.unreachable = unreachable
        self._limits = limits
        self._plant = Plant(robot)
        self._ws = robot.workspace()
        q0 = np.array(robot.q_ref if q0 is None else q0, dtype=float)
        self._plant.reset(q0, np.zeros(self.n), self.period, substeps)
        self._t = 0.0
        self._tau = np.zeros(self.n)  # the command held (what it was last sent)
        self.sent: list[np.ndarray] = []
        self.cycles = 0
        self.calls: list[str] = []
        self.in_control = False
        self.moved_to: np.ndarray | None = None

    def _g(self, q) -> np.ndarray:
        self._ws.set_q(q)
        return self._ws.gravity().copy()

    def _advance(self) -> DriverState:
        """One robot period under the held command (the robot's own gravity added)."""
        tau = self._tau + (self._g(self._plant.state[0]) if self.adds_gravity else 0.0)
        q, qd = self._plant.advance(tau, 1)
        self._t += self.period
        return DriverState(q.copy(), qd.copy(), self._t, self.mode, self.errors)

    def connect(self) -> None:
        """Refuse when ``unreachable``."""
        self.calls.append("connect")
        if self.unreachable:
            raise DriverError("no robot answers at the fake address")

    def read(self) -> DriverState:
        """The state now; outside torque control the arm holds still (brakes)."""
        self.calls.append("read")
        q, qd = self._plant.state
        self._t += self.period
        return DriverState(q.copy(), np.zeros(self.n) if not self.in_control else qd.copy(),
                           self._t, self.mode, self.errors)

    def limits(self, robot) -> RobotLimits:
        """The limits given at construction (default: none of its own)."""
        return self._limits if self._limits is not None else RobotLimits.unlimited(robot.n)

    def move_time(self, q_from, q_to, speed: float) -> float:
        """A Franka's move time (:func:`pvfc.drivers.base.quintic_move_time`) [s]."""
        return quintic_move_time(q_from, q_to, speed)

    def move_to(self, q, speed: float) -> DriverState:
        """Teleport (records the target): the move itself is the real drivers' business."""
        self.calls.append("move_to")
        self.moved_to = np.array(q, dtype=float)
        self._plant.reset(self.moved_to, np.zeros(self.n), self.period, self._plant._substeps)
        return self.read()

    def start(self) -> DriverState:
        """Torque control on: the held command is zero (the robot holds its own gravity)."""
        self.calls.append("start")
        self.in_control = True
        self._tau = np.zeros(self.n) if self.adds_gravity else self._g(self._plant.state[0])
        return self._advance()

    def send(self, tau) -> None:
        """Hold ``tau`` [N m] over the next period."""
        self._tau = np.array(tau, dtype=float)
        self.sent.append(self._tau.copy())

    def cycle(self) -> DriverState:
        """The next state; raises at ``fail_at``; the clock jumps where ``late`` says."""
        self.cycles += 1
        if self.fail_at is not None and self.cycles >= self.fail_at:
            self.in_control = False
            raise DriverFault(f"fake fault at cycle {self.cycles}")
        s = self._advance()
        extra = self.late.get(self.cycles)
        if extra:
            steps = int(round(extra / self.period))
            for _ in range(steps):
                s = self._advance()
        return s

    def robot_gravity(self) -> np.ndarray | None:
        """The plant's own g(q) at the state now, when it adds gravity (else None)."""
        return self._g(self._plant.state[0]) if self.adds_gravity else None

    def finish(self) -> None:
        """Torque control off."""
        self.calls.append("finish")
        self.in_control = False

    def stop(self) -> None:
        """Stop (recorded)."""
        self.calls.append("stop")
        self.in_control = False

    def info(self) -> dict[str, Any]:
        """The fake's settings."""
        return {"name": self.name, "adds_gravity": self.adds_gravity, "period": self.period}

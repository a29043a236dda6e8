"""The driver protocol: what pvfc needs from a real (or protocol-simulated) arm.

A driver is "a plant you do not own" (``shared/DESIGN.md``): the loop
(:func:`pvfc.drivers.loop.run_driver`), the outputs, the verdict and the metrics are those of a
simulated run; the law sees the measured joint positions and the robot's clock only. The robot's
joint velocities feed the hardware profile (:mod:`pvfc.drivers.profile`) and the metrics, never
the law.

The calls, in the order the loop makes them::

    driver.connect()                 # before anything moves; DriverError -> exit 2
    s = driver.read()                # a state outside torque control (posture, mode, errors)
    driver.check(s, limits)          # the robot's mode and errors, the posture in its limits
    driver.configure(settings)       # collision thresholds, the load (hand)
    driver.move_to(q0, speed)        # optional: a slow joint motion before the run
    s = driver.start()               # torque control on; the first in-loop state
    while ...:
        driver.send(tau)             # the command for the state just read
        s = driver.cycle()           # blocks until the robot's next state
    driver.finish()                  # last command (zero torque), torque control off
    driver.stop()                    # any motion stopped; idempotent, never raises
    driver.close()

One file adds a driver (``pvfc/drivers/<name>.py``, registered in :data:`pvfc.drivers.DRIVERS`),
the way one file adds a plant; :class:`pvfc.drivers.fake.FakeDriver` implements the protocol on
pvfc's own plant and makes every error path testable. Units: [rad], [rad/s], [N m], [s].
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np

from pvfc.exceptions import PvfcError


class DriverError(PvfcError):
    """Anything found before torque control starts (exit 2: nothing written, nothing moved).

    A bad address, an unreachable robot, a missing client library, a robot in a wrong mode or
    with errors, a posture outside the limits, a field out of reach.
    """


class DriverFault(Exception):
    """The robot or its client library failed during torque control (exit 1, outputs written).

    Not a :class:`~pvfc.exceptions.PvfcError`: it is never bad input. The loop catches it,
    stops the robot and records the message.
    """


class DriverState(NamedTuple):
    """One state the robot reports.

    Attributes:
        q: measured joint positions (n,) [rad] (what the law reads).
        dq: the robot's joint velocities (n,) [rad/s] (hardware profile and metrics only).
        time: the robot's clock [s] (dt of each step is the difference of two states' times).
        mode: the robot's mode as the driver names it (e.g. ``idle``, ``move``, ``reflex``).
        errors: names of the robot's active errors (empty when there is none).
    """

    q: np.ndarray
    dq: np.ndarray
    time: float
    mode: str = "idle"
    errors: tuple[str, ...] = ()


@dataclass(frozen=True)
class RobotLimits:
    """The limits the robot's own interface enforces (the FCI's documented values for a Franka).

    Attributes:
        lower, upper: joint position limits (n,) [rad].
        velocity: joint speed limits (n,) [rad/s].
        effort: torque limits (n,) [N m].
        torque_rate: commanded torque-rate limit (n,) [N m/s].
        source: where the numbers come from (documentation, a datasheet).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    torque_rate: np.ndarray
    source: str = ""

    @classmethod
    def unlimited(cls, n: int) -> RobotLimits:
        """No limit of the robot's own (the URDF's then decide alone)."""
        inf = np.full(n, math.inf)
        return cls(-inf, inf.copy(), inf.copy(), inf.copy(), inf.copy(), "none")

    def intersect(self, robot) -> RobotLimits:
        """The tighter of these limits and a :class:`pvfc.robot.Robot`'s URDF limits."""
        return RobotLimits(
            np.maximum(self.lower, robot.position_lower),
            np.minimum(self.upper, robot.position_upper),
            np.minimum(self.velocity, robot.velocity_limit),
            np.minimum(self.effort, robot.effort_limit),
            np.asarray(self.torque_rate, dtype=float).copy(),
            f"{self.source} intersected with the URDF's",
        )


@dataclass(frozen=True)
class DriverSettings:
    """What a scenario's ``driver:`` section sets on the robot before the run.

    Attributes:
        collision_torque: joint torque thresholds of the robot's collision detection (n,)
            [N m] (lower = upper, acceleration = nominal), or None to keep the robot's.
        collision_force: Cartesian force/torque thresholds (6,) [N, N m], or None.
        load_mass: the load on the flange (the hand) [kg]; None keeps the robot's setting.
        load_com: its centre of mass in the flange frame (3,) [m].
        load_inertia: its inertia about the centre of mass, column-major (9,) [kg m^2].
    """

    collision_torque: tuple[float, ...] | None = None
    collision_force: tuple[float, ...] | None = None
    load_mass: float | None = None
    load_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    load_inertia: tuple[float, ...] = field(default=(0.0,) * 9)


#: a quintic in time (zero velocity and acceleration at both ends) peaks at 1.875 x its average
QUINTIC_PEAK = 1.875
#: the shortest move to a start posture [s]
MOVE_MIN_TIME = 1.0


def quintic_move_time(q_from: np.ndarray, q_to: np.ndarray, speed: float) -> float:
    """Duration [s] of a quintic joint-position move from q_from to q_to [rad].

    Its largest joint change runs at ``speed`` [rad/s] on average, its peak 1.875 x that
    (:data:`QUINTIC_PEAK`); at least :data:`MOVE_MIN_TIME`.
    """
    dist = float(np.max(np.abs(np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float))))
    return max(MOVE_MIN_TIME, QUINTIC_PEAK * dist / float(speed))


class Driver(ABC):
    """A robot behind one protocol (see the module docstring for the order of the calls).

    Attributes:
        name: the driver's name, written as ``summary["plant"]`` (``franka``, ``fake``).
        adds_gravity: True when the robot adds its own gravity torque to the command (a
            Franka): the loop then sends tau - g(q) of pvfc's model, and the robot's g(q)
            replaces pvfc's.
        period: the robot's control period [s] (1 ms on a Franka).
        n: number of joints.
    """

    name: ClassVar[str] = ""
    adds_gravity: ClassVar[bool] = False
    period: float = 1e-3
    n: int = 7

    @abstractmethod
    def connect(self) -> None:
        """Open the connection. Raises :class:`DriverError` (nothing has moved)."""

    @abstractmethod
    def read(self) -> DriverState:
        """One state outside torque control (raises :class:`DriverError`)."""

    def limits(self, robot) -> RobotLimits:
        """The robot's own limits for the arm ``robot`` models (default: none of its own)."""
        return RobotLimits.unlimited(robot.n)

    def check(self, state: DriverState) -> None:
        """Refuse a robot that cannot start (wrong mode, active errors): :class:`DriverError`."""
        if state.errors:
            raise DriverError(f"the robot reports errors: {', '.join(state.errors)}; clear them "
                              "(automatic error recovery, or the robot's desk) and retry")
        if state.mode != "idle":
            raise DriverError(f"the robot is in mode {state.mode!r}, not idle: release the "
                              "user stop, unlock the brakes, enable FCI, and retry")

    def configure(self, settings: DriverSettings) -> None:  # noqa: B027 - optional
        """Set collision behaviour and load before the run (default: nothing to set)."""

    def move_time(self, q_from: np.ndarray, q_to: np.ndarray, speed: float) -> float | None:
        """How long :meth:`move_to` from q_from to q_to [rad] at ``speed`` [rad/s] takes [s].

        None (the default): this driver cannot move to a start posture. ``pvfc drive
        --dry-run`` reports it beside the per-joint changes, moving nothing.
        """
        return None

    def move_to(self, q: np.ndarray, speed: float) -> DriverState:
        """Move slowly to joint positions q [rad] at most ``speed`` [rad/s] before the run."""
        raise DriverError(f"the {self.name} driver cannot move to a start posture; start the "
                          "robot there, or remove robot.q0 from the scenario")

    @abstractmethod
    def start(self) -> DriverState:
        """Start torque control; return the first state read inside it (:class:`DriverFault`)."""

    @abstractmethod
    def send(self, tau: np.ndarray) -> None:
        """The torque (n,) [N m] for the state just read, as the robot takes it."""

    @abstractmethod
    def cycle(self) -> DriverState:
        """Wait for and return the robot's next state (:class:`DriverFault`)."""

    def robot_gravity(self) -> np.ndarray | None:
        """The gravity torque (n,) [N m] the robot adds to the command at the state read last.

        For :attr:`adds_gravity` robots: what the joints get is the command plus this
        (``pvfc identify --franka`` records that sum). None: the driver cannot say (pvfc's
        model's g(q) then stands in).
        """
        return None

    @abstractmethod
    def finish(self) -> None:
        """Send the last command (zero torque) and end torque control: the robot holds."""

    @abstractmethod
    def stop(self) -> None:
        """Stop any motion now. Idempotent; never raises (the last thing every exit path does)."""

    def close(self) -> None:  # noqa: B027 - optional
        """Close the connection (after :meth:`stop`)."""

    def info(self) -> dict[str, Any]:
        """What ``summary["driver"]`` records about the connection (name, address, versions)."""
        return {"name": self.name}

    def __enter__(self) -> Driver:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
        self.close()

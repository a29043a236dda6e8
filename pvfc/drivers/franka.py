"""A Franka (Panda or FR3) over libfranka's Python binding ``pylibfranka`` (``pvfc[franka]``).

Torque mode at the robot's 1 kHz: ``start_torque_control()`` returns the control object whose
``readOnce()`` / ``writeOnce(Torques)`` make each cycle (pylibfranka 0.21.3). A Franka's torque
command excludes gravity: the robot adds its own g(q), so the loop sends tau - g(q) of pvfc's
model (:attr:`FrankaDriver.adds_gravity`). The law does not use libfranka's ``Model.gravity()``;
``pvfc identify --franka`` does (:meth:`FrankaDriver.robot_gravity`: what the robot adds, the
regressor's torque is the command plus it), with the state's gravity vector ``O_ddP_O`` set to
(0, 0, -9.81) m/s^2 (a simulator reports zeros there, and the model then returns zeros).

Before ``Robot(...)`` (which takes no timeout: to an unreachable address it had not returned
after 12 s), a TCP probe of port 1337 with a short timeout says whether anything answers.
The robot is opened with ``RealtimeConfig.kIgnore`` (no real-time kernel required; a real
arm on a non-real-time kernel may miss cycles: the hardware page's checklist says so).

Limits: the FCI's documented joint position, velocity, torque and torque-rate limits of the
Panda and the FR3 (:data:`FCI_LIMITS`, chosen by the joint names' prefix ``panda_`` / ``fr3_``),
intersected with the URDF's by the hardware profile.
"""

from __future__ import annotations

import ipaddress
import socket
from typing import Any

import numpy as np

from pvfc.drivers.base import (
    Driver,
    DriverError,
    DriverFault,
    DriverSettings,
    DriverState,
    RobotLimits,
    quintic_move_time,
)

#: libfranka's command port
PORT = 1337
#: how long the TCP probe waits [s]
PROBE_TIMEOUT = 1.0
INSTALL_HINT = "pip install 'pvfc[franka]' (pylibfranka 0.21.3)"

#: the FCI's documented limits (Franka's "Robot and interface specifications"): joint position
#: [rad], velocity [rad/s], torque [N m], torque rate [N m/s], per arm
FCI_LIMITS = {
    "fr3": dict(
        lower=[-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159],
        upper=[2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159],
        velocity=[2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26],
        effort=[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
        torque_rate=[1000.0] * 7,
    ),
    "panda": dict(
        lower=[-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
        upper=[2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
        velocity=[2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
        effort=[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
        torque_rate=[1000.0] * 7,
    ),
}
#: the gravity vector set on the state for ``Model.gravity`` [m/s^2] (base frame, z up)
GRAVITY = (0.0, 0.0, -9.81)
#: libfranka's RobotMode names -> the protocol's modes
MODES = {"Idle": "idle", "Move": "move", "Guiding": "guiding", "Reflex": "reflex",
         "UserStopped": "user stopped", "AutomaticErrorRecovery": "automatic error recovery",
         "Other": "other"}


def check_address(address: str) -> str:
    """``address`` if it is an IPv4 / IPv6 address, else DriverError (exit 2)."""
    try:
        return str(ipaddress.ip_address(str(address).strip()))
    except ValueError:
        shown = str(address)[:60]
        raise DriverError(f"--franka {shown!r} is not an IP address (e.g. 172.16.0.2, the "
                          "robot's FCI address)") from None


def probe(address: str, port: int = PORT, timeout: float = PROBE_TIMEOUT) -> None:
    """A TCP connection to address:port within ``timeout`` s, else DriverError (exit 2)."""
    try:
        with socket.create_connection((address, port), timeout=timeout):
            pass
    except OSError as exc:
        why = (f"no answer within {timeout:g} s" if isinstance(exc, TimeoutError)
               else (exc.strerror or str(exc)).lower())
        raise DriverError(f"no robot answers at {address}:{port} ({why}): check the cable "
                          "and the address, that the robot is on and FCI is enabled in Desk") \
            from None


def fci_limits(robot) -> RobotLimits:
    """The FCI's limits for the arm (by the joint names' prefix); none for another arm."""
    first = robot.joint_names[0] if robot.joint_names else ""
    for key, lim in FCI_LIMITS.items():
        if first.startswith(key + "_") and robot.n == 7:
            return RobotLimits(*(np.array(lim[k], dtype=float) for k in
                                 ("lower", "upper", "velocity", "effort", "torque_rate")),
                               source=f"FCI documented limits ({key})")
    return RobotLimits.unlimited(robot.n)


def _error_names(errors) -> tuple[str, ...]:
    return tuple(name for name in dir(errors)
                 if not name.startswith("_") and getattr(errors, name, False) is True)


class FrankaDriver(Driver):
    """A Franka arm at ``address`` (see the module docstring).

    Args:
        address: the robot's FCI IP address.
        probe_timeout: the TCP probe's timeout [s].
    """

    name = "franka"
    adds_gravity = True
    period = 1e-3
    n = 7

    def __init__(self, address: str, probe_timeout: float = PROBE_TIMEOUT) -> None:
        self.address = check_address(address)
        self.probe_timeout = float(probe_timeout)
        self._robot = None
        self._ctrl = None
        self._lib = None
        self._model = None
        self._raw = None

    def connect(self) -> None:
        """Import pylibfranka, probe port 1337, open ``Robot(address, kIgnore)``."""
        try:
            import pylibfranka
        except ImportError:
            raise DriverError(f"pvfc drive --franka needs pylibfranka: {INSTALL_HINT}") from None
        self._lib = pylibfranka
        self._Torques = pylibfranka.Torques
        probe(self.address, PORT, self.probe_timeout)
        try:
            self._robot = pylibfranka.Robot(self.address, pylibfranka.RealtimeConfig.kIgnore)
        except Exception as exc:  # noqa: BLE001 - libfranka's exceptions are not PvfcErrors
            raise DriverError(f"libfranka could not connect to {self.address}: "
                              f"{type(exc).__name__}: {exc}") from None

    def _full(self, s) -> DriverState:
        return DriverState(np.array(s.q), np.array(s.dq), s.time.to_sec(),
                           MODES.get(s.robot_mode.name, s.robot_mode.name),
                           _error_names(s.current_errors))

    def read(self) -> DriverState:
        """``read_once()`` outside torque control, with the mode and the active errors."""
        try:
            return self._full(self._robot.read_once())
        except Exception as exc:  # noqa: BLE001
            raise DriverError(f"libfranka read_once failed: {type(exc).__name__}: {exc}") \
                from None

    def limits(self, robot) -> RobotLimits:
        """The FCI's limits of a Panda or an FR3 (:data:`FCI_LIMITS`)."""
        return fci_limits(robot)

    def configure(self, settings: DriverSettings) -> None:
        """``set_collision_behavior`` and ``set_load`` from the scenario's ``driver:`` section."""
        r = self._robot
        try:
            if settings.collision_torque is not None or settings.collision_force is not None:
                tq = list(settings.collision_torque or [100.0] * 7)
                fc = list(settings.collision_force or [100.0] * 6)
                r.set_collision_behavior(tq, tq, fc, fc)
            if settings.load_mass is not None:
                r.set_load(float(settings.load_mass), list(settings.load_com),
                           list(settings.load_inertia))
        except Exception as exc:  # noqa: BLE001
            raise DriverError(f"libfranka refused the driver settings: {type(exc).__name__}: "
                              f"{exc}") from None

    def move_time(self, q_from: np.ndarray, q_to: np.ndarray, speed: float) -> float:
        """The duration of :meth:`move_to` [s] (:func:`pvfc.drivers.base.quintic_move_time`)."""
        return quintic_move_time(q_from, q_to, speed)

    def move_to(self, q: np.ndarray, speed: float) -> DriverState:
        """A slow joint-position motion to q [rad] at ``speed`` [rad/s] on average.

        Quintic in time (zero velocity and acceleration at both ends; its peak speed is 1.875
        times the average), at least 1 s long.
        """
        lib = self._lib
        start = self.read()
        q0 = start.q
        target = np.asarray(q, dtype=float)
        duration = self.move_time(q0, target, speed)
        try:
            ctrl = self._robot.start_joint_position_control(lib.ControllerMode.JointImpedance)
            t = 0.0
            while True:
                s, d = ctrl.readOnce()
                t += d.to_sec()
                x = min(t / duration, 1.0)
                r = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
                cmd = lib.JointPositions((q0 + r * (target - q0)).tolist())
                if x >= 1.0:
                    cmd.motion_finished = True
                    ctrl.writeOnce(cmd)
                    break
                ctrl.writeOnce(cmd)
        except Exception as exc:  # noqa: BLE001
            self.stop()
            raise DriverFault(f"the move to robot.q0 failed: {type(exc).__name__}: {exc}") \
                from None
        return self.read()

    def start(self) -> DriverState:
        """``start_torque_control()`` and its first ``readOnce()``."""
        self._ctrl = self._robot.start_torque_control()
        s, _ = self._ctrl.readOnce()
        self._raw = s
        return DriverState(np.array(s.q), np.array(s.dq), s.time.to_sec())

    def load_gravity_model(self) -> None:
        """``Robot.load_model()`` for :meth:`robot_gravity` (before torque control starts)."""
        try:
            self._model = self._robot.load_model()
        except Exception as exc:  # noqa: BLE001
            raise DriverError(f"libfranka could not load the robot's model: "
                              f"{type(exc).__name__}: {exc}") from None

    def robot_gravity(self) -> np.ndarray | None:
        """``Model.gravity(state)`` [N m] at the state read last, ``O_ddP_O`` = (0, 0, -9.81).

        None before :meth:`load_gravity_model` or outside torque control.
        """
        s = getattr(self, "_raw", None)
        if getattr(self, "_model", None) is None or s is None:
            return None
        s.O_ddP_O = list(GRAVITY)
        return np.array(self._model.gravity(s))

    def send(self, tau) -> None:
        """``writeOnce(Torques(tau))`` [N m], gravity excluded (the robot adds its own)."""
        self._ctrl.writeOnce(self._Torques(tau))

    def cycle(self) -> DriverState:
        """``readOnce()``: blocks until the robot's next state."""
        s, _ = self._ctrl.readOnce()
        self._raw = s
        return DriverState(np.array(s.q), np.array(s.dq), s.time.to_sec())

    def finish(self) -> None:
        """Zero torque with ``motion_finished``: torque control ends, the robot holds."""
        if self._ctrl is None:
            return
        cmd = self._Torques([0.0] * 7)
        cmd.motion_finished = True
        self._ctrl.writeOnce(cmd)
        self._ctrl = None

    def stop(self) -> None:
        """``Robot.stop()``; never raises."""
        self._ctrl = None
        if self._robot is not None:
            try:
                self._robot.stop()
            except Exception:  # noqa: BLE001, S110 - the last thing an exit path does
                pass

    def close(self) -> None:
        """Drop the connection (libfranka closes it when the Robot is freed)."""
        self._robot = None

    def info(self) -> dict[str, Any]:
        """Name, address, library and version."""
        version = None
        try:
            from importlib.metadata import version as _v

            version = _v("pylibfranka")
        except Exception:  # noqa: BLE001
            version = None
        return {"name": self.name, "address": self.address, "library": "pylibfranka",
                "library_version": version, "port": PORT,
                "probe_timeout": self.probe_timeout, "realtime_config": "kIgnore",
                "period": self.period, "adds_gravity": self.adds_gravity,
                "sent": "tau - g(q) of pvfc's model (the robot adds its own gravity)"}


__all__ = ["FCI_LIMITS", "FrankaDriver", "check_address", "fci_limits", "probe"]

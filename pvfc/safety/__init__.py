"""The safety layer between the law (19) and the actuators, as a real arm's driver needs it.

:class:`SafetyLayer` wraps a :class:`~pvfc.controller.VelocityFieldController` and has the same
real-time API (``reset(q0)``, ``step(q_measured, dt)`` -> torque); it is the one place where the
elements are wired, in this order:

1. measurement stage -- :class:`StopRequest` (a stop the user or a callback asked for),
   :class:`Watchdog` (late samples counted, dt > ``watchdog_stop`` periods stops),
   :class:`GlitchFilter` (an encoder jump no physical motion explains is not given to the law;
   the last torque is held);
2. the law, stepped with the time since the last *accepted* sample;
3. if the law raised because the field is undefined there: :class:`UndefinedField` (gravity
   torque for a grace period, then stop);
4. torque stage -- :class:`SoftStart` (the torque ramped in from g(q0) over ``soft_start`` s),
   then :class:`TorqueRateLimit` last, so its bound holds on what is sent.

Defaults (each element on; ``safety.*`` keys): torque rate 5000 N m/s (see
:data:`pvfc.safety.torque_rate.DEFAULT_RATE`: libfranka's 1000 N m/s is too tight for the paper's
fast circle), soft start
0.2 s, watchdog late 2.5 T / stop 20 T with a start-up grace of 0.1 s (at most the soft start),
glitch speed twice the URDF's velocity limits (20 rad/s
where none) plus 1e-3 rad, undefined field: gravity for 0.05 s then stop. The layer assumes the
arm is at rest and held when it starts (brakes released against gravity): the first torque sent
is g(q0). When the layer finishes (``finished`` is True, ``reason`` says why) the driver stops
sending torques, as with libfranka's ``MotionFinished``.

Scenarios: ``safety.enabled: auto`` (default) turns the layer on for real-time runs
(``pvfc run --realtime``) and off for offline simulation, so the paper's figures are those of the
law itself; ``true`` / ``false`` force it.
"""

from __future__ import annotations

import math

import numpy as np

from pvfc.exceptions import FieldError, SingularityError
from pvfc.safety.base import Command, SafetyElement
from pvfc.safety.exceptions import SafetyConfigError
from pvfc.safety.glitch import GlitchFilter
from pvfc.safety.soft_start import SoftStart
from pvfc.safety.stop import StopRequest
from pvfc.safety.torque_rate import TorqueRateLimit
from pvfc.safety.undefined import UndefinedField
from pvfc.safety.watchdog import Watchdog

__all__ = [
    "Command", "GlitchFilter", "SafetyConfigError", "SafetyElement", "SafetyLayer", "SoftStart",
    "StopRequest", "TorqueRateLimit", "UndefinedField", "Watchdog", "default_glitch_speed",
]


def default_glitch_speed(robot) -> np.ndarray:
    """Twice the URDF velocity limits (n,) [rad/s], 20 rad/s where a joint has none."""
    v = np.asarray(robot.velocity_limit, dtype=float)
    return np.where(np.isfinite(v), 2.0 * v, 20.0)


class SafetyLayer:
    """The controller behind the safety elements (same ``reset`` / ``step`` API).

    Args:
        controller: the law.
        elements: the elements, any order (they are run by stage, in list order within one).

    Attributes:
        finished: True once an element stopped the run.
        reason: why it stopped ('' while running).
    """

    def __init__(self, controller, elements: list[SafetyElement]) -> None:
        self.controller = controller
        self.elements = list(elements)
        self._by = {s: [e for e in self.elements if e.stage == s]
                    for s in ("measurement", "undefined", "torque")}
        self.finished = False
        self.reason = ""
        self.stop = next((e for e in self.elements if isinstance(e, StopRequest)), None)
        self._measure = self._by["measurement"]
        self._torques = self._by["torque"]
        self._redefined = [e.defined for e in self._by["undefined"] if hasattr(e, "defined")]

    @classmethod
    def default(cls, controller, period: float, section=None) -> SafetyLayer:
        """Every element with its documented default, or with a ``safety:`` section's values."""
        robot = controller.robot
        g = robot.gravity
        if section is None:
            from pvfc.config import SafetySection

            section = SafetySection()
        els: list[SafetyElement] = [StopRequest()]
        if section.watchdog_stop is not None:
            # the start-up grace stays inside the soft start (none without one)
            grace = min(section.watchdog_grace, section.soft_start or 0.0)
            els.append(Watchdog(period, section.watchdog_late or 2.5, section.watchdog_stop,
                                grace))
        speed = section.glitch_speed
        els.append(GlitchFilter(default_glitch_speed(robot) if speed is None else
                                np.full(robot.n, float(speed))))
        els.append(UndefinedField(g, section.undefined_field, section.undefined_grace))
        if section.soft_start is not None:
            els.append(SoftStart(section.soft_start))
        if section.torque_rate is not None:
            els.append(TorqueRateLimit(robot.n, section.torque_rate))
        return cls(controller, els)

    @property
    def counts(self) -> dict[str, int]:
        """How often each element acted since reset (by class name)."""
        return {type(e).__name__: int(e.count) for e in self.elements}

    def request_stop(self, reason: str = "stop requested") -> None:
        """Finish at the next sample (a :class:`StopRequest` element must be present)."""
        if self.stop is None:
            raise SafetyConfigError("this safety layer has no StopRequest element")
        self.stop.request(reason)

    def reset(self, q0: np.ndarray, qdot0: np.ndarray | None = None):
        """Start the law at q0 [rad]; the first torque sent is g(q0) [N m] ramped by SoftStart."""
        out = self.controller.reset(q0, qdot0)
        tau_start = np.array(self.controller.robot.gravity(np.asarray(q0, dtype=float)))
        for e in self.elements:
            e.reset(q0, tau_start)
        self._t = 0.0
        self._pending = 0.0
        self.finished = False
        self.reason = ""
        cmd = self._torque(Command(0.0, 0.0, np.asarray(q0, dtype=float), out.tau))
        self._last = out._replace(tau=cmd.tau)
        return self._last

    def _torque(self, cmd: Command) -> Command:
        for e in self._by["torque"]:
            cmd = e.apply(cmd)
        return cmd

    def step(self, q_measured: np.ndarray, dt: float, qdot_measured=None):
        """One sample through the layer: the :class:`~pvfc.controller.StepOutput` to send.

        Args:
            q_measured: joint positions (n,) [rad].
            dt: time since the previous call [s].
            qdot_measured: passed to the law (reference estimator only).

        Returns:
            The law's output with the torque [N m] the layer lets through; after a stop, the
            last output (check :attr:`finished`).
        """
        if self.finished:
            return self._last
        if not (dt >= 0.0 and math.isfinite(dt)):
            dt = 0.0
        self._t += dt
        self._pending += dt
        q = np.asarray(q_measured, dtype=float)
        cmd = Command(self._t, self._pending, q, None)
        for e in self._measure:
            cmd = e.apply(cmd)
            if cmd.action != "run":
                break
        if cmd.action == "stop":
            return self._finish(cmd.reason)
        if cmd.action == "hold":
            return self._last
        self._pending = 0.0
        try:
            out = self.controller.step(q, cmd.dt, qdot_measured)
        except (FieldError, SingularityError) as exc:
            cmd = cmd._replace(reason=str(exc))
            for e in self._by["undefined"]:
                cmd = e.apply(cmd)
            if cmd.action == "stop" or cmd.tau is None:
                return self._finish(cmd.reason or str(exc))
            out = self._last._replace(tau=cmd.tau)
        else:
            for defined in self._redefined:
                defined()
        tau = out.tau
        cmd = Command(cmd.t, cmd.dt, q, tau, cmd.action, cmd.reason)
        for e in self._torques:
            cmd = e.apply(cmd)
        self._last = out if cmd.tau is tau else out._replace(tau=cmd.tau)
        return self._last

    def _finish(self, reason: str):
        self.finished = True
        self.reason = reason
        return self._last

"""The hardware safety profile: on for every driver, whatever the scenario's ``safety:`` says.

It sits between the law's torque and the robot, after the optional :class:`pvfc.safety.
SafetyLayer`, and acts on what is **sent**:

1. the first command is zero torque for a robot that adds its own gravity (pvfc's tau = g(q0)),
   g(q0) for one that does not; a soft start ramps the law's torque in from g(q0)
   (``soft_start`` s, the smooth step of :func:`pvfc.safety.soft_start.ramp`);
2. effort limits saturate each joint and are counted;
3. for a robot that adds gravity (``Driver.adds_gravity``), what is sent is tau - g(q) of pvfc's
   model (the robot's own g(q) replaces pvfc's);
4. a torque-rate limit (default 500 N m/s, half of the 1000 N m/s the Franka's interface
   refuses) clips the change of the sent torque per robot period, the first cycle included.

It stops the run (the loop then brakes and finishes the motion, exit 1) when a joint leaves its
position limits shrunk by ``position_margin``, when a joint speed (the robot's measured one)
exceeds ``velocity_fraction`` of its limit, when the robot's clock jumps by more than
``late_stop`` periods (a late cycle is one whose ``readOnce`` period exceeds the robot's
period; each is counted), or when one step computes longer than ``compute_stop`` (steps over
``compute_budget`` are counted). The limits are the robot's own (the FCI's documented values for
a Franka, :meth:`pvfc.drivers.base.Driver.limits`) intersected with the URDF's.

The per-cycle work is plain Python on n floats (cheaper than NumPy's per-call overhead for 7
joints) plus one Pinocchio call for g(q).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from pvfc.drivers.base import RobotLimits
from pvfc.exceptions import ConfigError
from pvfc.safety.soft_start import ramp

#: default torque-rate limit on what is sent [N m/s]
DEFAULT_TORQUE_RATE = 500.0


@dataclass(frozen=True)
class ProfileSettings:
    """The profile's numbers (``driver.profile`` keys of a scenario).

    Attributes:
        torque_rate: limit on the sent torque's rate [N m/s] (every joint).
        soft_start: ramp-in time of the law's torque [s].
        position_margin: stop this far inside the position limits [rad].
        velocity_fraction: stop above this fraction of the velocity limits [1].
        late_stop: stop when the robot's clock jumps by more than this many periods.
        compute_budget: a step computing longer than this is counted [s].
        compute_stop: a step computing longer than this stops the run [s].
        brake_time: longest braking (joint damping) before the motion is finished [s].
    """

    torque_rate: float = DEFAULT_TORQUE_RATE
    soft_start: float = 0.5
    position_margin: float = 0.03
    velocity_fraction: float = 0.8
    late_stop: float = 20.0
    compute_budget: float = 5e-4
    compute_stop: float = 0.02
    brake_time: float = 0.3

    def validated(self) -> ProfileSettings:
        """Self, or ConfigError naming the key and the valid range."""
        checks = {
            "torque_rate": self.torque_rate > 0, "soft_start": self.soft_start > 0,
            "position_margin": self.position_margin >= 0,
            "velocity_fraction": 0 < self.velocity_fraction <= 1,
            "late_stop": self.late_stop > 1, "compute_budget": self.compute_budget > 0,
            "compute_stop": self.compute_stop >= self.compute_budget,
            "brake_time": self.brake_time >= 0,
        }
        for key, ok in checks.items():
            value = getattr(self, key)
            if not (ok and math.isfinite(value)):
                raise ConfigError(f"driver.profile.{key}: {value!r} is out of range (torque_rate, "
                                  "soft_start, late_stop > 1, compute_budget > 0; "
                                  "0 < velocity_fraction <= 1; compute_stop >= compute_budget; "
                                  "position_margin, brake_time >= 0)")
        return self


class HardwareProfile:
    """The profile for one run (see the module docstring).

    Args:
        robot: pvfc's :class:`~pvfc.robot.Robot` (its g(q) and URDF limits).
        limits: the robot's own limits (:meth:`pvfc.drivers.base.Driver.limits`).
        period: the robot's control period [s].
        adds_gravity: the robot adds its own g(q) to what it is sent.
        settings: the numbers.
        enabled: False turns the profile off (``pvfc drive --no-hardware-profile``, the loud
            flag): the law's torque is sent as it is (less g(q) for a robot that adds it).

    Attributes:
        limits: the limits in force (robot's intersected with the URDF's).
        counts: how often each part acted: ``soft_start``, ``effort_saturated``,
            ``rate_limited``, ``late_cycles``, ``lost_cycles``, ``slow_steps``.
        reason: why it stopped the run ('' while running).
    """

    def __init__(self, robot, limits: RobotLimits, period: float, adds_gravity: bool,
                 settings: ProfileSettings | None = None, enabled: bool = True) -> None:
        self.settings = s = (settings or ProfileSettings()).validated()
        self.enabled = bool(enabled)
        self.robot = robot
        self.limits = lim = limits.intersect(robot)
        self.period = float(period)
        self.adds_gravity = bool(adds_gravity)
        self._ws = robot.workspace()
        self._n = robot.n
        self._rate = np.minimum(np.asarray(lim.torque_rate, float), s.torque_rate)
        self._step = (self._rate * self.period).tolist()  # largest change per robot period
        self._effort = lim.effort.tolist()
        self._lo = (lim.lower + s.position_margin).tolist()
        self._hi = (lim.upper - s.position_margin).tolist()
        self._vmax = (s.velocity_fraction * lim.velocity).tolist()
        self.counts: dict[str, int] = {}
        self.reason = ""

    # -- start ---------------------------------------------------------------------------
    def gravity(self, q) -> list[float]:
        """g(q) (n,) [N m] of pvfc's model, as a list."""
        self._ws.set_q(np.asarray(q, dtype=float))
        return self._ws.gravity().tolist()

    def check_start(self, q) -> None:
        """Raise ConfigError (exit 2) when the posture is outside the limits less the margin."""
        bad = self.outside(q)
        if bad:
            raise ConfigError(f"the robot's posture is outside the hardware limits: {bad}; move "
                              "it (guiding mode) well inside its joint limits and retry")

    def reset(self, q0) -> list[float]:
        """Start at the measured q0 [rad]; returns the first command to send (n,) [N m]."""
        self._g0 = self.gravity(q0)
        self._first = [0.0] * self._n if self.adds_gravity else list(self._g0)
        self._last = list(self._first)
        self.first = list(self._first)
        self.counts = {"soft_start": 0, "effort_saturated": 0, "rate_limited": 0,
                       "late_cycles": 0, "lost_cycles": 0, "slow_steps": 0}
        self.reason = ""
        return list(self._first)

    # -- every cycle ---------------------------------------------------------------------
    def command(self, q, tau, t: float) -> tuple[list[float], list[float]]:
        """The torque to send for the law's ``tau`` (n,) [N m] at time t [s] since the start.

        Returns:
            (sent, applied): the command for the robot, and pvfc's tau it amounts to
            (sent + g(q) when the robot adds gravity), both lists of n floats [N m].
        """
        c = self.counts
        if t <= 0.0:  # the first command: zero torque (pvfc's tau = g(q0)), profile on or off
            self._last = list(self._first)
            g = self.gravity(q) if self.adds_gravity else None
            applied = [a + b for a, b in zip(self._first, g, strict=True)] if g is not None \
                else list(self._first)
            return list(self._first), applied
        law = tau.tolist() if hasattr(tau, "tolist") else list(tau)
        if not self.enabled:
            g = self.gravity(q) if self.adds_gravity else None
            sent = [a - b for a, b in zip(law, g, strict=True)] if g is not None else law
            self._last = sent
            return sent, law
        g0 = self._g0
        if t < self.settings.soft_start:
            r = ramp(t, self.settings.soft_start)
            law = [a + r * (b - a) for a, b in zip(g0, law, strict=True)]
            c["soft_start"] += 1
        sat = False
        for i, (v, e) in enumerate(zip(law, self._effort, strict=True)):
            if v > e:
                law[i], sat = e, True
            elif v < -e:
                law[i], sat = -e, True
        if sat:
            c["effort_saturated"] += 1
        g = self.gravity(q) if self.adds_gravity else None
        sent = [a - b for a, b in zip(law, g, strict=True)] if g is not None else law
        limited = False
        for i, (v, last, d) in enumerate(zip(sent, self._last, self._step, strict=True)):
            if v > last + d:
                sent[i], limited = last + d, True
            elif v < last - d:
                sent[i], limited = last - d, True
        if limited:
            c["rate_limited"] += 1
        self._last = sent
        applied = [a + b for a, b in zip(sent, g, strict=True)] if g is not None else list(sent)
        return sent, applied

    def brake(self, q, dq, damping) -> tuple[list[float], list[float]]:
        """A braking command: joint damping -D dq [N m] (D (n,) [N m s/rad]), within the limits.

        Ramps from the last command at the torque-rate limit; the robot's gravity (or g(q) of
        pvfc's model for a robot that does not add it) holds the arm meanwhile.
        """
        g = self.gravity(q)
        want = [-d * v for d, v in zip(damping, dq.tolist(), strict=True)]
        if not self.adds_gravity:
            want = [a + b for a, b in zip(want, g, strict=True)]
        sent = []
        for v, last, d, e in zip(want, self._last, self._step, self._effort, strict=True):
            v = min(max(v, last - d), last + d)
            sent.append(min(max(v, -e), e))
        self._last = sent
        applied = [a + b for a, b in zip(sent, g, strict=True)] if self.adds_gravity else sent
        return sent, applied

    def outside(self, q) -> str:
        """'' when q is inside the position limits less the margin, else which joint, where."""
        for i, (v, lo, hi) in enumerate(zip(q.tolist(), self._lo, self._hi, strict=True)):
            if not lo <= v <= hi:
                name = self.robot.joint_names[i]
                return (f"joint {name} at {v:.4f} rad, outside [{lo:.4f}, {hi:.4f}] rad (limits "
                        f"less driver.profile.position_margin = {self.settings.position_margin:g})")
        return ""

    def watch(self, q, dq, dt: float, compute: float) -> str:
        """Check one cycle: '' to go on, else why the run stops (also kept in :attr:`reason`).

        Args:
            q: measured positions (n,) [rad].
            dq: the robot's measured velocities (n,) [rad/s].
            dt: the robot-clock time since the previous state [s].
            compute: the previous step's compute time [s].
        """
        c = self.counts
        if not self.enabled:
            return ""
        T = self.period
        if dt > 1.5 * T:
            c["late_cycles"] += 1
            c["lost_cycles"] += max(int(round(dt / T)) - 1, 1)
            if dt > self.settings.late_stop * T:
                return self._stop(f"the robot's clock jumped by {dt * 1e3:.3g} ms (> "
                                  f"driver.profile.late_stop = {self.settings.late_stop:g} "
                                  "periods): the arm was open-loop too long")
        if compute > self.settings.compute_budget:
            c["slow_steps"] += 1
            if compute > self.settings.compute_stop:
                return self._stop(f"one step computed for {compute * 1e3:.3g} ms (> "
                                  "driver.profile.compute_stop = "
                                  f"{self.settings.compute_stop * 1e3:g} ms)")
        bad = self.outside(q)
        if bad:
            return self._stop(bad)
        for i, (v, vmax) in enumerate(zip(dq.tolist(), self._vmax, strict=True)):
            if not abs(v) <= vmax:
                return self._stop(
                    f"joint {self.robot.joint_names[i]} moved at {v:.3g} rad/s, above "
                    f"{vmax:.3g} rad/s (driver.profile.velocity_fraction = "
                    f"{self.settings.velocity_fraction:g} of its limit)")
        return ""

    def _stop(self, reason: str) -> str:
        self.reason = reason
        return reason

    def describe(self) -> dict[str, Any]:
        """The ``driver.profile`` block of ``summary.json``."""
        lim = self.limits
        return {
            "settings": asdict(self.settings), "counts": dict(self.counts),
            "reason": self.reason, "torque_rate": self._rate.tolist(),
            "limits": {"lower": lim.lower.tolist(), "upper": lim.upper.tolist(),
                       "velocity": lim.velocity.tolist(), "effort": lim.effort.tolist(),
                       "source": lim.source},
            "adds_gravity": self.adds_gravity, "enabled": self.enabled,
        }

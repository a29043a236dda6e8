"""Soft start: the law's torque ramped in from the holding torque over a set time."""

from __future__ import annotations

import numpy as np

from pvfc.safety.base import Command, SafetyElement
from pvfc.safety.exceptions import SafetyConfigError

#: default ramp-in time [s]
DEFAULT_DURATION = 0.2


def ramp(t: float, duration: float) -> float:
    """Smooth step s(t) = 3 x^2 - 2 x^3, x = t / duration clipped to [0, 1]."""
    x = min(max(t / duration, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


class SoftStart(SafetyElement):
    """tau_out = tau_start + s(t) (tau - tau_start): s rises smoothly from 0 to 1 in ``duration``.

    tau_start is the torque applied when the layer starts: the gravity torque g(q0) of the
    controller's model (the arm held at rest). After ``duration`` the torque passes unchanged.

    Args:
        duration: ramp-in time [s], > 0 (default 0.2 s).
    """

    stage = "torque"

    def __init__(self, duration: float = DEFAULT_DURATION) -> None:
        if not duration > 0:
            raise SafetyConfigError(f"safety.soft_start must be > 0 [s]; got {duration}")
        self.duration = float(duration)
        self._start = None

    def reset(self, q0, tau_start) -> None:
        """Ramp from tau_start [N m]."""
        super().reset(q0, tau_start)
        self._start = np.array(tau_start, dtype=float)

    def apply(self, cmd: Command) -> Command:
        """Blend the law's torque into the holding torque while t < duration."""
        if cmd.tau is None or cmd.t >= self.duration:
            return cmd
        self.count += 1
        s = ramp(cmd.t, self.duration)
        return cmd._replace(tau=self._start + s * (cmd.tau - self._start))

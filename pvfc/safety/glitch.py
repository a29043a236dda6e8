"""Encoder glitch rejection: a jump no physical motion explains is not given to the law."""

from __future__ import annotations

import numpy as np

from pvfc.safety.base import Command, SafetyElement
from pvfc.safety.exceptions import SafetyConfigError

#: the margin [rad] added to max_speed * dt (a few encoder counts and noise)
DEFAULT_MARGIN = 1e-3
#: consecutive rejected samples after which the run stops
DEFAULT_MAX_CONSECUTIVE = 3


class GlitchFilter(SafetyElement):
    """Reject a sample whose jump from the last accepted one exceeds max_speed dt + margin.

    A rejected sample is not given to the law (``hold``: the last torque stays); the next
    sample is compared with the last accepted one over the time since it. More than
    ``max_consecutive`` rejections in a row stop the run (the encoder, not a glitch).

    Args:
        max_speed: fastest physical joint speed (n,) [rad/s], > 0 (default twice the URDF's
            velocity limit, 20 rad/s where none).
        margin: allowance [rad] for quantization and noise (default 1e-3).
        max_consecutive: rejections in a row before stopping (default 3).
    """

    stage = "measurement"

    def __init__(self, max_speed, margin: float = DEFAULT_MARGIN,
                 max_consecutive: int = DEFAULT_MAX_CONSECUTIVE) -> None:
        v = np.asarray(max_speed, dtype=float)
        if not np.all(v > 0) or not margin >= 0 or max_consecutive < 1:
            raise SafetyConfigError(f"safety.glitch_speed must be > 0 [rad/s]; got {v.tolist()}")
        self.max_speed, self.margin, self.max_consecutive = v, float(margin), int(max_consecutive)
        self._q: list[float] = []
        self._v: list[float] = []
        self._run = 0

    def reset(self, q0, tau_start) -> None:
        """The first measurement is the reference."""
        super().reset(q0, tau_start)
        self._q = np.asarray(q0, dtype=float).tolist()
        self._v = np.broadcast_to(self.max_speed, (len(self._q),)).tolist()
        self._run = 0

    def apply(self, cmd: Command) -> Command:
        """Hold on an implausible jump; stop after too many in a row."""
        ql = cmd.q.tolist()
        dt, margin = cmd.dt, self.margin
        if all(abs(x - p) <= v * dt + margin for x, p, v in zip(ql, self._q, self._v,
                                                               strict=True)):
            self._q = ql
            self._run = 0
            return cmd
        jump = np.abs(cmd.q - np.array(self._q))
        bound = np.array(self._v) * dt + margin
        self.count += 1
        self._run += 1
        i = int(np.argmax(jump - bound))
        what = f"encoder glitch: joint {i} jumped {jump[i]:.3g} rad in {cmd.dt:.3g} s"
        if self._run > self.max_consecutive:
            return cmd._replace(action="stop", reason=f"{what} ({self._run} samples in a row)")
        return cmd._replace(action="hold", reason=what)

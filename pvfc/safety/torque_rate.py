"""Torque-rate limit: |tau_k - tau_{k-1}| <= rate dt per joint."""

from __future__ import annotations

import numpy as np

from pvfc.safety.base import Command, SafetyElement
from pvfc.safety.exceptions import SafetyConfigError

#: default rate [N m/s]. libfranka limits the Panda's commanded torque to 1000 N m/s, but on the
#: paper's fast circle (0.65 m/s on r = 8.5 cm) a 1000 N m/s limit drives the loop into a limit
#: cycle (contour RMS 16 mm instead of 0.46 mm); from 2000 N m/s on it changes nothing there.
#: The law's own rate is ~170 N m/s (p99) in steady state, ~5500 N m/s in its first sample.
DEFAULT_RATE = 5000.0


class TorqueRateLimit(SafetyElement):
    """Clip each joint's torque change to rate * dt [N m] from the last torque sent.

    Args:
        rate: largest torque rate [N m/s], scalar or (n,), > 0 (default 5000 N m/s).
        n: number of joints.
    """

    stage = "torque"

    def __init__(self, n: int, rate=DEFAULT_RATE) -> None:
        r = np.broadcast_to(np.asarray(rate, dtype=float), (n,)).copy()
        if not np.all(r > 0):
            raise SafetyConfigError(f"safety.torque_rate must be > 0 [N m/s]; got {r.tolist()}")
        self.rate = r
        self._rate = r.tolist()
        self._last = [0.0] * n

    def reset(self, q0, tau_start) -> None:
        """Start from the torque applied now, tau_start [N m]."""
        super().reset(q0, tau_start)
        self._last = np.asarray(tau_start, dtype=float).tolist()

    def apply(self, cmd: Command) -> Command:
        """Clip the change since the last torque sent; remembers what it sends.

        Plain floats (a few joints: cheaper than NumPy's per-call overhead).
        """
        if cmd.tau is None:
            return cmd
        dt = cmd.dt
        out = cmd.tau.tolist()
        changed = False
        for i, (t, last, r) in enumerate(zip(out, self._last, self._rate, strict=True)):
            s = r * dt
            d = t - last  # the change, compared as computed: |d| <= s passes t unchanged
            if d > s:
                out[i] = last + s
                changed = True
            elif d < -s:
                out[i] = last - s
                changed = True
        self._last = out
        if changed:
            self.count += 1
            return cmd._replace(tau=np.array(out))
        return cmd

"""What to send when the field becomes undefined mid-run (its centre, outside its domain)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pvfc.safety.base import Command, SafetyElement
from pvfc.safety.exceptions import SafetyConfigError


class UndefinedField(SafetyElement):
    """The action when the law raises because the field is undefined at the measured q.

    ``gravity``: send the model's gravity torque g(q) (the arm floats, friction brakes it)
    for up to ``grace`` seconds in a row, then stop; ``stop``: stop at once.

    Args:
        gravity: g(q) (n,) [N m] of the controller's model.
        action: ``gravity`` (default) or ``stop``.
        grace: longest gravity hold [s] (default 0.05 s).
    """

    stage = "undefined"

    def __init__(self, gravity: Callable[[np.ndarray], np.ndarray], action: str = "gravity",
                 grace: float = 0.05) -> None:
        if action not in ("gravity", "stop") or not grace >= 0:
            raise SafetyConfigError(f"safety.undefined_field: 'gravity' or 'stop' with "
                                    f"undefined_grace >= 0 [s]; got {action!r}, {grace}")
        self.gravity, self.action, self.grace = gravity, action, float(grace)
        self._since: float | None = None

    def reset(self, q0, tau_start) -> None:
        """Field defined at start."""
        super().reset(q0, tau_start)
        self._since = None

    def defined(self) -> None:
        """The law computed a torque again: the grace period restarts."""
        self._since = None

    def apply(self, cmd: Command) -> Command:
        """Gravity torque within the grace period, else stop."""
        self.count += 1
        if self._since is None:
            self._since = cmd.t
        if self.action == "stop" or cmd.t - self._since > self.grace:
            return cmd._replace(action="stop", reason=f"field undefined at t = {cmd.t:.6g} s "
                                f"({cmd.reason})")
        return cmd._replace(tau=np.array(self.gravity(cmd.q), dtype=float))

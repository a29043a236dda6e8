"""Watchdog: late samples (dt > late x T) are counted; too late ones (dt > stop x T) stop."""

from __future__ import annotations

from pvfc.safety.base import Command, SafetyElement
from pvfc.safety.exceptions import SafetyConfigError


class Watchdog(SafetyElement):
    """Late and missing samples.

    While no sample arrives the last torque stays applied (the driver's zero-order hold:
    ``hold``); a sample later than ``late`` periods is used with its measured dt and counted;
    one later than ``stop`` periods (or :meth:`poll` past it) stops the run: the arm has been
    open-loop too long.

    Args:
        period: the control period T [s].
        late: late threshold, in periods (> 1, default 2.5).
        stop: stop threshold, in periods (> late, default 20).
    """

    stage = "measurement"

    def __init__(self, period: float, late: float = 2.5, stop: float = 20.0) -> None:
        if not (period > 0 and 1 < late < stop):
            raise SafetyConfigError(
                f"safety.watchdog_late / watchdog_stop: need 1 < late < stop (periods) and "
                f"T > 0; got late={late}, stop={stop}, T={period}")
        self.period, self.late, self.stop = float(period), float(late), float(stop)

    def poll(self, since_last: float) -> str:
        """``run``, ``hold`` (late: keep the last torque) or ``stop`` after ``since_last`` [s]."""
        if since_last > self.stop * self.period:
            return "stop"
        return "hold" if since_last > self.late * self.period else "run"

    def apply(self, cmd: Command) -> Command:
        """Stop beyond ``stop`` periods; count a late sample (it is still used)."""
        verdict = self.poll(cmd.dt)
        if verdict == "stop":
            self.count += 1
            return cmd._replace(action="stop", reason=(
                f"watchdog: no sample for {cmd.dt:.6g} s (> {self.stop:g} periods)"))
        if verdict == "hold":
            self.count += 1
        return cmd

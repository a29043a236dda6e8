"""Watchdog: late samples (dt > late x T) are counted; too late ones (dt > stop x T) stop.

A start-up grace (``safety.watchdog_grace`` [s], default :data:`DEFAULT_GRACE`) keeps a late
sample in the run's first ``grace`` seconds from stopping it (it is still counted): the first
cycles of a process are the ones a scheduler or a one-time cost delays, and during them the
soft start (``safety.soft_start``, 0.2 s) holds the torque near g(q0), so a held torque is safe.
:meth:`pvfc.safety.SafetyLayer.default` keeps the grace inside the soft start (at most
``safety.soft_start``; none without a soft start).
"""

from __future__ import annotations

from pvfc.safety.base import Command, SafetyElement
from pvfc.safety.exceptions import SafetyConfigError

#: start-up grace of the watchdog [s] (inside the default soft start of 0.2 s)
DEFAULT_GRACE = 0.1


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
        grace: start-up grace [s] (>= 0): a sample arriving at layer time t < grace never
            stops the run (module docstring).
    """

    stage = "measurement"

    def __init__(self, period: float, late: float = 2.5, stop: float = 20.0,
                 grace: float = 0.0) -> None:
        if not (period > 0 and 1 < late < stop):
            raise SafetyConfigError(
                f"safety.watchdog_late / watchdog_stop: need 1 < late < stop (periods) and "
                f"T > 0; got late={late}, stop={stop}, T={period}")
        if not (grace >= 0 and grace < float("inf")):
            raise SafetyConfigError(f"safety.watchdog_grace: need a finite grace >= 0 [s]; "
                                    f"got {grace}")
        self.period, self.late, self.stop = float(period), float(late), float(stop)
        self.grace = float(grace)

    def poll(self, since_last: float) -> str:
        """``run``, ``hold`` (late: keep the last torque) or ``stop`` after ``since_last`` [s]."""
        if since_last > self.stop * self.period:
            return "stop"
        return "hold" if since_last > self.late * self.period else "run"

    def apply(self, cmd: Command) -> Command:
        """Stop beyond ``stop`` periods; count a late sample (it is still used)."""
        verdict = self.poll(cmd.dt)
        if verdict == "stop" and cmd.t < self.grace:  # start-up grace: counted, not stopped
            verdict = "hold"
        if verdict == "stop":
            self.count += 1
            return cmd._replace(action="stop", reason=(
                f"watchdog: no sample for {cmd.dt:.6g} s (> {self.stop:g} periods)"))
        if verdict == "hold":
            self.count += 1
        return cmd

"""A stop request (libfranka's "finished"): from the user, a signal handler or a callback."""

from __future__ import annotations

from pvfc.safety.base import Command, SafetyElement


class StopRequest(SafetyElement):
    """Stops the run at the next sample once :meth:`request` was called."""

    stage = "measurement"

    def __init__(self) -> None:
        self.requested = ""

    def reset(self, q0, tau_start) -> None:
        """Clear a pending request."""
        super().reset(q0, tau_start)
        self.requested = ""

    def request(self, reason: str = "stop requested") -> None:
        """Ask the layer to finish at the next sample."""
        self.requested = reason or "stop requested"

    def apply(self, cmd: Command) -> Command:
        """``stop`` once requested."""
        if self.requested:
            self.count += 1
            return cmd._replace(action="stop", reason=self.requested)
        return cmd

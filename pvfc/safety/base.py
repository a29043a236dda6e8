"""The base class of a safety element and the command it acts on."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, Literal, NamedTuple

import numpy as np

Action = Literal["run", "hold", "stop"]


class Command(NamedTuple):
    """What flows through the safety layer at one sample.

    Attributes:
        t: time since the layer's reset [s].
        dt: time since the previous accepted sample [s] (0 at reset).
        q: measured joint positions, shape (n,) [rad].
        tau: joint torque, shape (n,) [N m]; None at the measurement stage, and when the law
            could not compute one (field undefined).
        action: ``run`` (go on), ``hold`` (keep the last torque, do not step the law) or
            ``stop`` (end the run: the step callback reports "finished").
        reason: why an element changed the action ('' while running).
    """

    t: float
    dt: float
    q: np.ndarray
    tau: np.ndarray | None
    action: Action = "run"
    reason: str = ""


class SafetyElement(ABC):
    """One element between the law and the actuators.

    ``stage`` says where it acts: ``measurement`` (before the law, tau is None), ``torque``
    (after the law, on its torque) or ``undefined`` (when the law raised because the field is
    undefined, tau is None). :meth:`apply` returns the command unchanged when nothing is wrong.
    """

    stage: ClassVar[str] = "torque"
    #: how often the element changed a command since reset
    count: int = 0

    def reset(self, q0: np.ndarray, tau_start: np.ndarray) -> None:
        """Start a run at the measured q0 [rad], with tau_start (n,) [N m] applied."""
        self.count = 0

    @abstractmethod
    def apply(self, cmd: Command) -> Command:
        """The command after this element (a new Command when it changes anything)."""

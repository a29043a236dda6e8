"""Control laws as plug-ins: ``controller.type`` and its ``controller.params``.

One file per law (its source and equations in its docstring), each declaring by capability
what it works with (docs/CONTRACTS.md, "Capabilities"):

* ``paper`` (default): the paper's hierarchical law (15), (19)-(20),
  :class:`pvfc.controller.VelocityFieldController` (its gains are ``controller.Kv`` and the
  estimator's; it takes no ``controller.params``);
* ``passive`` (:mod:`.passive`): Li-Horowitz passive velocity field control (IEEE T-RA 1999);
* ``pi`` (:mod:`.pi`): a model-free proportional-integral velocity field law;
* ``tracking`` (:mod:`.tracking`): timed tracking of the field's curve (computed torque or PD+).

:func:`check_params` validates a scenario's ``controller.params`` per type (unknown keys
rejected with the valid ones); :func:`make` builds a law; :func:`describe` lists them.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Any

from pvfc.controller import VelocityFieldController
from pvfc.controllers.base import ControllerParam, FeedbackLaw, check_law_params
from pvfc.controllers.passive import PassiveVelocityField
from pvfc.controllers.pi import PIVelocityField
from pvfc.controllers.tracking import CurveReference, TimedTracking
from pvfc.exceptions import ConfigError

__all__ = [
    "CONTROLLERS",
    "ControllerParam",
    "CurveReference",
    "FeedbackLaw",
    "PIVelocityField",
    "PassiveVelocityField",
    "TimedTracking",
    "check_params",
    "check_type",
    "describe",
    "make",
]

#: ``controller.type`` -> the law's class
CONTROLLERS: dict[str, type] = {
    cls.name: cls for cls in (
        VelocityFieldController, PassiveVelocityField, PIVelocityField, TimedTracking,
    )
}
#: the default ``controller.type``
DEFAULT = "paper"


def check_type(kind: Any) -> str:
    """Return ``kind`` if it is a controller type, else raise ConfigError listing the valid ones."""
    if not isinstance(kind, str) or kind not in CONTROLLERS:
        close = difflib.get_close_matches(str(kind), list(CONTROLLERS), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        from pvfc._limits import short

        raise ConfigError(f"controller.type: unknown controller {short(kind)}{hint}; valid: "
                          f"{', '.join(CONTROLLERS)}")
    return kind


def params_of(kind: str) -> dict[str, ControllerParam]:
    """The ``controller.params`` of a type (the paper's law has none)."""
    cls = CONTROLLERS[check_type(kind)]
    return cls.all_params() if hasattr(cls, "all_params") else {}


def check_params(kind: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """Validate ``controller.params`` for controller type ``kind`` (ConfigError otherwise)."""
    return check_law_params(check_type(kind), params_of(kind), params)


def make(kind: str, params: Mapping[str, Any] | None, robot, field, estimator, Kv=None,
         **options: Any):
    """Build the law ``kind`` on robot, field and estimator.

    Args:
        kind: a ``controller.type``.
        params: its ``controller.params`` (validated).
        robot: the :class:`pvfc.robot.Robot`.
        field: the :class:`pvfc.fields.Field`.
        estimator: the :class:`pvfc.estimators.Estimator`.
        Kv: K_v [N m] of the paper's law (ignored by the others; None: the paper law's
            deprecated default, with its warning).
        **options: the kinematic control's options (damping, friction, torque_limit, ...).

    Raises:
        ConfigError: an unknown type or parameter; the law's own typed errors.
    """
    cls = CONTROLLERS[check_type(kind)]
    if cls is VelocityFieldController:
        check_params(kind, params or {})
        return VelocityFieldController(robot, field, estimator, Kv, **options)
    return cls(robot, field, estimator, params, **options)


def describe() -> dict[str, dict[str, Any]]:
    """Every controller type: description, capabilities and parameters (units, defaults)."""
    out = {}
    for name, cls in CONTROLLERS.items():
        desc = getattr(cls, "description", "") or (
            "the paper's hierarchical law (15), (19)-(20) (gains: controller.Kv, estimator)")
        out[name] = {
            "description": desc,
            "capabilities": sorted(getattr(cls, "capabilities", ())),
            "params": {k: {"unit": p.unit, "default": p.default, "description": p.description,
                           **({"choices": list(p.choices)} if p.kind == "choice" else {})}
                       for k, p in params_of(name).items()},
        }
    return out

"""Velocity estimators for the joint velocity loop: the paper's filter and references.

``make(spec, n)`` builds one from a scenario's ``estimator:`` mapping, e.g.
``{"type": "filter", "A": 1000, "discretization": "implicit"}``.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Any

from pvfc.capabilities import CONTINUOUS, supports
from pvfc.estimators.base import Estimator, positive_gain
from pvfc.estimators.filter import PositionFilter
from pvfc.estimators.simple import BackwardDifference, DirtyDerivative, MeasuredVelocity
from pvfc.exceptions import ConfigError

ESTIMATORS: dict[str, type[Estimator]] = {
    cls.name: cls for cls in (PositionFilter, MeasuredVelocity, BackwardDifference, DirtyDerivative)
}
_PARAMS: dict[str, tuple[str, ...]] = {
    "filter": ("A", "discretization"),
    "velocity": (),
    "difference": (),
    "dirty_derivative": ("A",),
}


def make(spec: Mapping[str, Any], n: int) -> Estimator:
    """Build an estimator from a mapping with ``type`` and its parameters.

    Args:
        spec: e.g. ``{"type": "filter", "A": 1000.0}``; ``A`` is a scalar or per-joint [1/s].
        n: number of joints.

    Raises:
        ConfigError: unknown type or parameter (the message lists the valid ones).
        InvalidGainError: a gain that is not positive.
    """
    spec = dict(spec)
    kind = spec.pop("type", "filter")
    if kind not in ESTIMATORS:
        close = difflib.get_close_matches(str(kind), ESTIMATORS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ConfigError(
            f"estimator.type: unknown estimator {kind!r}{hint}; valid: {', '.join(ESTIMATORS)}"
        )
    valid = _PARAMS[kind]
    params = {k: v for k, v in spec.items() if v is not None}
    for key in params:
        if key not in valid:
            raise ConfigError(
                f"estimator.{key}: not a parameter of estimator '{kind}'; "
                f"valid: {', '.join(valid) or '(none)'}"
            )
    return ESTIMATORS[kind](n, **params)


def check_continuous(estimator: Estimator) -> None:
    """Refuse an estimator without a continuous-time form for ``simulation.mode: continuous``.

    Decided by the declared ``"continuous"`` capability (:mod:`pvfc.capabilities`), so a new
    estimator takes part by declaring it.

    Raises:
        ConfigError: the estimator does not declare the capability (the message names the
            estimators that do).
    """
    if supports(estimator, CONTINUOUS):
        return
    valid = [name for name, cls in ESTIMATORS.items() if supports(cls, CONTINUOUS)]
    raise ConfigError(
        f"simulation.mode: 'continuous' needs an estimator with a continuous-time form, and "
        f"estimator.type {estimator.name!r} has none; valid in continuous mode: "
        f"{', '.join(valid)} (or set simulation.mode: sampled)"
    )


__all__ = [
    "ESTIMATORS",
    "BackwardDifference",
    "DirtyDerivative",
    "Estimator",
    "MeasuredVelocity",
    "PositionFilter",
    "check_continuous",
    "make",
    "positive_gain",
]

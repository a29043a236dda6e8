"""Velocity estimators for the joint velocity loop: the paper's filter, references, baselines.

``make(spec, n)`` builds one from a scenario's ``estimator:`` mapping, e.g.
``{"type": "filter", "A": 1000, "discretization": "implicit"}`` or
``{"type": "least_squares", "window": 0.004, "order": 1}``. One file per estimator:

* ``filter`` (:mod:`.filter`): the paper's position filter (23)-(24);
* ``velocity``, ``difference``, ``dirty_derivative`` (:mod:`.simple`): references;
* ``kalman`` (:mod:`.kalman`), ``levant`` (:mod:`.levant`), ``least_squares``
  (:mod:`.least_squares`), ``high_gain`` (:mod:`.high_gain`), ``adaptive_window``
  (:mod:`.adaptive_window`): the established baselines (issue 13). Each takes the optional
  ``feedforward`` parameter (:mod:`._feedforward`): differentiate q - sum(T omega_d) and add
  omega_d, the paper filter's structure.

:data:`PARAMS` holds every type's parameters (``estimator.params`` in a scenario) with units
and defaults (for the new estimators: the parameters the estimator study tuned for the paper's
arm, ``benchmarks/bench_estimator_study.py``; retune for another arm or sensor);
:func:`check_params` validates them, :func:`describe` lists them (``pvfc estimators``).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

from pvfc.capabilities import CONTINUOUS, supports
from pvfc.estimators._params import MeasurementModel, Param
from pvfc.estimators._params import check_params as _check
from pvfc.estimators.adaptive_window import AdaptiveWindow
from pvfc.estimators.base import Estimator, positive_gain
from pvfc.estimators.filter import PositionFilter
from pvfc.estimators.high_gain import HighGainObserver
from pvfc.estimators.kalman import KalmanEstimator
from pvfc.estimators.least_squares import LeastSquaresEndpoint
from pvfc.estimators.levant import LevantDifferentiator
from pvfc.estimators.simple import BackwardDifference, DirtyDerivative, MeasuredVelocity
from pvfc.exceptions import ConfigError

ESTIMATORS: dict[str, type[Estimator]] = {
    cls.name: cls for cls in (
        PositionFilter, MeasuredVelocity, BackwardDifference, DirtyDerivative, KalmanEstimator,
        LevantDifferentiator, LeastSquaresEndpoint, HighGainObserver, AdaptiveWindow,
    )
}
#: every type's ``estimator.params`` (the new estimators declare theirs as ``PARAMS``)
PARAMS: dict[str, dict[str, Param]] = {
    "filter": {"A": Param("1/s", 1000.0, "filter gain A of (23)-(24) (default controller.A)")},
    "velocity": {},
    "difference": {},
    "dirty_derivative": {"A": Param("1/s", 1000.0, "bandwidth a (default controller.A)")},
    **{name: dict(getattr(cls, "PARAMS", {})) for name, cls in ESTIMATORS.items()
       if hasattr(cls, "PARAMS")},
}
#: one line per type for ``pvfc estimators`` (the new estimators declare ``description``)
DESCRIPTIONS: dict[str, str] = {
    "filter": "the paper's position-only nonlinear filter (23)-(24)",
    "velocity": "the measured joint velocity (ideal reference; needs a velocity sensor)",
    "difference": "backward difference (q_k - q_{k-1}) / T",
    "dirty_derivative": "linear dirty derivative s a / (s + a), backward Euler",
    **{name: cls.description for name, cls in ESTIMATORS.items() if hasattr(cls, "description")},
}
_PARAMS: dict[str, tuple[str, ...]] = {
    **{name: tuple(p) for name, p in PARAMS.items()},
    "filter": ("A", "discretization"),
}
#: estimators whose constructor takes the sensor model (a default derived from it)
_NEEDS_MEASUREMENT = ("kalman", "adaptive_window")


def check_type(kind: Any) -> str:
    """Return ``kind`` if it is an estimator type, else raise ConfigError listing the valid ones."""
    if kind not in ESTIMATORS:
        close = difflib.get_close_matches(str(kind), ESTIMATORS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ConfigError(
            f"estimator.type: unknown estimator {kind!r}{hint}; valid: {', '.join(ESTIMATORS)}"
        )
    return str(kind)


def check_params(kind: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """Validate a scenario's ``estimator.params`` for estimator ``kind``.

    Raises:
        ConfigError: unknown type, unknown key (the message lists the valid ones) or a value
            out of range, naming the key path ``estimator.params.KEY``.
    """
    return _check(check_type(kind), PARAMS[kind], params)


def describe() -> dict[str, dict[str, Any]]:
    """Every estimator type: description, parameters (unit, default), needs, capabilities."""
    out: dict[str, dict[str, Any]] = {}
    for name, cls in ESTIMATORS.items():
        needs = ["joint positions"]
        if cls.needs_velocity:
            needs = ["joint velocities (a tachometer)"]
        if name in _NEEDS_MEASUREMENT:
            needs.append("the sensor model (encoder resolution, noise) for its defaults")
        out[name] = {
            "description": DESCRIPTIONS.get(name, ""),
            "params": {k: {"unit": p.unit, "default": p.default, "description": p.description,
                           **({"choices": list(p.choices)} if p.choices else {})}
                       for k, p in PARAMS[name].items()},
            "needs": needs,
            "continuous_time_form": supports(cls, CONTINUOUS),
            "modes": ["sampled", "continuous"] if supports(cls, CONTINUOUS) else ["sampled"],
        }
    return out


def make(spec: Mapping[str, Any], n: int, *, measurement: MeasurementModel | None = None,
         continuous_joints: Any = None) -> Estimator:
    """Build an estimator from a mapping with ``type`` and its parameters.

    Args:
        spec: e.g. ``{"type": "filter", "A": 1000.0}``; ``A`` is a scalar or per-joint [1/s].
        n: number of joints.
        measurement: the position sensor's model (for the Kalman filter's measurement variance
            and adaptive windowing's band when not given); default an ideal sensor.
        continuous_joints: boolean (n,) mask of joints whose encoder wraps at 2 pi (see
            :meth:`Estimator.set_continuous_joints`), or ``None``.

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
    if kind in _NEEDS_MEASUREMENT:
        params["measurement"] = measurement
    ff = PARAMS[kind].get("feedforward")
    feedforward = bool(params.pop("feedforward", ff.default)) if ff is not None else False
    est = ESTIMATORS[kind](n, **params)
    est.set_continuous_joints(continuous_joints)
    if feedforward:
        est.set_feedforward(True)
    return est


def derived_params(kind: str, period: float, resolution: Any = None,
                   noise_std: Any = 0.0) -> dict[str, Any]:
    """The defaults of estimator ``kind`` derived from T [s] and the sensor [rad].

    :func:`pvfc.estimators.defaults.derived_params` (the rule is documented there).
    """
    from pvfc.estimators.defaults import derived_params as _derived

    return _derived(check_type(kind), period, resolution, noise_std)


def recommendation(period: float, encoder_counts: int | None = None,
                   noise_counts: float = 0.0) -> dict[str, Any] | None:
    """The widened study's recommended estimator for the nearest condition (or None).

    The study (``benchmarks/bench_estimator_study.py --defaults``) ran every position-only
    estimator at its derived defaults on a grid of T x counts x noise; the condition nearest in
    (log T, log counts, log(1 + noise counts)) is returned with its estimator and contour error.

    Args:
        period: control period T [s].
        encoder_counts: counts per revolution (None: ideal, taken as the finest in the grid).
        noise_counts: measurement noise sigma in counts.
    """
    from pvfc.estimators._recommended import DATE, RECOMMENDED

    if not RECOMMENDED:
        return None

    def counts_of(label: str) -> float:
        return 2.0 ** float(label[2:]) if label.startswith("2^") else float(label)

    top = max(counts_of(r[1]) for r in RECOMMENDED)
    c = float(encoder_counts) if encoder_counts else top

    def dist(r: tuple) -> float:
        return math.hypot(math.hypot(math.log(r[0] * 1e-3 / period), math.log(counts_of(r[1]) / c)),
                          math.log1p(r[2]) - math.log1p(noise_counts))

    r = min(RECOMMENDED, key=dist)
    return {"T_ms": r[0], "counts": r[1], "noise_counts": r[2], "estimator": r[3],
            "contour_mm": r[4], "date": DATE}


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
    "DESCRIPTIONS",
    "ESTIMATORS",
    "PARAMS",
    "AdaptiveWindow",
    "HighGainObserver",
    "KalmanEstimator",
    "LeastSquaresEndpoint",
    "LevantDifferentiator",
    "MeasurementModel",
    "Param",
    "check_params",
    "check_type",
    "describe",
    "BackwardDifference",
    "DirtyDerivative",
    "Estimator",
    "MeasuredVelocity",
    "PositionFilter",
    "check_continuous",
    "derived_params",
    "make",
    "recommendation",
    "positive_gain",
]

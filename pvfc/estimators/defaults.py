"""Each estimator's defaults derived from the control period T and the sensor (issue 26).

One rule for every estimator: a **bandwidth**

    omega(T, Delta, sigma) = min(ALPHA / T, XI_PER_COUNT / Delta_eff)            [1/s]
    Delta_eff = sqrt(Delta^2 + 12 sigma^2)                                       [rad]

(:data:`ALPHA` = 0.3: omega T < 1, the estimator stays a filter and not a backward
difference; :data:`XI_PER_COUNT` = 0.25 rad/s: a reading error of one Delta_eff moves
the estimate by about omega Delta_eff <= 0.25 rad/s, inside tanh's linear range. Delta_eff is the
reading error's RMS times sqrt(12), equal to Delta for a noiseless encoder; an ideal sensor has
Delta_eff = 0 and omega = ALPHA / T.) Each estimator's parameters follow from omega:

==================  =========================================================================
estimator           derived parameters
==================  =========================================================================
filter              A = omega [1/s] (the automatic ``controller.A``, :func:`pvfc.auto.auto_gains`)
dirty_derivative    A = omega [1/s]
high_gain           epsilon = 1 / omega [s]
kalman              jerk_psd = var T (KALMAN_FACTOR omega)^6 [rad^2/s^5], var = Delta^2/12 +
                    sigma^2: the white-jerk filter's bandwidth (q / (var T))^(1/6) is
                    KALMAN_FACTOR x omega (it weighs the noise it is told about, so it affords a
                    wider band); ideal sensor: the class default
least_squares       window = max(LS_WINDOW / omega, 4 T) [s]
adaptive_window     max_window = max(1 / omega, 2 T) [s]
levant              L = LEVANT_FACTOR omega^2 Delta_eff [rad/s^2] (the super-twisting
                    differentiator's noise-limited accuracy ~ sqrt(L Delta_eff) is then about
                    omega Delta_eff, a linear filter's of bandwidth omega); ideal sensor: the
                    class default
difference          (no parameter)
==================  =========================================================================

A parameter the scenario sets is kept; only the missing ones are derived, and the runner
records them in ``summary["chosen"]["estimator"]`` (``source: "auto"``). The rule is checked by
``tests/test_estimator_defaults.py``; ``benchmarks/bench_estimator_study.py`` measures it on a
grid of T 0.125-4 ms, 2^11-2^18 counts, noise 0-2 counts and on held-back conditions outside it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: omega T in sampled mode (the automatic A T of the filter, :mod:`pvfc.auto`)
ALPHA = 0.3
#: an estimate's jump on one reading error, omega Delta_eff, is capped at this [rad/s]
XI_PER_COUNT = 0.25
#: the white-jerk Kalman filter's bandwidth as a multiple of omega
KALMAN_FACTOR = 2.5
#: least squares' window in units of 1 / omega
LS_WINDOW = 2.0
#: Levant's L in units of omega^2 Delta_eff
LEVANT_FACTOR = 1.0


def effective_resolution(resolution: Any = None, noise_std: Any = 0.0) -> float:
    """Delta_eff = sqrt(Delta^2 + 12 sigma^2) of the coarsest joint [rad] (0: ideal)."""
    d = 0.0 if resolution is None else float(np.max(np.atleast_1d(resolution)))
    s = float(np.max(np.atleast_1d(noise_std))) if noise_std is not None else 0.0
    return math.sqrt(d * d + 12.0 * s * s)


def bandwidth(period: float, resolution: Any = None, noise_std: Any = 0.0) -> float:
    """omega(T, Delta, sigma) of the module docstring [1/s].

    Args:
        period: control period T [s] (> 0).
        resolution: encoder resolution Delta [rad], scalar or per joint (the coarsest counts),
            or None (ideal).
        noise_std: measurement noise sigma [rad], scalar or per joint.
    """
    w = ALPHA / float(period)
    de = effective_resolution(resolution, noise_std)
    if de > 0:
        w = min(w, XI_PER_COUNT / de)
    return w


def derived_params(kind: str, period: float, resolution: Any = None,
                   noise_std: Any = 0.0) -> dict[str, Any]:
    """The parameters of estimator ``kind`` derived from T and the sensor (module docstring).

    Args:
        kind: estimator type (``pvfc estimators``).
        period: control period T [s].
        resolution: encoder resolution Delta [rad] (None: ideal).
        noise_std: noise sigma [rad].

    Returns:
        name -> value for the parameters the rule sets (empty for estimators without one).
    """
    w = bandwidth(period, resolution, noise_std)
    T = float(period)
    de = effective_resolution(resolution, noise_std)
    if kind in ("filter", "dirty_derivative"):
        return {"A": w}
    if kind == "high_gain":
        return {"epsilon": 1.0 / w}
    if kind == "least_squares":
        return {"window": max(LS_WINDOW / w, 4.0 * T)}
    if kind == "adaptive_window":
        return {"max_window": max(1.0 / w, 2.0 * T)}
    if kind == "kalman" and de > 0:
        var = de * de / 12.0
        return {"jerk_psd": var * T * (KALMAN_FACTOR * w) ** 6}
    if kind == "levant" and de > 0:
        return {"L": LEVANT_FACTOR * w * w * de}
    return {}


def rule_text() -> str:
    """The rule in one paragraph (``pvfc estimators`` prints it)."""
    return ("Defaults derived from the control period T and the sensor (pvfc.estimators."
            "defaults): bandwidth omega = min(0.3 / T, 0.25 rad/s / Delta_eff), Delta_eff = "
            "sqrt(Delta^2 + 12 sigma^2); filter and dirty derivative A = omega; high-gain "
            "epsilon = 1 / omega; Kalman jerk_psd = var T (2.5 omega)^6; least squares window = "
            "max(2 / omega, 4 T); adaptive window max_window = max(1 / omega, 2 T); Levant L = "
            "omega^2 Delta_eff. A parameter the scenario sets is kept.")


__all__ = ["ALPHA", "KALMAN_FACTOR", "LEVANT_FACTOR", "LS_WINDOW", "XI_PER_COUNT", "bandwidth",
           "derived_params", "effective_resolution", "rule_text"]

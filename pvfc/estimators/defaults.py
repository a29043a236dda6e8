"""Each estimator's defaults derived from the control period T and the sensor (issue 26).

One rule for every estimator: a **bandwidth** from T and the encoder's resolution Delta

    omega(T, Delta) = min(ALPHA / T, XI_PER_COUNT / Delta)                       [1/s]

(:data:`ALPHA` = 0.3: omega T < 1, the estimator stays a filter and not a backward difference;
:data:`XI_PER_COUNT` = 0.25 rad/s: one count moves the estimate by about omega Delta <= 0.25
rad/s, inside tanh's linear range; an ideal sensor has omega = ALPHA / T). The measurement noise
is not in the rule: with Delta_eff = sqrt(Delta^2 + 12 sigma^2) in place of Delta, the widened
study's first block (2^11 counts, 2 counts of noise: omega = 12 1/s) left every estimator above
29 mm of contour error. Each estimator's parameters follow from omega:

==================  =========================================================================
estimator           derived parameters
==================  =========================================================================
filter              A = omega [1/s] (the automatic ``controller.A``, :func:`pvfc.auto.auto_gains`)
dirty_derivative    A = omega [1/s]
kalman              jerk_psd = var T (KALMAN_FACTOR omega)^6 [rad^2/s^5], var = Delta^2/12:
                    the white-jerk filter's bandwidth (q / (var T))^(1/6) is
                    KALMAN_FACTOR x omega (it weighs the noise it is told about, so it affords a
                    wider band); ideal sensor: the class default
least_squares       window = max(LS_WINDOW / omega, 4 T) [s]
adaptive_window     max_window = min(max(1 / omega, 2 T), AW_MAX_SAMPLES T) [s] (its work per
                    update grows with the window's samples: 1 / omega of hundreds of samples
                    stalled the study)
high_gain, levant   their class defaults, the study's tuned values for the paper arm
                    (epsilon = 2 ms; L = 500 rad/s^2): the rule's epsilon = 1 / omega and
                    L = omega^2 Delta failed the paper example at 1 kHz / 4096 counts (contour
                    error above 1 mm, tests/test_estimators_new.py)
difference          (no parameter)
==================  =========================================================================

A parameter the scenario sets is kept; only the missing ones are derived, and the runner
records them in ``summary["chosen"]["estimator"]`` (``source: "auto"``). The rule is checked by
``tests/test_estimator_defaults.py``; ``benchmarks/bench_estimator_study.py`` measures it on a
grid of T 0.125-4 ms, 2^11-2^18 counts, noise 0-2 counts and on held-back conditions outside it.
"""

from __future__ import annotations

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
#: adaptive windowing's longest window, at most this many samples
AW_MAX_SAMPLES = 32


def effective_resolution(resolution: Any = None, noise_std: Any = 0.0) -> float:
    """The resolution the rule uses: Delta of the coarsest joint [rad] (0: ideal).

    ``noise_std`` is accepted and not used (the module docstring says why).
    """
    return 0.0 if resolution is None else float(np.max(np.atleast_1d(resolution)))


def bandwidth(period: float, resolution: Any = None, noise_std: Any = 0.0) -> float:
    """omega(T, Delta) of the module docstring [1/s].

    Args:
        period: control period T [s] (> 0).
        resolution: encoder resolution Delta [rad], scalar or per joint (the coarsest counts),
            or None (ideal).
        noise_std: measurement noise sigma [rad]: not used by the rule (module docstring).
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
    if kind == "least_squares":
        return {"window": max(LS_WINDOW / w, 4.0 * T)}
    if kind == "adaptive_window":
        return {"max_window": min(max(1.0 / w, 2.0 * T), AW_MAX_SAMPLES * T)}
    if kind == "kalman" and de > 0:
        var = de * de / 12.0
        return {"jerk_psd": var * T * (KALMAN_FACTOR * w) ** 6}
    return {}


def rule_text() -> str:
    """The rule in one paragraph (``pvfc estimators`` prints it)."""
    return ("Defaults derived from the control period T and the sensor (pvfc.estimators."
            "defaults): bandwidth omega = min(0.3 / T, 0.25 rad/s / Delta), Delta = 2 pi / "
            "counts (noise not counted); filter and dirty derivative A = omega; Kalman jerk_psd "
            "= var T (2.5 omega)^6, var = Delta^2 / 12; least squares window = max(2 / omega, "
            "4 T); adaptive window max_window = min(max(1 / omega, 2 T), 32 T); high-gain and "
            "Levant keep their tuned class defaults. A parameter the scenario sets is kept.")


__all__ = ["ALPHA", "AW_MAX_SAMPLES", "KALMAN_FACTOR", "LS_WINDOW",
           "XI_PER_COUNT", "bandwidth", "derived_params", "effective_resolution", "rule_text"]

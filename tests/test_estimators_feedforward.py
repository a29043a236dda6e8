"""The omega_d feedforward of the estimator family (``estimator.params.feedforward``).

With it an estimator differentiates r_k = q_k - sum_j T omega_d,j and returns vartheta =
omega_d + (its estimate of r_dot): each must then be exact on q = sum(T omega_d) + a signal of
its class, whatever omega_d does; positions only and vartheta(0) = 0 still hold.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pvfc import estimators
from pvfc.estimators import (
    AdaptiveWindow,
    HighGainObserver,
    KalmanEstimator,
    LeastSquaresEndpoint,
    LevantDifferentiator,
)
from pvfc.exceptions import ConfigError

FF = ("kalman", "levant", "least_squares", "high_gain", "adaptive_window")
T = 1e-3


def omega_d(t: np.ndarray) -> np.ndarray:
    """A commanded velocity that changes fast next to the residual (K, 2) [rad/s]."""
    return np.stack([2.0 * np.sin(9.0 * t) + 1.3 * np.cos(23.0 * t), -1.5 + 3.0 * np.sin(14 * t)],
                    axis=1)


def feed(est, q: np.ndarray, wd: np.ndarray) -> np.ndarray:
    """Reset at (q_0, omega_d,0), then one update per later sample; vartheta (K - 1, n)."""
    est.reset(q[0], wd[0])
    return np.array([wd[k] - est.update(q[k], wd[k], T) for k in range(1, len(q))])


def residual_signal(coef: np.ndarray, steps: int = 800) -> tuple[np.ndarray, ...]:
    """q_k = S_k + p(t_k) with S_k = sum_{j<=k} T omega_d,j (S_0 = 0) and p the polynomial of
    coefficients ``coef`` (degree, 2) low order first; returns t, q, omega_d and the exact
    vartheta_k = omega_d,k + p'(t_k) (the estimator's target: the residual's derivative)."""
    t = np.arange(steps) * T
    wd = omega_d(t)
    S = np.cumsum(wd, axis=0) * T
    S -= S[0]
    p = sum(c[None, :] * t[:, None] ** i for i, c in enumerate(coef))
    dp = sum(i * c[None, :] * t[:, None] ** (i - 1) for i, c in enumerate(coef) if i)
    return t, S + p, wd, wd + dp


def _with_ff(est):
    est.set_feedforward(True)
    return est


CASES = {
    # estimator, the polynomial class it is exact on (coefficients per joint), settle time [s]
    "least_squares_1": (lambda: LeastSquaresEndpoint(2, window=0.01, order=1),
                        [[0.3, -0.2], [0.7, -1.1]], 0.011),
    "least_squares_2": (lambda: LeastSquaresEndpoint(2, window=0.01, order=2),
                        [[0.3, -0.2], [0.7, -1.1], [2.0, -3.0]], 0.011),
    "adaptive_window": (lambda: AdaptiveWindow(2, max_window=0.005, band=1e-6),
                        [[0.3, -0.2], [0.7, -1.1]], 0.006),
    # L below |omega_d'| (up to 48 rad/s^2): off, q leaves the sliding set; on, r'' = 0 <= L
    "levant": (lambda: LevantDifferentiator(2, L=20.0), [[0.3, -0.2], [0.7, -1.1]], 0.3),
    "high_gain": (lambda: HighGainObserver(2, epsilon=0.003), [[0.3, -0.2], [0.7, -1.1]], 0.3),
    "kalman": (lambda: KalmanEstimator(2, jerk_psd=1e5, measurement_std=1e-4),
               [[0.3, -0.2], [0.7, -1.1], [2.0, -3.0]], 0.4),
}


@pytest.mark.parametrize("case", list(CASES))
def test_feedforward_is_exact_on_the_integral_of_omega_d_plus_a_polynomial_of_its_class(case):
    """Least squares: exact as soon as the window is full (polynomial of its order); adaptive
    window: exact on a line; Levant: on a line r (r'' = 0 <= L) the discrete sliding set is
    reached and z1 is then the (exact) backward difference; high-gain observer: the error
    obeys e_k = (I - T A_e)^-1 e_{k-1} (no forcing on a line), decaying like (1 + T/eps)^-k;
    Kalman (white jerk, type 3): the steady-state filter's error on a parabola decays to 0.
    Without the feedforward each errs by far more (omega_d's variation is not in its class)."""
    make, coef, settle = CASES[case]
    t, q, wd, exact = residual_signal(np.array(coef, dtype=float))
    k0 = int(round(settle / T))
    on = feed(_with_ff(make()), q, wd)
    err_on = np.max(np.abs(on[k0:] - exact[k0 + 1:]))
    # the decaying transients leave < 1e-7 rad/s at the settle time chosen per estimator;
    # least squares / adaptive window / Levant are exact up to rounding (~1e-12 rad/s
    # accumulated over the window's T^-1 weights)
    assert err_on < 1e-7, (case, err_on)
    off = feed(make(), q, wd)
    err_off = np.max(np.abs(off[k0:] - exact[k0 + 1:]))
    assert err_off > 1e3 * max(err_on, 1e-9), (case, err_off)


def test_high_gain_continuous_form_with_feedforward_converges_to_the_exact_velocity():
    """Continuous form on q(t) = int omega_d + c t: x2 -> c exponentially (rate 1/eps), so
    xi = -x2 -> -(qdot - omega_d)."""
    eps, c = 0.005, np.array([0.4, -0.9])
    est = _with_ff(HighGainObserver(2, epsilon=eps))

    def W(t: float) -> np.ndarray:  # int_0^t omega_d
        return np.array([2.0 * (1 - math.cos(9 * t)) / 9 + 1.3 * math.sin(23 * t) / 23,
                         -1.5 * t + 3.0 * (1 - math.cos(14 * t)) / 14])

    s0 = est.initial_state(np.zeros(2), omega_d(np.zeros(1))[0])
    sol = solve_ivp(lambda t, s: est.derivative(s, W(t) + c * t, omega_d(np.array([t]))[0],
                                                np.zeros(2)),
                    (0, 0.2), s0, rtol=1e-11, atol=1e-13, method="DOP853")
    t_end = sol.t[-1]
    wd = omega_d(np.array([t_end]))[0]
    xi = est.xi(sol.y[:, -1], W(t_end) + c * t_end, wd, np.full(2, np.nan))
    # 40 time constants: the initial error |c| + |omega_d(0)| < 3 rad/s times ~ 40 e^-40
    np.testing.assert_allclose(xi, -c, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s0[2:], -omega_d(np.zeros(1))[0])  # vartheta(0) = 0


@pytest.mark.parametrize("kind", FF)
def test_feedforward_reads_no_velocity_and_starts_at_zero(kind):
    """Same output with qdot = None, NaN or garbage; vartheta(0) = 0 with omega_d,0 != 0."""
    rng = np.random.default_rng(4)
    n = 3
    q = np.cumsum(1e-3 * rng.standard_normal((50, n)), axis=0)
    wd = np.array([0.3, -0.2, 0.1])
    outs = []
    for qdot in (None, np.full(n, np.nan), 1e6 * rng.standard_normal(n)):
        est = estimators.make({"type": kind, "feedforward": True}, n)
        assert est.feedforward and not est.needs_velocity
        est.reset(q[0], wd)
        np.testing.assert_allclose(est.update(q[0], wd, 0.0, qdot), wd, atol=1e-12)
        outs.append([est.update(qk, wd, T, qdot) for qk in q[1:]])
    np.testing.assert_array_equal(outs[0], outs[1])
    np.testing.assert_array_equal(outs[0], outs[2])


@pytest.mark.parametrize("kind", FF)
def test_feedforward_at_rest_stays_at_rest(kind):
    """A resting arm (constant q) under a constant omega_d != 0: the start is consistent (the
    estimator of r begins on r's ramp of slope -omega_d), so vartheta stays 0 exactly."""
    n = 2
    wd = np.array([0.8, -1.7])
    q = np.tile([0.3, -0.4], (200, 1))
    est = estimators.make({"type": kind, "feedforward": True}, n)
    theta = feed(est, q, np.tile(wd, (200, 1)))
    np.testing.assert_allclose(theta, 0.0, atol=1e-9)


@pytest.mark.parametrize("kind", FF)
def test_feedforward_on_a_continuous_joint_takes_the_increments_on_the_circle(kind):
    t = np.arange(1200) * T
    q = np.stack([-3.0 + 9.0 * t + 0.3 * np.sin(7 * t), 0.2 * np.cos(3 * t)], axis=1)
    wrapped = q.copy()
    wrapped[:, 0] = (q[:, 0] + math.pi) % (2 * math.pi) - math.pi
    wd = np.tile([8.5, 0.1], (len(t), 1))
    spec = {"type": kind, "feedforward": True}
    ref = feed(estimators.make(spec, 2), q, wd)
    got = feed(estimators.make(spec, 2, continuous_joints=np.array([True, False])), wrapped, wd)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-7)


def test_feedforward_is_validated_and_listed():
    from pvfc.cli import main
    from pvfc.config import load_scenario

    with pytest.raises(ConfigError, match=r"feedforward: must be true or false"):
        load_scenario(None, ["estimator.type=levant", "estimator.params={feedforward: 1}"])
    with pytest.raises(ConfigError, match=r"feedforward.*not a parameter of estimator "
                                          r"'difference'"):
        load_scenario(None, ["estimator.type=difference", "estimator.params={feedforward: true}"])
    s = load_scenario(None, ["estimator.type=high_gain", "estimator.params={feedforward: true}"])
    assert s.estimator.params == {"feedforward": True}
    info = estimators.describe()
    for kind in FF:
        assert info[kind]["params"]["feedforward"]["unit"] == ""
    assert "feedforward" not in info["filter"]["params"]
    assert main(["estimators"]) == 0


def test_feedforward_runs_in_the_closed_loop_and_can_be_turned_off():
    from pvfc.config import load_scenario
    from pvfc.runner import build

    for ff in (True, False):
        s = build(load_scenario(None, ["estimator.type=high_gain", "simulation.mode=sampled",
                                       f"estimator.params={{feedforward: {str(ff).lower()}}}"]))
        assert s.controller.estimator.feedforward is ff

"""Issue 29: the Kalman and adaptive-window estimators against oracles written here from scratch.

Each test's expected value comes from a computation that shares no code with the estimator:
the white-jerk discretisation from the Van Loan matrix exponential (scipy's ``expm``), a
textbook Kalman filter written below, and signals whose windowed slopes are known in closed
form (lines, parabolas, a band exactly at a deviation).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from pvfc.estimators import AdaptiveWindow, KalmanEstimator
from pvfc.estimators.kalman import white_jerk_model


def run(est, q: np.ndarray, T: float) -> np.ndarray:
    """Feed the readings q (K, n) at period T; return the estimates vartheta (K - 1, n)."""
    n = q.shape[1]
    wd = np.zeros(n)
    est.reset(q[0], wd)
    return np.array([wd - est.update(qk, wd, T) for qk in q[1:]])


# ----------------------------------------------------------------------------- Kalman
def van_loan(T: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """F = e^{A T} and Q = int_0^T e^{A s} B q B^T e^{A^T s} ds of x' = A x + B w (white jerk).

    Van Loan (1978): with C = [[-A, B q B^T], [0, A^T]] T, expm(C) = [[., G12], [0, G22]],
    F = G22^T and Q = F G12.
    """
    A = np.diag([1.0, 1.0], k=1)  # p' = v, v' = a, a' = w
    B = np.array([[0.0], [0.0], [1.0]])
    C = np.zeros((6, 6))
    C[:3, :3] = -A
    C[:3, 3:] = q * (B @ B.T)
    C[3:, 3:] = A.T
    G = expm(C * T)
    F = G[3:, 3:].T
    return F, F @ G[:3, 3:]


@pytest.mark.parametrize("T", [1e-3, 4e-3, 0.05])
def test_white_jerk_model_is_the_van_loan_discretisation(T):
    """F and Q equal the matrix exponential's (rounding only: rtol 1e-9 on entries spanning
    T^5 .. T, each compared to its own size)."""
    q = 3.0e5
    F_ref, Q_ref = van_loan(T, q)
    F, Q = white_jerk_model(T, q)
    np.testing.assert_allclose(F, F_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(Q, Q_ref, rtol=1e-9, atol=0.0)


def textbook_kf(z: np.ndarray, T: float, q: float, R: float, P0: np.ndarray, x0: np.ndarray
                ) -> tuple[np.ndarray, list[np.ndarray]]:
    """The time-varying Kalman filter, textbook form (predict, gain, update), on one joint.

    Returns the a-posteriori velocity estimates (K,) and covariances.
    """
    F, Q = van_loan(T, q)
    H = np.array([[1.0, 0.0, 0.0]])
    x, P = x0.astype(float).copy(), P0.astype(float).copy()
    vs, Ps = [], []
    for zk in z:
        x = F @ x
        P = F @ P @ F.T + Q
        S = float((H @ P @ H.T)[0, 0]) + R
        K = (P @ H.T / S).ravel()
        x = x + K * (zk - x[0])
        P = (np.eye(3) - np.outer(K, H)) @ P @ (np.eye(3) - np.outer(K, H)).T \
            + R * np.outer(K, K)  # Joseph form: a different algebra than P - K H P
        vs.append(x[1])
        Ps.append(P.copy())
    return np.array(vs), Ps


def test_time_varying_kalman_transient_matches_a_textbook_filter():
    """The first 40 samples of the time-varying filter (P_0 = diag(R, 1, 1e4), the docstring's
    start) on a noisy accelerating motion: estimates and covariances equal a textbook filter's
    (rtol 1e-7: the two differ only by rounding; the transient's gains change by orders of
    magnitude in these samples, so a different P_0 or Q moves them far more)."""
    T, R = 1e-3, (2e-4) ** 2
    qs = np.array([1e4, 1e6])
    rng = np.random.default_rng(3)
    t = np.arange(41) * T
    truth = 0.1 + 0.4 * t + 6.0 * t * t
    z = truth[:, None] + math.sqrt(R) * rng.standard_normal((41, 2))
    est = KalmanEstimator(2, jerk_psd=qs, measurement_std=math.sqrt(R), steady_state=False)
    est.reset(z[0], np.zeros(2))
    got_v, got_P = [], []
    for zk in z[1:]:
        got_v.append(-est.update(zk, np.zeros(2), T))
        got_P.append(est.covariance)
    got_v, got_P = np.array(got_v), np.array(got_P)
    P0 = np.diag([R, 1.0, 1.0e4])
    for j, q in enumerate(qs):
        ref_v, ref_P = textbook_kf(z[1:, j], T, q, R, P0, np.array([z[0, j], 0.0, 0.0]))
        np.testing.assert_allclose(got_v[:, j], ref_v, rtol=1e-7, atol=1e-9)
        for k in (0, 1, 4, 39):
            scale = np.sqrt(np.outer(np.diag(ref_P[k]), np.diag(ref_P[k])))
            np.testing.assert_array_less(np.abs(got_P[k, j] - ref_P[k]), 1e-7 * scale + 1e-30)


def test_time_varying_kalman_covariance_after_k_steps_is_the_riccati_recursion():
    """P_k from the Riccati recursion written here (information form:
    P^-1 = P_prior^-1 + H^T H / R, a third algebra) at k = 1, 3, 10."""
    T, R, q = 2e-3, 1e-8, 1e5
    est = KalmanEstimator(1, jerk_psd=q, measurement_std=math.sqrt(R), steady_state=False)
    est.reset(np.zeros(1), np.zeros(1))
    F, Q = van_loan(T, q)
    P = np.diag([R, 1.0, 1.0e4])
    H = np.array([[1.0, 0.0, 0.0]])
    for k in range(1, 11):
        est.update(np.zeros(1), np.zeros(1), T)
        P = np.linalg.inv(np.linalg.inv(F @ P @ F.T + Q) + H.T @ H / R)
        if k in (1, 3, 10):
            got = est.covariance[0]
            scale = np.sqrt(np.outer(np.diag(P), np.diag(P)))
            np.testing.assert_array_less(np.abs(got - P), 1e-6 * scale, err_msg=f"k = {k}")


# ----------------------------------------------------------------------------- adaptive window
def foaw_reference(h: np.ndarray, T: float, M: int, d: float, fit: str) -> tuple[float, int, float]:
    """The first-order adaptive window written from the paper's definition, one joint.

    h[j] = q_{k-j} (newest first, j = 0..M). Grows m = 1, 2, ... while the window's line stays
    within d of its readings (end fit: the chord through q_k and q_{k-m}, tested at 0 < j < m;
    best fit: ``np.polyfit``'s least-squares line, tested at 0 <= j <= m). Returns (slope of the
    last window that passed [rad/s], its m, the smallest |deviation - d| met in the decisions:
    how close a decision came to a tie).
    """
    slope, chosen, margin = math.nan, 0, math.inf
    for m in range(1, M + 1):
        tj = -np.arange(m + 1) * T
        if fit == "end":
            b = (h[0] - h[m]) / (m * T)
            dev = np.abs(h[1:m] - (h[0] + b * tj[1:m]))
        else:
            b, a = np.polyfit(tj, h[: m + 1], 1)
            dev = np.abs(h[: m + 1] - (a + b * tj))
        if dev.size:
            margin = min(margin, float(np.min(np.abs(dev - d))))
        if np.any(dev > d):
            break
        slope, chosen = b, m
    return slope, chosen, margin


@pytest.mark.parametrize("fit", ["end", "best"])
def test_adaptive_window_slope_of_a_ramp_has_its_sign(fit):
    """q = q0 - 1.7 t (then + 2.3 t on a second joint): every window passes, the slope is exact."""
    T = 1e-3
    t = np.arange(60) * T
    q = np.stack([0.4 - 1.7 * t, -0.2 + 2.3 * t], axis=1)
    est = AdaptiveWindow(2, max_window=0.01, band=1e-9, fit=fit)
    theta = run(est, q, T)
    np.testing.assert_allclose(theta[20:], np.broadcast_to([-1.7, 2.3], (39, 2)), rtol=1e-9)
    assert np.all(est.window_samples() == 10)


def test_end_fit_window_on_a_parabola_is_the_closed_form():
    """q = c t^2: the chord over m samples misses the reading j by c T^2 j (m - j), at most
    c T^2 floor(m^2 / 4), so the longest window within d is the largest m with
    c T^2 floor(m^2/4) <= d, and the slope is the chord's, 2 c (t_k - m T / 2). d is put halfway
    between two windows' deviations (no tie)."""
    T, c, M = 1e-3, 40.0, 30
    dev = [c * T * T * (m * m // 4) for m in range(M + 2)]
    for m_star in (3, 6, 11):
        d = 0.5 * (dev[m_star] + dev[m_star + 1])
        t = np.arange(200) * T
        est = AdaptiveWindow(1, max_window=M * T, band=d, fit="end")
        theta = run(est, (c * t * t)[:, None], T)
        assert est.window_samples()[0] == m_star
        np.testing.assert_allclose(theta[-1, 0], 2 * c * (t[-1] - 0.5 * m_star * T), rtol=1e-9)


def test_best_fit_window_on_a_parabola_is_the_closed_form():
    """q = c t^2: the least-squares line of c T^2 j^2 over j = 0..m leaves the residuals
    c T^2 [(j - m/2)^2 - m (m + 2) / 12], largest at the two ends, c T^2 m (m - 1) / 6, once
    m >= 5; so the longest window within d is the largest such m (d halfway between two), and
    its slope is the parabola's derivative at the window's middle, 2 c (t_k - m T / 2)."""
    T, c, M = 1e-3, 40.0, 40

    def worst(m: int) -> float:
        j = np.arange(m + 1)
        return float(np.max(np.abs((j - m / 2) ** 2 - m * (m + 2) / 12)))

    for m in range(5, M + 1):
        assert worst(m) == pytest.approx(m * (m - 1) / 6, rel=1e-12)
    for m_star in (6, 12, 25):
        d = c * T * T * 0.5 * (worst(m_star) + worst(m_star + 1))
        t = np.arange(200) * T
        est = AdaptiveWindow(1, max_window=M * T, band=d, fit="best")
        theta = run(est, (c * t * t)[:, None], T)
        assert est.window_samples()[0] == m_star
        np.testing.assert_allclose(theta[-1, 0], 2 * c * (t[-1] - 0.5 * m_star * T), rtol=1e-7)


@pytest.mark.parametrize("fit", ["end", "best"])
def test_adaptive_window_matches_the_paper_definition_on_smooth_noisy_motion(fit):
    """Every estimate equals :func:`foaw_reference`'s (an implementation from the definition,
    np.polyfit for the best fit), on a decelerating motion with noise whose windows range over
    1..M. Samples whose window decision came within 1e-9 d of a tie are skipped (rounding could
    go either way there; at most 2 % of them)."""
    T, M, d = 1e-3, 16, 2e-5
    rng = np.random.default_rng(7)
    k = np.arange(400)
    t = k * T
    q = np.where(t < 0.03, 0.0, 0.3 * (1 - np.exp(-(t - 0.03) / 0.05)))  # corner, then decay
    q = q + 5e-6 * rng.standard_normal(q.size)
    q[:M + 1] = q[0]  # the estimator's history before t = 0 is q_0 throughout
    est = AdaptiveWindow(1, max_window=M * T, band=d, fit=fit)
    est.reset(q[:1], np.zeros(1))
    skipped, windows = 0, set()
    for i in range(1, q.size):
        got = -est.update(q[i:i + 1], np.zeros(1), T)[0]
        if i < M:
            continue
        h = q[i - M:i + 1][::-1]
        ref, m, margin = foaw_reference(h, T, M, d, fit)
        if margin < 1e-9 * d:
            skipped += 1
            continue
        windows.add(m)
        assert est.window_samples()[0] == m, (i, m)
        assert got == pytest.approx(ref, rel=1e-9, abs=1e-9), i
    assert skipped <= 0.02 * q.size
    assert min(windows) <= 3 and max(windows) == M  # short and full windows both exercised

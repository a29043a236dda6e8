"""The issue-13 estimators: each one's defining property on signals with a known derivative,
continuous joints, positions only, parameters, and the closed loop with the tuned parameters."""

from __future__ import annotations

import json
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
from pvfc.estimators.kalman import steady_state
from pvfc.estimators.least_squares import endpoint_weights
from pvfc.estimators.levant import convergence_time
from pvfc.exceptions import ConfigError

NEW = ("kalman", "levant", "least_squares", "high_gain", "adaptive_window")
#: every estimator that differences positions, and the filter (all but the tachometer)
POSITION_ONLY = ("filter", "difference", "dirty_derivative", *NEW)


def run(est, q: np.ndarray, T: float, wd: np.ndarray | None = None) -> np.ndarray:
    """Feed the readings q (K, n) at period T; return the estimates vartheta (K - 1, n)."""
    n = q.shape[1]
    wd = np.zeros(n) if wd is None else wd
    est.reset(q[0], wd)
    return np.array([wd - est.update(qk, wd, T) for qk in q[1:]])


# ----------------------------------------------------------------------------- least squares
@pytest.mark.parametrize("order", [1, 2])
def test_least_squares_is_exact_on_polynomials_of_its_order(order):
    T = 1e-3
    est = LeastSquaresEndpoint(2, window=0.006, order=order)
    N = est.samples(T)
    t = np.arange(60) * T
    c = np.array([[0.3, -1.2], [0.7, 2.5], [4.0, -3.0]])  # q = c0 + c1 t + c2 t^2 per joint
    q = c[0] + np.outer(t, c[1]) + (np.outer(t**2, c[2]) if order == 2 else 0.0)
    qd = c[1] + 2.0 * np.outer(t, c[2]) * (order == 2)
    theta = run(est, q, T)
    # once the window holds only samples of the polynomial (k >= N - 1) the slope is exact:
    # the weights reproduce every polynomial of degree <= order (rounding ~1e-12 rad/s)
    np.testing.assert_allclose(theta[N - 1:], qd[N:], rtol=0, atol=1e-9)
    w = endpoint_weights(N, order, T)
    assert abs(w.sum()) < 1e-9 and abs(w @ (-np.arange(N) * T) - 1.0) < 1e-9


def test_least_squares_line_is_not_exact_on_a_parabola():
    """The exactness above is the order's, not a property of any signal (the test can fail)."""
    T, a = 1e-3, 4.0
    est = LeastSquaresEndpoint(1, window=0.006, order=1)
    t = np.arange(40) * T
    theta = run(est, (0.5 * a * t**2)[:, None], T)
    # a line fitted to a parabola lags by half the window: error a (N - 1) T / 2
    err = a * t[1:, None] - theta
    np.testing.assert_allclose(err[-1], a * 0.006 / 2, rtol=1e-6)


# ----------------------------------------------------------------------------- Levant
def _levant_max_error(T: float, L: float = 40.0) -> tuple[float, float]:
    """Max |z1 - f'| after the convergence time on f = a sin(w t) + 0.3 t, |f''| <= a w^2 = L."""
    a, w = 0.4, 10.0
    assert abs(a * w * w - L) < 1e-12
    t = np.arange(int(round(3.0 / T)) + 1) * T
    f = a * np.sin(w * t) + 0.3 * t
    fd = a * w * np.cos(w * t) + 0.3
    est = LevantDifferentiator(1, L=L)
    theta = run(est, f[:, None], T)[:, 0]
    tc = convergence_time(fd[0], L, est.lambda0, T)
    after = t[1:] >= tc
    assert after.sum() > 100
    return float(np.max(np.abs(theta[after] - fd[1:][after]))), tc


def test_levant_reaches_its_band_after_the_convergence_time_and_the_band_shrinks_with_T():
    L = 40.0
    errs = []
    for T in (1e-3, 5e-4, 2.5e-4):
        err, _ = _levant_max_error(T, L)
        # on the discrete sliding set z1 is the backward difference: |error| <= L T / 2
        assert err <= 0.5 * L * T * (1 + 1e-6), (T, err)
        errs.append(err)
    # halving T halves the band (the backward difference's error is ~ |f''| T / 2)
    assert errs[1] < 0.6 * errs[0] and errs[2] < 0.6 * errs[1]


def test_levant_slew_rate_is_limited_to_lambda0_L_under_noise():
    """The robustness: however noisy the reading, z1 moves at most lambda0 L T per sample."""
    rng = np.random.default_rng(3)
    T, L = 1e-3, 50.0
    q = 1e-3 * rng.standard_normal((400, 3))
    theta = run(LevantDifferentiator(3, L=L), q, T)
    assert np.max(np.abs(np.diff(theta, axis=0))) <= 1.1 * L * T * (1 + 1e-9)


# ----------------------------------------------------------------------------- Kalman
def test_kalman_steady_state_error_variance_matches_the_riccati_solution():
    """White-jerk motion, white measurement noise of the modelled variance: the velocity
    estimate's error variance is the DARE's a-posteriori P[1, 1]. The motion is generated from
    the exact discretisation by Van Loan's matrix exponential (scipy's expm), not from
    white_jerk_model (issue 29: a truth made by the code under test could not catch its Q)."""
    from scipy.linalg import expm

    rng = np.random.default_rng(12)
    n, T, q_psd = 300, 1e-3, 1e4  # n independent joints = replicas of the same filter
    R = (2 * math.pi / 4096) ** 2 / 12
    est = KalmanEstimator(n, jerk_psd=q_psd, measurement_std=math.sqrt(R))
    C = np.zeros((6, 6))
    C[:3, :3] = -np.diag([1.0, 1.0], k=1)
    C[2, 5] = q_psd  # B q B^T, B = e_3
    C[3:, 3:] = np.diag([1.0, 1.0], k=1).T
    G = expm(C * T)
    F = G[3:, 3:].T
    Q = F @ G[:3, 3:]
    S = np.diag([1.0, T, T * T])
    Lq = S @ np.linalg.cholesky(np.linalg.solve(S, np.linalg.solve(S, Q).T).T)
    x = np.zeros((n, 3))
    est.reset(np.zeros(n), np.zeros(n))
    burn, steps = 400, 3000
    errs = np.empty((steps, n, 2))
    for k in range(burn + steps):
        x = x @ F.T + rng.standard_normal((n, 3)) @ Lq.T
        z = x[:, 0] + math.sqrt(R) * rng.standard_normal(n)
        v_hat = -est.update(z, np.zeros(n), T)
        if k >= burn:
            errs[k - burn, :, 0] = x[:, 1] - v_hat
            errs[k - burn, :, 1] = x[:, 0] - est._p
    P = steady_state(T, q_psd, R)[2]
    for i, idx in ((0, 1), (1, 0)):
        per_joint = np.mean(errs[:, :, i] ** 2, axis=0)  # time averages, independent joints
        mean, se = per_joint.mean(), per_joint.std(ddof=1) / math.sqrt(n)
        # 4 standard errors of the sampling distribution of the variance estimate
        assert abs(mean - P[idx, idx]) <= 4 * se, (idx, mean, P[idx, idx], se)
        assert se < 0.05 * P[idx, idx]  # the check is sharp enough to mean something


def test_kalman_time_varying_covariance_converges_to_the_steady_state():
    est = KalmanEstimator(2, jerk_psd=[1e3, 1e5], measurement_std=1e-4, steady_state=False)
    T = 5e-4
    run(est, np.zeros((3000, 2)), T)
    np.testing.assert_allclose(est.covariance, est.steady_state_covariance(T), rtol=1e-6)


# ----------------------------------------------------------------------------- high-gain
def test_high_gain_discrete_error_dynamics_on_a_ramp():
    """On q = q0 + v t the backward-Euler observer's error obeys e_k = (I - T A_e)^-k e_0."""
    T, v = 1e-3, np.array([0.8, -1.5])
    est = HighGainObserver(2, epsilon=[0.004, 0.01])
    t = np.arange(300) * T
    q = np.array([0.2, -0.1]) + np.outer(t, v)
    theta = run(est, q, T)
    A = est.error_matrix()
    e = np.stack([np.zeros(2), v], axis=1)  # e_0 = (q0 - x1, v - x2) = (0, v)
    M = np.linalg.inv(np.eye(2) - T * A)
    for k in range(1, 300):
        e = np.einsum("jab,jb->ja", M, e)
        np.testing.assert_allclose(v - theta[k - 1], e[:, 1], rtol=1e-9, atol=1e-12)


def test_high_gain_continuous_form_steady_state_error_under_constant_acceleration():
    """e' = A_e e + (0, a) settles at e = (eps^2 a / alpha2, eps alpha1 a / alpha2)."""
    eps, a = 0.01, 3.0
    est = HighGainObserver(1, epsilon=eps, alpha1=3.0, alpha2=2.0)
    s0 = est.initial_state(np.zeros(1), np.zeros(1))
    sol = solve_ivp(lambda t, s: est.derivative(s, np.array([0.5 * a * t * t]), np.zeros(1),
                                                np.zeros(1)),
                    (0, 0.5), s0, rtol=1e-11, atol=1e-13, method="DOP853")
    t = sol.t[-1]
    e1 = 0.5 * a * t * t - sol.y[0, -1]
    e2 = a * t - sol.y[1, -1]
    np.testing.assert_allclose([e1, e2], [eps**2 * a / 2.0, eps * 3.0 * a / 2.0], rtol=1e-6)


# ----------------------------------------------------------------------------- adaptive window
def test_adaptive_window_grows_on_a_line_and_shrinks_on_a_corner():
    T, res = 1e-3, 2 * math.pi / 4096
    est = AdaptiveWindow(1, max_window=0.03, band=res / 2)
    t = np.arange(200) * T
    slope = 0.05  # [rad/s]: ~ one count every 31 samples
    q = np.round(slope * t / res) * res
    theta = run(est, q[:, None], T)
    # on a quantized line the longest window holds: the estimate is within one count/window
    assert est.window_samples()[0] == est.samples(T)
    assert abs(theta[-1, 0] - slope) <= res / (est.samples(T) * T) + 1e-12
    # exact on an unquantized line (every window passes, the end-fit slope is exact)
    est2 = AdaptiveWindow(1, max_window=0.01, band=1e-9)
    np.testing.assert_allclose(run(est2, (0.3 + 2.0 * t)[:, None], T)[20:, 0], 2.0, rtol=1e-9)
    # a corner (slope 0 -> 3 rad/s): the window shrinks so the band holds; estimate = new slope
    qc = np.where(t < 0.1, 0.0, 3.0 * (t - 0.1))
    theta_c = run(AdaptiveWindow(1, max_window=0.03, band=1e-6), qc[:, None], T)
    k = int(round(0.1 / T)) + 3
    np.testing.assert_allclose(theta_c[k - 1, 0], 3.0, rtol=1e-6)


# ----------------------------------------------------------------------------- common contracts
def _make(kind: str, n: int):
    return estimators.make({"type": kind}, n)


@pytest.mark.parametrize("kind", POSITION_ONLY + ("filter_euler",))
def test_continuous_joint_increments_are_taken_on_the_circle(kind):
    """Wrapped readings on a continuous joint give the estimates of the unwrapped ones."""
    T = 1e-3
    t = np.arange(1200) * T
    q = np.stack([-3.0 + 9.0 * t + 0.3 * np.sin(7 * t), 0.2 * np.cos(3 * t)], axis=1)  # wraps
    wrapped = q.copy()
    wrapped[:, 0] = (q[:, 0] + math.pi) % (2 * math.pi) - math.pi
    assert np.sum(np.abs(np.diff(wrapped[:, 0])) > math.pi) >= 1
    spec = {"type": "filter", "discretization": "euler", "A": 500.0} if kind == "filter_euler" \
        else {"type": kind}
    wd = np.array([9.0, 0.0])
    ref = run(estimators.make(spec, 2), q, T, wd)
    est = estimators.make(spec, 2, continuous_joints=np.array([True, False]))
    got = run(est, wrapped, T, wd)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-7)
    naive = run(estimators.make(spec, 2), wrapped, T, wd)  # without the mask: a 2 pi jump
    assert np.max(np.abs(naive - ref)) > 1.0


@pytest.mark.parametrize("kind", POSITION_ONLY)
def test_position_only_estimators_never_read_a_velocity(kind):
    """Same output with qdot = None, NaN or garbage; vartheta(0) = 0 (CONTRACTS.md)."""
    rng = np.random.default_rng(1)
    T, n = 1e-3, 3
    q = np.cumsum(1e-3 * rng.standard_normal((50, n)), axis=0)
    wd = np.array([0.3, -0.2, 0.1])
    outs = []
    for qdot in (None, np.full(n, np.nan), 1e6 * rng.standard_normal(n)):
        est = _make(kind, n)
        assert not est.needs_velocity
        est.reset(q[0], wd)
        first = est.update(q[0], wd, 0.0, qdot)
        np.testing.assert_allclose(first, wd, atol=1e-12)  # vartheta(0) = 0
        outs.append([est.update(qk, wd, T, qdot) for qk in q[1:]])
    np.testing.assert_array_equal(outs[0], outs[1])
    np.testing.assert_array_equal(outs[0], outs[2])


def test_updates_do_not_allocate_their_state():
    """The discrete state lives in preallocated buffers: same objects after many updates."""
    T = 1e-3
    for kind in NEW:
        est = _make(kind, 2)
        est.reset(np.zeros(2), np.zeros(2))
        est.update(np.full(2, 1e-3), np.zeros(2), T)
        before = {k: id(v) for k, v in vars(est).items() if isinstance(v, np.ndarray)}
        for k in range(20):
            est.update(np.full(2, 1e-3 * k), np.zeros(2), T)
        after = {k: id(v) for k, v in vars(est).items() if isinstance(v, np.ndarray)}
        assert before == after, kind


# ----------------------------------------------------------------------------- parameters
def test_params_are_validated_per_type_with_the_valid_keys():
    from pvfc.config import load_scenario

    with pytest.raises(ConfigError, match=r"windw.*did you mean 'window'.*valid: window, order"):
        load_scenario(None, ["estimator.type=least_squares", "estimator.params={windw: 0.01}"])
    with pytest.raises(ConfigError, match=r"L: must be a finite number > 0 \[rad/s\^2\]"):
        load_scenario(None, ["estimator.type=levant", "estimator.params={L: -1}"])
    with pytest.raises(ConfigError, match=r"order: must be one of 1, 2"):
        load_scenario(None, ["estimator.type=least_squares", "estimator.params={order: 3}"])
    with pytest.raises(ConfigError, match=r"not a parameter of estimator 'difference'"):
        load_scenario(None, ["estimator.type=difference", "estimator.params={A: 10}"])
    scn = load_scenario(None, ["estimator.type=kalman", "estimator.params={jerk_psd: 1e5}"])
    assert scn.estimator.params == {"jerk_psd": 1e5}


def test_params_carry_across_the_sample_period():
    """A window in seconds is the same time span at any T; A and L keep their units."""
    est = LeastSquaresEndpoint(1, window=0.004)
    assert est.samples(1e-3) == 5 and est.samples(2.5e-4) == 17
    aw = AdaptiveWindow(1, max_window=0.02)
    assert aw.samples(1e-3) == 20 and aw.samples(5e-4) == 40


def test_controller_A_keeps_working_and_params_A_wins():
    from pvfc.config import load_scenario
    from pvfc.runner import build

    s = build(load_scenario(None, ["controller.A=300", "simulation.mode=sampled"]))
    np.testing.assert_allclose(s.controller.estimator.A, 300.0)
    s = build(load_scenario(None, ["controller.A=300", "estimator.params={A: 700}",
                                   "simulation.mode=sampled"]))
    np.testing.assert_allclose(s.controller.estimator.A, 700.0)
    s = build(load_scenario(None, ["estimator.type=dirty_derivative", "controller.A=250",
                                   "simulation.mode=sampled"]))
    np.testing.assert_allclose(s.controller.estimator.A, 250.0)


def test_sensor_model_sets_the_kalman_variance_and_the_window_band():
    from pvfc.config import load_scenario
    from pvfc.runner import build

    s = build(load_scenario(None, ["estimator.type=kalman", "sensor.encoder_counts=4096",
                                   "sensor.noise_std=0.001", "simulation.mode=sampled"]))
    res = 2 * math.pi / 4096
    np.testing.assert_allclose(s.controller.estimator.R, res**2 / 12 + 1e-6)
    s = build(load_scenario(None, ["estimator.type=adaptive_window",
                                   "sensor.encoder_counts=4096", "simulation.mode=sampled"]))
    np.testing.assert_allclose(s.controller.estimator.band, res / 2)


def test_cli_lists_the_estimators(capsys):
    from pvfc.cli import main

    assert main(["estimators", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert set(NEW) <= set(info)
    assert info["levant"]["params"]["L"]["unit"] == "rad/s^2"
    assert info["least_squares"]["params"]["window"]["unit"] == "s"
    assert info["high_gain"]["continuous_time_form"] is True
    assert info["kalman"]["continuous_time_form"] is False
    assert info["velocity"]["needs"] == ["joint velocities (a tachometer)"]
    assert main(["estimators"]) == 0
    text = capsys.readouterr().out
    assert "params.jerk_psd [rad^2/s^5]" in text


@pytest.mark.parametrize("kind", ["kalman", "levant", "least_squares", "adaptive_window"])
def test_continuous_mode_refuses_discrete_only_estimators(kind, capsys):
    from pvfc.cli import main

    code = main(["validate", "fields/paper_circle.yaml", "--set", f"estimator.type={kind}",
                 "--set", "simulation.mode=continuous"])
    assert code == 2
    assert "continuous-time form" in capsys.readouterr().err


def test_high_gain_runs_in_continuous_mode():
    from pvfc.config import load_scenario
    from pvfc.runner import run as run_scenario

    out = run_scenario(load_scenario(None, ["estimator.type=high_gain",
                                            "estimator.params={epsilon: 0.002}",
                                            "simulation.duration=0.3"]))
    assert not out.result.diverged


# ----------------------------------------------------------------------------- metrics
def test_velocity_error_and_lag_metrics_on_a_known_shift():
    from pvfc.sim.loop import velocity_estimate_figures

    T, tau, w, amp = 1e-3, 3.3e-3, 6.0, 0.7
    t = np.arange(4001) * T
    qd = amp * np.stack([np.sin(w * t), np.cos(1.3 * w * t)], axis=1)
    theta = amp * np.stack([np.sin(w * (t - tau)), np.cos(1.3 * w * (t - tau))], axis=1)
    rms, lag = velocity_estimate_figures(t, theta, qd)
    # sub-sample peak by the parabola: within a tenth of a sample
    assert abs(lag - tau) < 0.1 * T
    half = t >= t[-1] / 2
    expect = np.sqrt(np.mean(np.sum((theta - qd)[half] ** 2, axis=1)))
    assert rms == pytest.approx(expect, rel=1e-12)
    # ~ amp 2 |sin(w tau / 2)| per joint, RMS over the two joints' sinusoids
    closed = amp * math.sqrt(2 * math.sin(w * tau / 2) ** 2 + 2 * math.sin(1.3 * w * tau / 2) ** 2)
    assert rms == pytest.approx(closed, rel=0.02)


# ----------------------------------------------------------------------------- closed loop
#: contour error bound [m] at 1 kHz, 4096 counts with the tuned (default) parameters: the
#: acceptance bar, 1 mm, for every new estimator. Levant's differentiator (tuned L = 500 rad/s^2,
#: lambda1 = 1.0), the high-gain observer (eps = 2 ms) and adaptive windowing reach it with the
#: omega_d feedforward the tuning chose for them (without it: 1.93, 1.04, 0.98 mm).
CONTOUR_BOUND = dict.fromkeys(NEW, 1e-3)


@pytest.mark.parametrize("kind", NEW)
def test_tuned_estimator_converges_on_the_paper_example_at_1khz_4096_counts(kind):
    """The defaults are the study's tuned parameters of the paper arm (RESULTS.md)."""
    from pvfc.config import load_scenario
    from pvfc.runner import run as run_scenario

    out = run_scenario(load_scenario(None, [
        f"estimator.type={kind}", "simulation.mode=sampled", "simulation.control_period=0.001",
        "sensor.encoder_counts=4096", "simulation.duration=2.0"]))
    m = out.result.metrics
    assert not m.diverged
    assert m.contour_error_rms < CONTOUR_BOUND[kind], m.contour_error_rms
    assert m.velocity_error_rms > 0 and m.velocity_lag is not None


@pytest.mark.parametrize("kind", ["filter", "least_squares"])
def test_closed_loop_with_a_wrapping_encoder_on_the_continuous_joints(kind):
    """Kinova (3 continuous joints), an encoder that wraps at 2 pi just below each continuous
    joint's start: the run is the one with an unwrapped reading (the runner passes the robot's
    continuous-joint mask to the estimator, which takes the increments on the circle)."""
    from pvfc.config import load_scenario
    from pvfc.runner import build, simulate_setup
    from pvfc.sim import Encoder

    class WrappingEncoder(Encoder):
        def __init__(self, n, mask, centre):
            super().__init__(n)
            self.mask, self.centre = mask, centre

        def read(self, q):
            z = super().read(q)
            w = self.centre + np.remainder(z - self.centre, 2 * math.pi)
            return np.where(self.mask, w, z)

    sets = ["simulation.duration=0.5", f"estimator.type={kind}"]
    ref = build(load_scenario("fields/kinova_circle3d.yaml", sets))
    r0 = simulate_setup(ref)
    wrapped = build(load_scenario("fields/kinova_circle3d.yaml", sets))
    mask = wrapped.robot.continuous
    assert mask.sum() == 3
    wrapped.sensor = WrappingEncoder(wrapped.robot.n, mask, wrapped.q0 - 1e-3)
    r1 = simulate_setup(wrapped)
    jumps = np.abs(np.diff(r1.q_meas[:, mask], axis=0))
    assert np.max(jumps) > math.pi  # the readings did wrap
    assert not r1.diverged
    np.testing.assert_allclose(r1.q, r0.q, rtol=0, atol=1e-8)

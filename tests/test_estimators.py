"""Estimators: the paper's filter (23)-(24) against its error dynamics (26), discretizations,
and the reference estimators. Pure NumPy: no robot needed (the closed-loop checks live in
test_controller.py and test_simulation.py)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pvfc import estimators
from pvfc.estimators import BackwardDifference, DirtyDerivative, MeasuredVelocity, PositionFilter
from pvfc.exceptions import ConfigError, InvalidGainError, NotResetError


def motion(t):
    """A smooth two-joint motion q(t) [rad], its velocity, and a desired velocity omega_d(t)."""
    q = np.array([0.3 * np.sin(2.0 * t) + 0.1 * t, -0.2 * np.cos(3.0 * t)])
    qd = np.array([0.6 * np.cos(2.0 * t) + 0.1, 0.6 * np.sin(3.0 * t)])
    wd = np.array([0.5 * np.cos(2.1 * t), 0.4 + 0.2 * np.sin(t)])
    return q, qd, wd


def test_continuous_filter_obeys_error_dynamics_26():
    A = np.array([40.0, 70.0])  # moderate gains so the transient is resolved on the grid
    f = PositionFilter(2, A)
    q0, _, wd0 = motion(0.0)
    x0 = f.initial_state(q0, wd0) + np.array([0.01, -0.02])  # start off the rest state

    def rhs(t, x):
        q, qd, wd = motion(t)
        return f.derivative(x, q, wd, f.xi(x, q, wd, qd))

    ts = np.linspace(0.0, 1.0, 2001)
    sol = solve_ivp(rhs, (0, 1), x0, t_eval=ts, rtol=1e-12, atol=1e-13, method="DOP853")
    xi = np.array([f.xi(sol.y[:, i], *motion(t)[::2], motion(t)[1]) for i, t in enumerate(ts)])
    # central difference of xi(t) vs the right side of (26): -A tanh(xi) + A (omega_d - qdot)
    h = ts[1] - ts[0]
    dxi = (xi[2:] - xi[:-2]) / (2 * h)
    rhs26 = np.array([-A * np.tanh(xi[i]) + A * (motion(t)[2] - motion(t)[1])
                      for i, t in enumerate(ts)])[1:-1]
    scale = np.max(np.abs(rhs26))
    # truncation error of the central difference ~ h^2/6 * xi''' ~ (5e-4)^2/6 * A^3 * |xi|: << 1e-4
    assert np.max(np.abs(dxi - rhs26)) < 1e-4 * scale


def test_filter_starts_at_rest_estimate():
    f = PositionFilter(2, 1000.0)
    q0, wd0 = np.array([0.2, 0.4]), np.array([1.0, -2.0])
    x0 = f.initial_state(q0, wd0)
    # vartheta(0) = omega_d + A x + A q = 0  =>  xi(0) = omega_d(0)
    np.testing.assert_allclose(f.xi(x0, q0, wd0, None), wd0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x0, -q0 - wd0 / 1000.0)


def test_filter_with_zero_velocity_error_stays_zero():
    """omega_tilde = 0 and xi(0) = 0 keep xi = 0 in both discretizations."""
    for disc in ("euler", "implicit"):
        f = PositionFilter(2, 1000.0, discretization=disc)
        T = 1e-3
        wd = np.array([0.7, -0.3])
        q = np.array([0.1, 0.2])
        f.reset(q, wd, qdot0=wd)  # vartheta(0) = omega_d  => xi(0) = 0
        for _ in range(200):
            q = q + T * wd  # the joints move exactly at omega_d
            xi = f.update(q, wd, T)
            assert np.max(np.abs(xi)) < 1e-9


def _run_discrete(f, T, steps, rng=None, noise=0.0):
    """Track a sine motion; omega_d = qdot exactly so xi should converge to ~0 (up to O(T))."""
    t = 0.0
    q, qd, _ = motion(t)
    f.reset(q, qd, qdot0=np.zeros(2))
    out = []
    for _ in range(steps):
        t += T
        q, qd, _ = motion(t)
        qm = q + (noise * rng.standard_normal(2) if rng is not None else 0.0)
        out.append(f.update(qm, qd, T))
    return np.array(out)


def test_euler_filter_at_aT_1_is_nearly_backward_difference():
    """At a T = 1: xi_k - xi_diff,k = (xi - tanh xi)_{k-1} exactly.

    So the filter's velocity estimate differs from the backward difference only by xi^3/3 (to
    leading order): small when |xi| << 1 rad/s."""
    T = 1e-3
    f = PositionFilter(2, 1.0 / T, discretization="euler")
    b = BackwardDifference(2)

    def near(t):  # omega_d close to qdot (a converged loop): |xi| ~ 0.1 rad/s
        q, qd, _ = motion(t)
        return q, qd + np.array([0.1 * np.sin(5 * t), 0.08])

    q0, wd_prev = near(0.0)
    f.reset(q0, wd_prev, qdot0=motion(0.0)[1])
    b.reset(q0, wd_prev, qdot0=motion(0.0)[1])
    t, xf_prev = 0.0, wd_prev - motion(0.0)[1]
    worst, scale = 0.0, 0.0
    for _ in range(2000):
        t += T
        q, wd = near(t)
        xf = f.update(q, wd, T)
        xb = b.update(q, wd, T)
        predicted = xf_prev - np.tanh(xf_prev)
        np.testing.assert_allclose(xf - xb, predicted, rtol=0, atol=1e-9)  # the identity
        bound = np.abs(xf_prev) ** 3 / 3
        assert np.all(np.abs(xf - xb) <= 1.01 * bound + 1e-9)
        worst = max(worst, float(np.max(np.abs(xf - xb))))
        scale = max(scale, float(np.max(np.abs(xb))))
        xf_prev, wd_prev = xf, wd
    # |xi| <= 0.13 rad/s: xi^3/3 <= 7e-4 rad/s, within 1 % of the signal's amplitude
    assert worst < 0.01 * scale


def test_past_aT_2_euler_chatters_but_implicit_converges():
    T, aT = 1e-3, 3.0
    fe = PositionFilter(2, aT / T, discretization="euler")
    fi = PositionFilter(2, aT / T, discretization="implicit")
    xe = _run_discrete(fe, T, 1000)
    xi = _run_discrete(fi, T, 1000)
    tail = slice(500, None)
    # implicit: xi settles to the O(T) lag of tracking a moving signal (<< 0.01 rad/s)
    assert np.max(np.abs(xi[tail])) < 1e-2
    # Euler: the linearised multiplier is 1 - aT = -2: the tanh bounds it, xi flips sign each
    # sample with an amplitude of order one
    assert np.max(np.abs(xe[tail])) > 0.5
    flips = np.mean(np.sign(xe[tail][1:, 0]) != np.sign(xe[tail][:-1, 0]))
    assert flips > 0.9
    # the torque term K_v tanh(xi) jitters orders of magnitude more
    jit_e = np.std(np.diff(np.tanh(xe[tail]), axis=0))
    jit_i = np.std(np.diff(np.tanh(xi[tail]), axis=0))
    assert jit_e > 100 * jit_i


def test_discretizations_agree_for_small_aT():
    T = 1e-4
    xe = _run_discrete(PositionFilter(2, 50.0, discretization="euler"), T, 5000)
    xi = _run_discrete(PositionFilter(2, 50.0, discretization="implicit"), T, 5000)
    # aT = 5e-3: the two one-step maps differ by O((aT)^2) per step on |xi| <= 1 rad/s
    assert np.max(np.abs(xe - xi)) < 1e-2 * np.max(np.abs(xi)) + 1e-6


def test_dirty_derivative_tracks_velocity_and_has_continuous_form():
    T = 1e-4
    d = DirtyDerivative(2, 2000.0)
    xs = _run_discrete(d, T, 5000)
    # lag 1/a = 0.5 ms on a signal with |qddot| ~ 5 rad/s^2: error ~ 2.5e-3 rad/s
    assert np.max(np.abs(xs[2000:])) < 1e-2
    q0, _, wd0 = motion(0.0)
    s0 = d.initial_state(q0, wd0)
    np.testing.assert_allclose(d.xi(s0, q0, wd0, None), wd0)  # vartheta(0) = 0


def test_measured_velocity_reads_qdot_only_and_needs_it():
    mv = MeasuredVelocity(2)
    mv.reset(np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(mv.update(np.zeros(2), np.ones(2), 1e-3, np.array([0.25, 1.0])),
                               [0.75, 0.0])
    with pytest.raises(ConfigError, match="measured joint velocities"):
        mv.update(np.zeros(2), np.ones(2), 1e-3, None)


def test_update_before_reset_and_bad_gains():
    with pytest.raises(NotResetError):
        PositionFilter(2).update(np.zeros(2), np.zeros(2), 1e-3)
    for bad in (0.0, -5.0, [1.0, float("nan")], [1.0, 2.0, 3.0], [[1.0, 0.5], [0.0, 1.0]]):
        with pytest.raises(InvalidGainError, match="estimator.A"):
            PositionFilter(2, bad)


def test_make_rejects_unknown_type_and_parameter():
    with pytest.raises(ConfigError, match="did you mean 'filter'"):
        estimators.make({"type": "filtre"}, 2)
    with pytest.raises(ConfigError, match="valid: A, discretization"):
        estimators.make({"type": "filter", "gain": 3}, 2)
    with pytest.raises(ConfigError, match="'euler', 'implicit'"):
        estimators.make({"type": "filter", "discretization": "rk4"}, 2)
    assert isinstance(estimators.make({"type": "dirty_derivative", "A": 300}, 3), DirtyDerivative)

"""The controller (15), (19)-(20): derivatives against finite differences, the two torque
paths, the filter identity along a motion, the position-only step API and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CATALOG_ARMS, LinearField, robot
from scipy.integrate import solve_ivp

from pvfc import fields
from pvfc.controller import VelocityFieldController
from pvfc.dls import Damping, damped_gram, pinv
from pvfc.estimators import BackwardDifference, MeasuredVelocity, PositionFilter
from pvfc.exceptions import (
    InvalidGainError,
    NonFiniteInputError,
    NotResetError,
    ShapeError,
    SingularityError,
    TaskSpecError,
)

PAPER_Q0 = np.array([0.5, 1.2])


def paper_controller(**kw):
    r = robot("paper_2link")
    f = fields.make({"type": "paper_circle"})
    est = kw.pop("estimator", None) or PositionFilter(2, 1000.0)
    kw.setdefault("velocity_limit", None)  # the unscaled law (15), (19); limits: test_limits.py
    return VelocityFieldController(r, f, est, 5.0, **kw)


def panda_controller(**kw):
    r = robot("panda")
    f = LinearField(3, 3, seed=1, p0=r.ee_position(r.q_ref) + 0.05)
    return VelocityFieldController(r, f, PositionFilter(r.n, 1000.0), 5.0, **kw)


def fd_pinv_dot_v(ctrl, q, w, v, h=1e-6):
    """Central difference of J^+(q) v along qdot = w (independent of the controller's code)."""
    r = ctrl.robot

    def P(qq):
        return pinv(r.jacobian(qq), ctrl.damping)

    return (P(q + h * w) - P(q - h * w)) @ v / (2 * h)


def analytic_pinv_dot_v(ctrl, q):
    """Jdot^+ v as the controller computes it: omega_d*' minus the field term."""
    k = ctrl.resolve(q)
    a = ctrl.desired_acceleration(q, k)
    field_term = k.J.T @ (k.G @ (k.Jv @ (k.J @ k.omega_d)))
    return a - field_term, k


def paper_samples(rng, count):
    """Configurations of the paper arm whose tip is in the field's region (not the centre)."""
    r = robot("paper_2link")
    out = []
    while len(out) < count:
        q = rng.uniform([-0.5, 0.4], [1.5, 2.6])
        y = r.h(q)
        if 0.02 < np.linalg.norm(y - [0.26, 0.0]) < 0.25:
            out.append(q)
    return out


@pytest.mark.parametrize("damped", [False, True])
def test_analytic_jdot_pinv_matches_finite_difference_paper_arm(damped):
    # damped: epsilon above every sigma of the region, so the lambda(sigma(q)) term is exercised
    damping = Damping(1.0, 0.05) if damped else Damping(0.0, 0.0)
    ctrl = paper_controller(damping=damping)
    for q in paper_samples(np.random.default_rng(1), 30):
        got, k = analytic_pinv_dot_v(ctrl, q)
        want = fd_pinv_dot_v(ctrl, q, k.omega_d, k.v)
        # central difference with h = 1e-6: truncation ~h^2 |d^3 P| ~ 1e-12, rounding ~1e-10/h
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6 * np.linalg.norm(want))
        if damped:
            assert k.lambda2 > 0


@pytest.mark.parametrize("damped", [False, True])
def test_analytic_jdot_pinv_matches_finite_difference_7dof(damped):
    damping = Damping(10.0, 0.05) if damped else Damping()
    ctrl = panda_controller(damping=damping)
    r = ctrl.robot
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = r.q_ref + rng.uniform(-0.3, 0.3, r.n)
        got, k = analytic_pinv_dot_v(ctrl, q)
        want = fd_pinv_dot_v(ctrl, q, k.omega_d, k.v)
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6 * np.linalg.norm(want))


def test_finite_difference_jdot_pinv_option_agrees_with_analytic():
    a = panda_controller(jdot_pinv="analytic")
    b = panda_controller(jdot_pinv="finite_difference")
    q = a.robot.q_ref + 0.1
    ka, kb = a.resolve(q), b.resolve(q)
    aa = a.desired_acceleration(q, ka)
    ab = b.desired_acceleration(q, kb)
    # FD step 6e-6 rad: error ~ (6e-6)^2 |d^3 J^+| + 1e-16/6e-6 ~ 1e-10 relative to |a|
    np.testing.assert_allclose(ab, aa, rtol=1e-7, atol=1e-7 * np.linalg.norm(aa))


def omega_d_time_derivative_fd(ctrl, q, h=1e-6):
    wd = ctrl.desired_velocity(q)
    return (ctrl.desired_velocity(q + h * wd) - ctrl.desired_velocity(q - h * wd)) / (2 * h)


@pytest.mark.parametrize(
    "make",
    [
        lambda: paper_controller(),
        lambda: paper_controller(damping=Damping(1.0, 0.05)),
        lambda: panda_controller(),
        lambda: panda_controller(nullspace_gain=2.0),
        lambda: panda_controller(nullspace_gain=2.0, damping=Damping(10.0, 0.05)),
    ],
    ids=["paper", "paper-damped", "panda", "panda-nullspace", "panda-nullspace-damped"],
)
def test_desired_acceleration_is_time_derivative_of_omega_d(make):
    ctrl = make()
    rng = np.random.default_rng(3)
    if ctrl.robot.n == 2:
        qs = paper_samples(rng, 20)
    else:
        qs = [ctrl.robot.q_ref + rng.uniform(-0.3, 0.3, ctrl.robot.n) for _ in range(15)]
    for q in qs:
        k = ctrl.resolve(q)
        a = ctrl.desired_acceleration(q, k)
        want = omega_d_time_derivative_fd(ctrl, q)
        np.testing.assert_allclose(a, want, rtol=1e-6, atol=1e-6 * np.linalg.norm(want))


def test_paper_formula_equals_derivative_away_from_singularities():
    """Undamped, J omega_d = v: the paper's J^+ (dv/dy) v is our J^+ (dv/dy) J omega_d."""
    ctrl = paper_controller()
    for q in paper_samples(np.random.default_rng(4), 10):
        k = ctrl.resolve(q)
        assert k.lambda2 == 0.0
        np.testing.assert_allclose(k.J @ k.omega_d, k.v, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", CATALOG_ARMS)
def test_explicit_and_rnea_torque_paths_agree(name):
    r = robot(name)
    f = LinearField(r.m, r.ny, seed=5, p0=r.ee_position(r.q_ref)[: min(r.m, 3)] + 0.03)
    rng = np.random.default_rng(6)
    ctrls = {
        path: VelocityFieldController(r, f, PositionFilter(r.n, 1000.0), 5.0, torque_path=path)
        for path in ("rnea", "explicit")
    }
    for _ in range(10):
        q = np.clip(r.q_ref + rng.uniform(-0.2, 0.2, r.n), r.position_lower, r.position_upper)
        xi = rng.normal(size=r.n) * 0.1
        out = {}
        for path, c in ctrls.items():
            k = c.resolve(q)
            out[path] = c.torque(q, k, xi)[0]
        scale = max(1.0, np.linalg.norm(out["rnea"]))
        np.testing.assert_allclose(out["explicit"], out["rnea"], rtol=0, atol=1e-9 * scale)


def test_filter_identity_26_along_a_closed_loop_motion_and_zero_error_case():
    """Integrate plant + controller + filter; check xi' = -A tanh(xi) + A omega_tilde (26)."""
    ctrl = paper_controller()
    r, est = ctrl.robot, ctrl.estimator
    A = est.A

    def rhs(t, x):
        q, qd, s = x[:2], x[2:4], x[4:]
        k = ctrl.resolve(q)
        xi = est.xi(s, q, k.omega_d, qd)
        tau = ctrl.torque(q, k, xi)[0]
        return np.concatenate([qd, r.forward_dynamics(q, qd, tau - r.F_v * qd),
                               est.derivative(s, q, k.omega_d, xi)])

    q0 = PAPER_Q0
    s0 = est.initial_state(q0, ctrl.desired_velocity(q0))
    ts = np.linspace(0, 0.05, 501)
    sol = solve_ivp(rhs, (0, 0.05), np.concatenate([q0, np.zeros(2), s0]), t_eval=ts,
                    method="DOP853", rtol=1e-11, atol=1e-12)
    xi, rhs26 = [], []
    for i in range(ts.size):
        q, qd, s = sol.y[:2, i], sol.y[2:4, i], sol.y[4:, i]
        wd = ctrl.desired_velocity(q)
        x_i = est.xi(s, q, wd, qd)
        xi.append(x_i)
        rhs26.append(-A * np.tanh(x_i) + A * (wd - qd))
    xi, rhs26 = np.array(xi), np.array(rhs26)
    h = ts[1] - ts[0]
    dxi = (xi[2:] - xi[:-2]) / (2 * h)
    # the transient has time constant 1/A = 1 ms, resolved by h = 0.1 ms: central-difference
    # truncation h^2/6 |xi'''| ~ 2e-3 of the peak rate
    err = np.abs(dxi - rhs26[1:-1])
    assert np.max(err[20:]) < 5e-3 * np.max(np.abs(rhs26))


def test_zero_velocity_error_keeps_xi_zero_and_torque_feedforward():
    """q moves exactly along omega_d(q) and xi(0) = 0: xi stays 0, tau = feedforward."""
    ctrl = paper_controller()
    est = ctrl.estimator

    def rhs(t, x):
        q, s = x[:2], x[2:]
        wd = ctrl.desired_velocity(q)
        return np.concatenate([wd, est.derivative(s, q, wd, est.xi(s, q, wd, wd))])

    q0 = PAPER_Q0
    w0 = ctrl.desired_velocity(q0)
    s0 = est.initial_state(q0, w0, qdot0=w0)  # vartheta(0) = omega_d(0): xi(0) = 0
    sol = solve_ivp(rhs, (0, 0.3), np.concatenate([q0, s0]), t_eval=np.linspace(0, 0.3, 31),
                    method="DOP853", rtol=1e-12, atol=1e-13)
    for i in range(sol.t.size):
        q, s = sol.y[:2, i], sol.y[2:, i]
        k = ctrl.resolve(q)
        xi = est.xi(s, q, k.omega_d, None)
        # xi = -A (x + q) with |x|, |q| ~ 1 and A = 1e3: rounding of the integration ~1e-12 * A
        assert np.max(np.abs(xi)) < 1e-7
        tau = ctrl.torque(q, k, np.zeros(2))[0]
        # the model part of (19) built independently: M and C, g from the robot, omega_d*' by
        # a central difference of omega_d(q) along omega_d (error ~1e-9 relative)
        r, wd = ctrl.robot, k.omega_d
        a = omega_d_time_derivative_fd(ctrl, q)
        want = r.mass(q) @ a + r.coriolis(q, wd) @ wd + r.gravity(q) + r.F_v * wd
        np.testing.assert_allclose(tau, want, rtol=1e-7, atol=1e-7 * np.abs(want).max())
        np.testing.assert_allclose(ctrl.feedforward(q), want, rtol=1e-7,
                                   atol=1e-7 * np.abs(want).max())


def _steps(ctrl, qs, dt, qdots):
    out = [ctrl.reset(qs[0])]
    for q, qd in zip(qs[1:], qdots[1:], strict=True):
        out.append(ctrl.step(q, dt, qd))
    return out


def test_only_the_estimator_reads_velocity():
    rng = np.random.default_rng(7)
    qs = [PAPER_Q0 + 0.001 * k * np.array([1.0, -0.5]) for k in range(20)]
    garbage = [rng.normal(size=2) * 100 for _ in qs]
    a = _steps(paper_controller(), qs, 1e-3, [None] * len(qs))
    b = _steps(paper_controller(), qs, 1e-3, garbage)
    # equal by construction (issue 24 audit): the same controller type, the same compiled step,
    # the same positions; only the ignored velocity argument differs
    for x, y in zip(a, b, strict=True):  # the filter ignores a velocity handed to step
        np.testing.assert_array_equal(x.tau, y.tau)
        np.testing.assert_array_equal(x.xi, y.xi)
    # swap in the measured-velocity estimator: only the K_v tanh(xi) term changes
    c = _steps(paper_controller(estimator=MeasuredVelocity(2)), qs, 1e-3, garbage)
    Kv = 5.0
    for i, (x, z, qd) in enumerate(zip(a, c, garbage, strict=True)):
        measured = np.zeros(2) if i == 0 else qd  # reset() starts from qdot0 = 0
        np.testing.assert_allclose(z.xi, z.omega_d - measured, rtol=0, atol=1e-15)
        np.testing.assert_allclose(x.tau - Kv * np.tanh(x.xi), z.tau - Kv * np.tanh(z.xi),
                                   rtol=0, atol=1e-12)
        # equal by construction: both controllers take the compiled step (the estimator runs
        # after the kinematic stage, which sees the same q through the same kernels)
        for field in ("omega_d", "omega_d_dot", "v", "y", "tau_feedforward"):
            np.testing.assert_array_equal(getattr(x, field), getattr(z, field))


def test_backward_difference_in_step_sees_positions_only():
    qs = [PAPER_Q0 + 0.002 * k for k in range(5)]
    out = _steps(paper_controller(estimator=BackwardDifference(2)), qs, 1e-3, [None] * 5)
    np.testing.assert_allclose(out[-1].xi, out[-1].omega_d - 2.0, rtol=1e-9)


def test_torque_saturation_flags_and_clips():
    ctrl = paper_controller(torque_limit=[0.5, 0.2])
    out = ctrl.reset(PAPER_Q0)
    assert out.saturated
    assert np.all(np.abs(out.tau) <= [0.5, 0.2])
    free = paper_controller().reset(PAPER_Q0)
    assert not free.saturated
    within = np.abs(free.tau) < [0.5, 0.2]
    # equal by construction: the same step; the limit only clips the joints outside it
    np.testing.assert_array_equal(out.tau[within], free.tau[within])


def test_singular_configuration_without_damping_raises():
    r = robot("paper_2link")
    f = LinearField(2, 2, seed=8, p0=[0.3, -0.3])
    ctrl = VelocityFieldController(r, f, PositionFilter(2), 5.0, damping=Damping(0.0, 0.0))
    with pytest.raises(SingularityError, match="singular"):
        ctrl.desired_velocity(np.array([0.3, 0.0]))  # q2 = 0: the arm stretched out
    damped = VelocityFieldController(r, f, PositionFilter(2), 5.0)
    wd = damped.desired_velocity(np.array([0.3, 0.0]))
    assert np.all(np.isfinite(wd))
    g = damped_gram(r.jacobian(np.array([0.3, 0.0])), damped.damping)
    # sigma^2 is a difference of O(0.1) numbers: sigma ~ sqrt(1e-17) is rounding, not a value
    assert g.sigma_min < 1e-7 and g.lambda2 == pytest.approx(0.02**2)


def test_bad_input_raises_typed_errors():
    r = robot("paper_2link")
    f = fields.make({"type": "paper_circle"})
    for bad in (0.0, -1.0, [5.0, -5.0], [1.0, 2.0, 3.0], float("nan")):
        with pytest.raises(InvalidGainError, match="controller.Kv"):
            VelocityFieldController(r, f, PositionFilter(2), bad)
    with pytest.raises(InvalidGainError, match="damping"):
        VelocityFieldController(r, f, PositionFilter(2), 5.0, damping=Damping(-1.0, 0.1))
    with pytest.raises(TaskSpecError, match="dimension"):
        VelocityFieldController(r, LinearField(3, 3), PositionFilter(2), 5.0)
    ctrl = paper_controller()
    with pytest.raises(NotResetError):
        ctrl.step(PAPER_Q0, 1e-3)
    with pytest.raises(ShapeError, match=r"shape \(2,\)"):
        ctrl.reset(np.zeros(3))
    ctrl.reset(PAPER_Q0)
    with pytest.raises(NonFiniteInputError, match="NaN"):
        ctrl.step(np.array([np.nan, 1.0]), 1e-3)
    with pytest.raises(NonFiniteInputError, match="dt"):
        ctrl.step(PAPER_Q0, -1e-3)

"""Joint velocity limits in the law (:mod:`pvfc.limits`) and the null-space joint-limit term.

The scaling s(omega_d) is C^1, keeps the direction, never lets a joint reach its limit, and its
derivative enters omega_d*' (19): checked against central differences of the scaled command
along qdot = omega_s while the limit binds. A field asking for more than the limits allow is
slowed down along its curve, not distorted.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import LinearField, robot

from pvfc import fields
from pvfc.config import parse_scenario
from pvfc.controller import VelocityFieldController
from pvfc.estimators import PositionFilter
from pvfc.limits import LimitError, VelocityLimit
from pvfc.limits.velocity_limit import R_ONSET
from pvfc.runner import run

LIM = np.array([1.0, 2.0, np.inf, 0.5])


def test_unscaled_below_the_onset_and_strictly_inside_the_limits_above():
    lim = VelocityLimit(LIM)
    rng = np.random.default_rng(0)
    for _ in range(500):
        w = rng.normal(size=4) * rng.choice([0.05, 0.3, 1.0, 10.0, 1e3])
        sc = lim.scale(w)
        ratio = np.abs(sc.s * w)[np.isfinite(LIM)] / LIM[np.isfinite(LIM)]
        assert 0.0 < sc.s <= 1.0
        assert ratio.max() < 1.0
        if np.max(np.abs(w[np.isfinite(LIM)]) / LIM[np.isfinite(LIM)]) <= lim.pass_ratio:
            assert sc.s == 1.0 and sc.grad is None


def test_a_joint_without_limit_is_never_limited():
    lim = VelocityLimit(LIM)
    w = np.array([0.0, 0.0, 1e6, 0.0])
    assert lim.scale(w).s == 1.0
    assert VelocityLimit(np.full(3, np.inf)).binds_anywhere is False
    with pytest.raises(LimitError, match="velocity_limit"):
        VelocityLimit(np.array([1.0, 0.0]))


def test_gradient_matches_finite_differences_and_s_is_c1_at_the_onset():
    lim = VelocityLimit(LIM)
    rng = np.random.default_rng(1)
    for _ in range(50):
        w = rng.normal(size=4) * 1.5
        sc = lim.scale(w)
        h = 1e-6
        fd = np.array([(lim.scale(w + h * e).s - lim.scale(w - h * e).s) / (2 * h)
                       for e in np.eye(4)])
        g = np.zeros(4) if sc.grad is None else sc.grad
        # central differences, h = 1e-6: truncation ~h^2 |s'''|, rounding ~1e-16 / h
        np.testing.assert_allclose(g, fd, atol=1e-7)
    # C^1 across r = r_0: s -> 1 and grad -> 0 from above
    d = np.array([1.0, 0.0, 0.0, 0.0])
    above = lim.scale((R_ONSET + 1e-7) * d)
    assert above.s == pytest.approx(1.0, abs=1e-12)
    assert np.linalg.norm(above.grad) < 1e-5


def _scaled_fd(ctrl, q, h=1e-6):
    ws = ctrl.desired_velocity(q)
    return (ctrl.desired_velocity(q + h * ws) - ctrl.desired_velocity(q - h * ws)) / (2 * h), ws


@pytest.mark.parametrize("arm", ["paper_2link", "panda"])
def test_desired_acceleration_is_the_derivative_of_the_scaled_command(arm):
    """omega_s*' = d/dt [s(q) omega_d(q)] along qdot = omega_s, while the limit binds."""
    r = robot(arm)
    if arm == "paper_2link":
        f = fields.make({"type": "paper_circle"})
        kw = {"velocity_limit": [0.6, 0.6]}
        qs = [np.array([0.5, 1.2]), np.array([0.3, 1.9]), np.array([0.7, 1.6])]
    else:
        f = LinearField(3, 3, seed=1, p0=r.ee_position(r.q_ref) + 0.05)
        kw = {"velocity_limit": np.full(r.n, 0.02), "nullspace_gain": 2.0,
              "joint_limit_gain": 1.0}
        rng = np.random.default_rng(3)
        qs = [r.q_ref + rng.uniform(-0.2, 0.2, r.n) for _ in range(5)]
    ctrl = VelocityFieldController(r, f, PositionFilter(r.n, 300.0), 5.0, **kw)
    bound = 0
    for q in qs:
        k = ctrl.resolve(q)
        a = ctrl.desired_acceleration(q, k)
        fd, ws = _scaled_fd(ctrl, q)
        np.testing.assert_allclose(ws, k.omega_d)
        bound += k.scale < 1.0
        np.testing.assert_allclose(a, fd, rtol=1e-5, atol=1e-6 * np.linalg.norm(fd))
    assert bound == len(qs), "the limit must bind at every sample of this test"


def test_joint_limit_gain_keeps_the_task_and_pulls_towards_mid_range():
    r = robot("panda")
    f = LinearField(3, 3, seed=1, p0=r.ee_position(r.q_ref) + 0.05)
    free = VelocityFieldController(r, f, PositionFilter(r.n, 300.0), 5.0, velocity_limit=None)
    pull = VelocityFieldController(r, f, PositionFilter(r.n, 300.0), 5.0, velocity_limit=None,
                                   joint_limit_gain=2.0)
    mid = 0.5 * (r.position_lower + r.position_upper)
    q = r.q_ref + 0.3
    kf, kp = free.resolve(q), pull.resolve(q)
    np.testing.assert_allclose(kp.J @ kp.omega_d, kp.v, atol=1e-12)  # the task is unchanged
    dw = kp.omega_d - kf.omega_d  # the null-space part: it reduces sum (q - mid)^2
    assert float(dw @ (mid - q)) > 0
    with pytest.raises(Exception, match="redundancy"):
        VelocityFieldController(robot("paper_2link"), fields.make({"type": "paper_circle"}),
                                PositionFilter(2, 300.0), 5.0, joint_limit_gain=1.0)


def _circle(speed: float, vlim) -> dict:
    return {
        "robot": {"name": "paper_2link", "q0": [0.33, 1.83]},
        "field": {"type": "circle", "center": [0.26, 0.0], "radius": 0.07, "speed": speed,
                  "approach_speed": 0.15, "width": 0.02, "circulation_width": 0.1},
        "controller": {"velocity_limit": vlim},
        "simulation": {"mode": "sampled", "duration": 4.0},
        "output": {"plots": False, "animation": False},
    }


def test_a_field_faster_than_the_limits_is_slowed_down_not_distorted():
    """0.8 m/s on the paper arm's circle needs up to 2.7 rad/s per joint; the limit is 2 rad/s.

    The limited run is slowed along the curve (to 0.49 m/s on average over the last half,
    measured); the same field asked at that speed, without limits, is the reference: the
    contour error of the limited run stays within 1.2 x the reference's (measured 1.13 x), and
    no joint's speed reaches its limit (omega_d <= 0.95 x, the true qdot measured <= 0.98 x).
    A stronger binding pays more: at 1.5 rad/s (slowed 2.3 x) the ratio is 1.47, the approach
    part of the field being slowed with the rest (the direction is kept).
    """
    lim = 2.0
    slow = run(parse_scenario(_circle(0.8, [lim, lim])))
    r, m = slow.result, slow.result.metrics
    assert not m.diverged and m.velocity_scaled_fraction > 0.9
    assert np.abs(r.omega_d).max() < lim
    assert np.abs(r.qd).max() < lim
    half = r.t >= 0.5 * r.t[-1]
    speed = float(np.linalg.norm(r.ydot[half], axis=1).mean())
    assert speed < 0.7 * 0.8  # slowed down
    ref = run(parse_scenario(_circle(speed, None))).result.metrics
    assert ref.velocity_scaled_fraction == 0.0
    assert m.contour_error_rms <= 1.2 * ref.contour_error_rms

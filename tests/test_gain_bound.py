"""The sampled loop's gain bound (issue 25, item 8): mu_max of T M(q)^-1 K_v below 2.

The derivation is in :mod:`pvfc.auto`'s docstring; these tests check it three ways: the loop
matrix identified from the real estimator and a held-torque plant against the closed form, the
automatic gains' mu_max over postures the rule did not sample, and closed-loop runs on either
side of the bound.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from urdf_factory import chain

from pvfc import auto
from pvfc.cli import main
from pvfc.config import parse_scenario
from pvfc.estimators import make as make_estimator
from pvfc.robot import catalog_names, load_robot
from pvfc.runner import build, simulate_setup, summarize

PERIODS = (2.5e-4, 1e-3, 4e-3, 2e-2)


def _loop_matrix(mu: float, alpha: float, discretization: str) -> np.ndarray:
    """F of the module docstring, mapping (e_k, xi_k) to (e_k+1, xi_k+1)."""
    a = alpha
    if discretization == "implicit":
        return np.array([[1.0, -mu], [a / (1 + a), (1 - a * mu / 2) / (1 + a)]])
    return np.array([[1.0, -mu], [a, 1 - a - a * mu / 2]])


@pytest.mark.parametrize("discretization", ["implicit", "euler"])
@pytest.mark.parametrize("mu", [0.5, 1.9, 2.4])
def test_the_real_filter_and_a_held_torque_give_the_derived_loop_matrix(mu, discretization):
    # one mode: unit inertia, K = mu / T, the torque K tanh(xi) held over T, exact integration;
    # the amplitude 1e-7 rad/s keeps tanh linear to 1e-14. Oracle: least squares F from data.
    T, alpha = 1e-3, 0.3
    est = make_estimator({"type": "filter", "A": alpha / T, "discretization": discretization}, 1)
    q, qd, K = np.zeros(1), np.array([1e-7]), mu / T
    est.reset(q, np.zeros(1), qd)
    xs = []
    for k in range(40):
        xi = est.update(q, np.zeros(1), 0.0 if k == 0 else T)
        xs.append((-qd[0], xi[0]))  # e = omega_d - qdot, omega_d = 0
        a = K * np.tanh(xi)
        q, qd = q + qd * T + 0.5 * a * T * T, qd + a * T
    X = np.array(xs).T
    F_hat = X[:, 3:] @ np.linalg.pinv(X[:, 2:-1])
    F = _loop_matrix(mu, alpha, discretization)
    np.testing.assert_allclose(F_hat, F, atol=1e-6)  # least squares on exact data: rounding
    rho = max(abs(np.linalg.eigvals(F)))
    assert (rho < 1.0) == (mu < auto.MU_STABLE)
    if discretization == "implicit" and mu < auto.MU_STABLE:  # complex poles: sqrt(det F)
        assert rho == pytest.approx(np.sqrt((1 + alpha * mu / 2) / (1 + alpha)), rel=1e-12)


@pytest.mark.parametrize("name", catalog_names())
def test_automatic_gains_keep_mu_max_below_the_bound_at_random_start_postures(name):
    # failed before: the per-joint guard alone gave mu_max 11.7 on xarm7 at T = 20 ms
    r = load_robot(name)
    rng = np.random.default_rng(12345)
    for q in [r.random_q(rng, margin=0.05) for _ in range(4)]:
        M = np.diag(r.mass(q))
        for T in PERIODS:
            Kv, _ = auto.auto_gains(r, q, "sampled", T, None)
            mu = auto.mu_max(r, Kv, T, q[None])
            assert mu <= auto.MU_STABLE / (1 + auto.MU_MARGIN), (name, T, mu)
            # the bound only lowers the per-joint rule's gains, and only where it must
            kv0 = np.minimum(auto.KAPPA * np.maximum(M, auto.INERTIA_FLOOR * M.max()),
                             auto.KT_OVER_M * M / T)
            assert np.all(Kv <= kv0 * (1 + 1e-12))
            mu0 = auto.mu_max(r, kv0, T, q[None], refine=auto.MU_REFINE)
            if mu0 <= auto.MU_AIM * auto.MU_BOUND:
                np.testing.assert_allclose(Kv, kv0, rtol=1e-12)


def _run(T, scale=None, robot=None, field=None, duration=1.5):
    d = {"robot": robot or {"name": "paper_2link"},
         "field": field or {"type": "circle", "center": "auto", "radius": 0.05},
         "simulation": {"mode": "sampled", "control_period": T, "duration": duration}}
    s = build(parse_scenario(d))
    if scale is not None:
        # K_v scaled so that mu_max over the start and the field's region is scale x 2
        Kv = np.asarray(s.chosen["Kv"]["value"])
        region = auto.gain_postures(s.robot, s.q0, s.field, 0.02)[:1 + auto.MU_REGION_POINTS]
        mu = auto.mu_max(s.robot, Kv, T, region)
        d["controller"] = {"Kv": (Kv * scale * auto.MU_STABLE / mu).tolist()}
        s = build(parse_scenario(d))
    return s, summarize(s, simulate_setup(s))


@pytest.mark.parametrize("T", PERIODS)
def test_the_bound_is_what_keeps_the_sampled_loop_stable(T):
    s, sm = _run(T)
    assert s.chosen["Kv"]["mu_max"] <= auto.MU_BOUND
    assert sm["converged"] and not sm["diverged"]
    _, sm = _run(T, scale=1.2)
    assert not sm["converged"]  # exit 3 (bounded chatter) or 1


def test_gains_just_below_two_still_converge_at_1_khz():
    # the other side of the boundary (the bound mu = 2 is sharp, not a loose sufficient one)
    _, sm = _run(1e-3, scale=0.8)
    assert sm["converged"]


def test_a_5_link_planar_chain_with_continuous_joints_converges_at_1_khz(tmp_path):
    # failed before: the per-joint guard alone gave mu_max = 2.1 along the curve here (not
    # converged, torque chatter); a bound over the whole joint space, or mu <= 1, too slow
    urdf = tmp_path / "chain5.urdf"
    urdf.write_text(chain(5, joint_type="continuous", masses=[1, 1, 1, 1, 1.5]))
    robot = {"urdf": str(urdf), "task": "yz"}
    s, sm = _run(1e-3, robot=robot, field={"type": "circle", "center": "auto", "radius": 0.05},
                 duration=4.0)
    r, T = s.robot, 1e-3
    M = np.diag(r.mass(s.q0))
    per_joint = np.minimum(auto.KAPPA * np.maximum(M, auto.INERTIA_FLOOR * M.max()),
                           auto.KT_OVER_M * M / T)
    assert auto.mu_max(r, per_joint, T, auto.gain_postures(r, s.q0, s.field, 0.02)) > 2.0
    assert s.chosen["Kv"]["mu_max"] <= auto.MU_BOUND
    assert sm["converged"] and not sm["diverged"], sm["verdict"]


def test_inspect_prints_mu_max(tmp_path, capsys):


    urdf = tmp_path / "chain5.urdf"
    urdf.write_text(chain(5, joint_type="continuous", masses=[1, 1, 1, 1, 1.5]))
    assert main(["inspect", str(urdf), "--task", "yz", "--json"]) == 0

    rep = json.loads(capsys.readouterr().out)
    g = rep["auto_gains"]
    r = load_robot(urdf=urdf, task="yz")
    q0 = np.asarray(rep["q0"]["value"])
    assert g["mu_max"] == pytest.approx(
        auto.mu_max(r, np.asarray(g["Kv"]), 1e-3, q0[None], refine=auto.MU_REFINE), rel=1e-9)
    assert g["mu_max"] <= auto.MU_BOUND and g["mu_bound"] == auto.MU_BOUND
    assert main(["inspect", str(urdf), "--task", "yz"]) == 0
    out = capsys.readouterr().out
    assert f"mu_max = max eig(T M(q)^-1 Kv) = {g['mu_max']:.3g}" in out


@pytest.mark.parametrize("scale", [0.5, 3.0])
def test_given_gains_above_the_bound_are_warned_about(scale, caplog):
    """Given K_v whose mu at the start posture alone (eigenvalues of T M(q0)^-1 K_v from
    Pinocchio's CRBA here, not pvfc.auto) exceeds the linearised limit 2: a warning naming
    mu_max, the bound and the limit; gains at half the bound there: none is given when mu_max
    over the region stays below the bound too (checked from the summary's record)."""
    import logging

    import pinocchio as pin

    from pvfc.config import load_scenario

    base = ["simulation.mode=sampled", "simulation.control_period=0.001",
            "output.plots=false", "output.animation=false"]
    first = build(load_scenario(None, base))  # the paper's arm and circle, its start q0
    robot, q0, T = first.robot, first.q0, 1e-3
    M = pin.crba(robot.model, robot.model.createData(), robot.to_config(q0))
    M = np.triu(M) + np.triu(M, 1).T
    d = np.diag(M)
    mu0 = max(np.linalg.eigvals(T * np.linalg.solve(M, np.diag(d / T))).real)  # Kv = M_ii / T
    Kv = (scale / mu0) * d / T  # mu at q0 = scale exactly (mu scales with K_v)
    scn = load_scenario(None, [*base, f"controller.Kv={Kv.tolist()}"])
    with caplog.at_level(logging.WARNING, logger="pvfc"):
        setup = build(scn)
    mu_max = setup.chosen["Kv"]["mu_max"]
    assert mu_max >= scale * (1 - 1e-9)  # the region includes q0
    said = [r.getMessage() for r in caplog.records if "controller.Kv: the sampled loop" in
            r.getMessage()]
    if mu_max > auto.MU_BOUND:
        assert len(said) == 1 and f"{mu_max:.3g}" in said[0]
        assert ("stability limit 2" in said[0]) == (mu_max >= 2.0)
    else:
        assert said == []

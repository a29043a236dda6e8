"""The alternative control laws (issue 31), each checked against the property its source states.

The oracles are independent of the laws' code: the augmented kinetic energy is computed here
from Pinocchio's CRBA and the logged state; the passivity check integrates the closed loop with
its own ODE (Pinocchio's ABA, an external torque, the supplied energy as an extra state); the
tracking reference of the paper's circle is written here in closed form (an angle advancing at
v0 / r from the start's nearest point), not read from the law's spline.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from pvfc.capabilities import DRIVER, FUSED, LAW_STATE, TUNE, supports
from pvfc.config import load_scenario
from pvfc.controllers import CONTROLLERS, describe
from pvfc.runner import build, run, simulate_setup

#: the paper's arm and circle, no files
BASE = ["output.plots=false", "output.animation=false", "output.csv=false"]


def scenario(*overrides: str):
    return load_scenario(None, [*BASE, *overrides])


def kinetic(robot, q, qd) -> np.ndarray:
    """(1/2) qd^T M(q) qd per sample, M from Pinocchio's CRBA on the robot's model [J]."""
    model = robot.model
    data = model.createData()
    out = np.empty(len(q))
    for i, (qi, wi) in enumerate(zip(q, qd, strict=True)):
        M = pin.crba(model, data, robot.to_config(qi))
        M = np.triu(M) + np.triu(M, 1).T
        out[i] = 0.5 * wi @ M @ wi
    return out


def test_every_law_is_registered_with_its_capabilities():
    info = describe()
    assert list(info) == ["paper", "passive", "pi", "tracking"]
    for name, cls in CONTROLLERS.items():
        assert supports(cls, FUSED) is (name == "paper")
        assert supports(cls, TUNE) is (name == "paper")
        assert supports(cls, LAW_STATE) is (name != "paper")
        assert supports(cls, DRIVER) is (name == "paper")
        assert {"continuous", "sampled", "estimator", "safety"} <= set(info[name]["capabilities"])
    assert info["paper"]["params"] == {}
    assert set(info["passive"]["params"]) == {"gain", "energy", "energy_factor", "gravity",
                                              "feedforward", "feedforward_rate"}


# --- passive: the augmented kinetic energy ---------------------------------------------------
def test_pvfc_conserves_the_augmented_kinetic_energy():
    """Plant friction 0, true velocity, continuous mode, no external force: E constant to 1e-6.

    The arm starts at rest (all the energy in the flywheel) and must take a large share of it
    (it moves along the field), so the check is not met by a law that does nothing.
    """
    scn = scenario("controller.type=passive", "estimator.type=velocity",
                   "plant.friction_scale=0", "controller.friction=0", "simulation.mode=continuous",
                   "simulation.duration=0.6")
    setup = build(scn)
    assert not np.any(setup.plant.F_v) and not np.any(setup.plant.F_c)
    res = simulate_setup(setup)
    assert not res.diverged, res.message
    law = setup.controller
    wf = res.law_state[:, 0]
    E = kinetic(setup.robot, res.q, res.qd) + 0.5 * law.flywheel_inertia * wf**2
    rel = np.abs(E - E[0]) / E[0]
    print("largest relative change of E:", rel.max())
    assert rel.max() <= 1e-6, rel.max()
    assert E[0] == pytest.approx(law.energy, rel=1e-9)
    arm = kinetic(setup.robot, res.q, res.qd)
    assert arm.max() > 0.05 * E[0]  # the flywheel lent the arm its energy (0.45 of 4.8 J)
    # and the arm moves along the field: the field error falls well below its start
    assert res.metrics.field_error_rms < 0.3 * res.metrics.field_error_initial


def _closed_loop(setup, force, friction: np.ndarray, duration: float = 0.4):
    """Integrate arm + flywheel + supplied energy with this test's own ODE.

    The arm: Pinocchio's ABA with viscous friction ``friction`` [N m s/rad] and the external
    torque J^T f(t) of an end-effector force f [N] (world xy). The law reads the true velocity
    (xi = omega_d - qdot: the ``velocity`` estimator). State: q, qdot, c (the law's), W (the
    energy the environment supplied, W' = qdot^T J^T f).
    """
    from scipy.integrate import solve_ivp

    robot, law = setup.robot, setup.controller
    model = robot.model
    data = model.createData()
    n = robot.n
    q0 = setup.q0
    c0, _ = law.continuous_start(q0, np.zeros(n))

    def external(t, q):
        ws = robot.workspace()
        _, J = ws.kinematics(q)
        return J.T @ force(t)

    def rhs(t, x):
        q, qd, c = x[:n], x[n:2 * n], x[2 * n:-1]
        k = law.law_kinematics(t, q, c)
        _, _, _, tau, _, _, dc = law.evaluate(t, q, k, c, lambda w: w - qd)  # true velocity
        te = external(t, q)
        qdd = pin.aba(model, data, q, qd, tau + te - friction * qd)
        return np.concatenate([qd, qdd, dc, [qd @ te]])

    t = np.linspace(0.0, duration, 41)
    sol = solve_ivp(rhs, (0, duration), np.concatenate([q0, np.zeros(n), c0, [0.0]]),
                    method="DOP853", rtol=1e-9, atol=1e-11, t_eval=t)
    assert sol.success
    q, qd, wf, W = sol.y[:n].T, sol.y[n:2 * n].T, sol.y[2 * n], sol.y[-1]
    E = kinetic(robot, q, qd) + 0.5 * law.flywheel_inertia * wf**2
    return E, W


@pytest.mark.parametrize("friction", [0.0, 1.0])
def test_pvfc_is_passive_under_a_disturbance(friction):
    """Supplied energy >= change of the stored (augmented kinetic) energy, at every instant.

    Without friction the two are equal (the law is power-less); with friction the difference is
    the dissipated energy (> 0).
    """
    setup = build(scenario("controller.type=passive", "estimator.type=velocity",
                           "plant.friction_scale=0", "controller.friction=0"))
    robot = setup.robot
    fv = friction * np.asarray(robot.F_v)

    def force(t):
        return np.array([4.0 * math.sin(9.0 * t), 3.0 * math.cos(6.0 * t) - 1.0])

    E, W = _closed_loop(setup, force, fv)
    stored = E - E[0]
    assert np.abs(W).max() > 1e-3  # the environment does work
    assert np.all(W - stored >= -1e-7 * E[0]), (W - stored).min()
    if friction == 0.0:
        np.testing.assert_allclose(stored, W, atol=1e-6 * E[0])
    else:
        assert (W - stored)[-1] > 1e-3  # dissipated


# --- pi: converges without the model --------------------------------------------------------
def test_pi_converges_on_the_paper_arm_without_the_model(monkeypatch):
    """Given gains, the PI law calls no dynamics (M, C, g, RNEA, J') and still converges."""
    scn = scenario("controller.type=pi", "controller.params={Kp: [67.0, 2.5], Ki: [3350.0, 127.0]}",
                   "simulation.mode=sampled", "simulation.duration=3.0")
    setup = build(scn)
    law = setup.controller
    law.reset(setup.q0)  # the start reads nothing of the model either

    def forbidden(*_a, **_k):
        raise AssertionError("the model-free law evaluated the dynamics")

    for name in ("mass", "coriolis", "gravity", "rnea", "jacobian_dot", "forward_dynamics"):
        monkeypatch.setattr(law._ws, name, forbidden)
    res = simulate_setup(setup)
    m = res.metrics
    assert not res.diverged, res.message
    assert m.converged, (m.contour_error_final, m.convergence_time)
    assert m.contour_error_rms < 2e-3 and m.field_error_rms < 0.05 * 0.65


def _urdf_efforts() -> list[float]:
    """The bundled paper arm's <limit effort> per joint, read from its URDF text [N m]."""
    import xml.etree.ElementTree as ET
    from pathlib import Path

    root = ET.parse(Path(__file__).resolve().parents[1] / "robots" / "paper_2link.urdf").getroot()
    return [float(j.find("limit").get("effort")) for j in root.iter("joint")
            if j.get("type") in ("revolute", "continuous")]


@pytest.mark.parametrize("limit", [None, "null", "[2.0, 0.5]"])
def test_the_pi_integral_is_bounded_by_the_effort_limit_by_default(limit):
    """A held arm (q fixed while the field asks to move) winds the integral up: by default its
    torque K_i c stops at the URDF's effort limit (read from the file here, not from pvfc's
    loader); ``null`` lets it grow past it; a number per joint sets the bound."""
    over = [] if limit is None else [f"controller.params.integral_limit={limit}"]
    setup = build(scenario("controller.type=pi", "controller.params.bandwidth=100",
                           "simulation.mode=sampled", *over))
    law = setup.controller
    law.reset(setup.q0)
    T = 1e-3
    for _ in range(4000):  # 4 s held: K_i xi t reaches >> 150 N m on joint 1
        law.step(setup.q0, T)
    integral_torque = np.abs(law.Ki * law.state[: law._own])
    if limit is None:
        bound = np.array(_urdf_efforts())
        assert np.all(integral_torque <= bound * (1 + 1e-12))
        assert np.allclose(integral_torque, bound, rtol=1e-9)  # held at the bound, not below
    elif limit == "null":
        assert np.any(integral_torque > np.array(_urdf_efforts()))
    else:
        assert np.allclose(integral_torque, [2.0, 0.5], rtol=1e-9)


def test_pvfc_controllers_lists_every_law(capsys):
    import json

    from pvfc.cli import main

    assert main(["controllers"]) == 0
    text = capsys.readouterr().out
    for name in ("paper (default)", "passive:", "pi:", "tracking:"):
        assert name in text
    assert "params.integral_limit [N m] = 'effort'" in text
    assert main(["controllers", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert list(info) == ["paper", "passive", "pi", "tracking"]
    assert info["pi"]["params"]["integral_limit"]["default"] == "effort"
    assert info["tracking"]["params"]["variant"]["choices"] == ["computed_torque", "pd_plus"]


# --- tracking: follows its timed reference --------------------------------------------------
@pytest.mark.parametrize("variant", ["computed_torque", "pd_plus"])
def test_tracking_follows_its_timed_reference_on_a_free_run(variant):
    """The reference in closed form on the paper's circle; after 1 s the tip is on it (< 1 mm)."""
    scn = scenario("controller.type=tracking", f"controller.params.variant={variant}",
                   "simulation.mode=sampled", "simulation.duration=2.0")
    setup = build(scn)
    res = simulate_setup(setup)
    assert not res.diverged, res.message
    field = setup.field
    c, r, v0 = np.array([0.26, 0.0]), 0.085, 0.65
    y0 = setup.robot.h(setup.q0)
    phi0 = math.atan2(y0[1] - c[1], y0[0] - c[0])
    p0 = c + r * np.array([math.cos(phi0), math.sin(phi0)])
    tangent = np.array([-math.sin(phi0), math.cos(phi0)])
    sense = math.copysign(1.0, field.velocity(p0) @ tangent)
    phi = phi0 + sense * v0 * res.t / r
    ref = c + r * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    err = np.linalg.norm(res.y - ref, axis=1)
    late = res.t >= 1.0
    assert err[late].max() < 1e-3, err[late].max()
    # it moves at the nominal speed, along the curve
    assert np.median(np.linalg.norm(res.ydot[late], axis=1)) == pytest.approx(v0, rel=0.01)
    assert res.metrics.contour_error_rms < 1e-3


def test_the_reference_runs_at_the_nominal_speed_from_the_nearest_point():
    from pvfc.controllers import CurveReference

    setup = build(scenario())
    y0 = setup.robot.h(setup.q0)
    ref = CurveReference(setup.field, y0, 0.65)
    pts = setup.field.curve_points(4096)
    start = ref.at(0.0)[0]
    assert np.linalg.norm(start - y0) == pytest.approx(np.linalg.norm(pts - y0, axis=1).min(),
                                                       abs=1e-6)
    for t in np.linspace(0.0, 2.0, 17):
        y, yd, ydd = ref.at(t)
        assert abs(np.linalg.norm(y - [0.26, 0.0]) - 0.085) < 1e-9
        assert np.linalg.norm(yd) == pytest.approx(0.65, rel=1e-5)
        assert np.linalg.norm(ydd) == pytest.approx(0.65**2 / 0.085, rel=1e-3)
    # the derivatives are those of y_r: central differences
    h = 1e-5
    for t in (0.1, 0.77):
        yp, ym = ref.at(t + h)[0], ref.at(t - h)[0]
        np.testing.assert_allclose((yp - ym) / (2 * h), ref.at(t)[1], rtol=1e-6, atol=1e-8)
        dp, dm = ref.at(t + h)[1], ref.at(t - h)[1]
        np.testing.assert_allclose((dp - dm) / (2 * h), ref.at(t)[2], rtol=1e-4, atol=1e-6)


# --- every law in both modes, behind the safety layer ----------------------------------------
@pytest.mark.parametrize("law", ["passive", "pi", "tracking"])
def test_every_law_runs_sampled_with_the_filter_and_the_safety_layer(law):
    out = run(scenario(f"controller.type={law}", "simulation.mode=sampled",
                       "simulation.duration=0.6", "safety.enabled=true"))
    assert not out.result.diverged, out.result.message
    s = out.summary
    assert s["controller"]["type"] == law and s["controller"]["params"]
    assert s["field_error_rms"] < s["field_error_initial"]
    assert s["safety"] is not None


def test_the_paper_law_is_unchanged_by_the_registry():
    """controller.type: paper builds the paper's controller itself (compiled step and all)."""
    from pvfc.controller import VelocityFieldController
    from pvfc.runner import controller_summary

    setup = build(scenario())
    assert type(setup.controller) is VelocityFieldController
    assert controller_summary(setup.controller) == {"type": "paper", "params": {}}


# --- the study's smoke size -------------------------------------------------------------------
def test_the_baselines_study_runs_its_protocol_at_tiny_size(tmp_path):
    """bench_baselines.py --tiny: tuning, every controller, nominal and blocked, the plot."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out, png = tmp_path / "b.json", tmp_path / "b.png"
    proc = subprocess.run([sys.executable, str(root / "benchmarks" / "bench_baselines.py"),
                           "--tiny", "--json", str(out), "--png", str(png)],
                          capture_output=True, text=True, cwd=root, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["benchmark"] == "baselines" and data["tiny"] is True
    labels = {"paper", "passive", "pi", "ct", "pd+"}
    assert set(data["chosen"]["paper_2link"]) == labels
    rows = data["rows"]
    assert {r["controller"] for r in rows} == labels
    assert {r["condition"] for r in rows} == {"nominal", "blocked"}
    for r in rows:
        assert math.isfinite(r["contour_mm"]) and r["tau_peak"] > 0
        if r["condition"] == "blocked":
            assert r["excursion_mm"] is not None and r["rel_tau_peak"] is not None
    assert png.stat().st_size > 10_000 and data["findings"]
    # the blocked tip was held: the anchor's window shows in the timed tracker's lag
    assert next(r for r in rows if r["controller"] == "ct" and r["condition"] == "blocked"
                )["lag_mm"] > 10.0

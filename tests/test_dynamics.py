"""Issue 28: friction and armature in the model, Coulomb compensation, identified dynamics.

Oracles: closed forms (M with armature = M + diag(I_a), RNEA + I_a q''), MuJoCo (an engine that
shares no code with Pinocchio's regressor) and plants with known parameters.
"""

from __future__ import annotations

import numpy as np
import pytest

from pvfc import fields
from pvfc.config import load_scenario
from pvfc.controller import VelocityFieldController
from pvfc.estimators import PositionFilter
from pvfc.robot import load_robot
from pvfc.runner import build, run
from tests.conftest import robot

QUIET = ["output.plots=false", "output.animation=false", "simulation.mode=sampled"]


# --- 1. friction and armature in the model ------------------------------------------------
def _urdf_with_friction(tmp_path, friction: str):
    from pvfc._resources import data_dir

    text = (data_dir("robots") / "paper_2link.urdf").read_text()
    text = text.replace('friction="0.0"', f'friction="{friction}"')
    p = tmp_path / "arm.urdf"
    p.write_text(text)
    return p


def test_the_urdf_coulomb_friction_is_read_by_default(tmp_path):
    """<dynamics friction> is F_c unless overridden (before issue 28 it was ignored: F_c = 0)."""
    from pvfc.robot.urdf import read_urdf

    r = load_robot(urdf=_urdf_with_friction(tmp_path, "0.25"))
    np.testing.assert_array_equal(r.F_c, [0.25, 0.25])
    np.testing.assert_array_equal(r.F_v, [0.2741, 0.1713])  # damping beside it, as before
    assert not np.any(load_robot(urdf=r.urdf_path, friction_coulomb=0.0).F_c)
    x = robot("xarm7")  # the catalog's xArm7 declares friction in its URDF
    info = read_urdf(x.urdf_path)
    np.testing.assert_array_equal(x.F_c, [info.joints[j].friction for j in x.joint_names])
    assert np.all(x.F_c > 0)


def test_armature_enters_mass_rnea_and_aba_alike():
    """M_a = M + diag(I_a), rnea_a = rnea + I_a q'', aba_a inverts rnea_a (Pinocchio's
    model.armature); the controller's feedforward gains I_a omega_d*'."""
    base = robot("panda")
    Ia = np.linspace(0.05, 0.3, base.n)
    r = load_robot("panda", armature=Ia)
    np.testing.assert_array_equal(r.armature, Ia)
    np.testing.assert_array_equal(base.armature, np.zeros(base.n))
    rng = np.random.default_rng(28)
    for _ in range(5):
        q = base.random_q(rng)
        w, a = rng.normal(size=(2, base.n))
        np.testing.assert_allclose(r.mass(q), base.mass(q) + np.diag(Ia), atol=1e-12)
        tau = r.rnea(q, w, a)
        np.testing.assert_allclose(tau, base.rnea(q, w, a) + Ia * a, atol=1e-10)
        np.testing.assert_allclose(r.forward_dynamics(q, w, tau), a, atol=1e-9)
    # with_dynamics: the same model as the loader's
    r2 = base.with_dynamics(armature=Ia)
    q = base.q_ref
    np.testing.assert_allclose(r2.mass(q), r.mass(q), atol=1e-14)
    field = fields.make({"type": "circle3d", "center": [0.4, 0.0, 0.5], "radius": 0.05,
                         "normal": [0, 0, 1]})
    ff = [VelocityFieldController(rb, field, PositionFilter(base.n), coulomb=0.0)
          for rb in (base, r)]
    c0, c1 = ff
    k = c1.resolve(q.copy())
    acc = c1.desired_acceleration(q, k)
    np.testing.assert_allclose(c1.feedforward(q) - c0.feedforward(q), Ia * acc, atol=1e-9)


def test_the_plant_takes_its_own_armature_and_mismatch():
    """plant.armature (absolute) and plant.mismatch.armature (random, seeded) change the plant
    only; the controller's robot keeps the model's."""
    scn = load_scenario(None, [*QUIET, "simulation.duration=0.01", "robot.armature=[0.01, 0.02]",
                               "plant.armature=[0.05, 0.03]"])
    s = build(scn)
    np.testing.assert_array_equal(s.robot.armature, [0.01, 0.02])
    np.testing.assert_array_equal(s.plant.robot.armature, [0.05, 0.03])
    np.testing.assert_array_equal(s.controller.robot.armature, [0.01, 0.02])
    over = [*QUIET, "simulation.duration=0.01", "robot.armature=[0.1, 0.1]",
            "plant.mismatch.armature=0.3", "plant.mismatch.seed=4"]
    a1 = build(load_scenario(None, over)).plant.robot.armature
    a2 = build(load_scenario(None, over)).plant.robot.armature
    np.testing.assert_array_equal(a1, a2)
    assert np.all(np.abs(a1 / 0.1 - 1.0) <= 0.3) and not np.allclose(a1, 0.1)


def test_mujoco_plant_carries_armature_damping_and_frictionloss():
    """The MuJoCo plant's joints hold the plant robot's armature, F_v (damping) and F_c
    (frictionloss), mapped by name."""
    mujoco = pytest.importorskip("mujoco")
    from pvfc.sim.plant_mujoco import MujocoPlant

    r = robot("panda").with_dynamics(armature=np.linspace(0.1, 0.2, 7),
                                     F_c=np.linspace(0.2, 0.8, 7))
    mp = MujocoPlant(r)
    m = mp.model
    for i, name in enumerate(r.joint_names):
        dof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]
        assert m.dof_armature[dof] == pytest.approx(r.armature[i])
        assert m.dof_damping[dof] == pytest.approx(r.F_v[i])
        assert m.dof_frictionloss[dof] == pytest.approx(r.F_c[i])


# --- 2. Coulomb compensation from omega_d -------------------------------------------------
def _circle_controller(rb, **kw):
    field = fields.make({"type": "circle3d", "center": [0.45, 0.0, 0.45], "radius": 0.08,
                         "normal": [0, 0, 1]})
    return VelocityFieldController(rb, field, PositionFilter(rb.n, A=300.0), **kw)


def test_coulomb_compensation_is_f_c_tanh_omega_d_over_eps_in_numpy_and_kernel():
    """tau(with) - tau(without) = F_c tanh(omega_d / eps) on the NumPy path; the compiled step
    agrees with the NumPy reference to 1e-12 relative (the same formulas in another order)."""
    from pvfc import kernels

    r = robot("panda").with_dynamics(F_c=np.linspace(0.2, 1.2, 7))
    rng = np.random.default_rng(3)
    q0 = r.q_ref.copy()
    qs = [q0 + 1e-3 * k * rng.normal(size=r.n) for k in range(1, 30)]
    runs = {}
    for name, kw, jit in (("numpy", {}, False), ("kernel", {}, True),
                          ("off", {"coulomb": 0.0}, False)):
        c = _circle_controller(r, coulomb_smoothing=0.05, **kw)
        c.reset(q0)
        if not jit:
            c._compiled = None
        elif kernels.jit_enabled():
            assert c._compiled is not None  # the compensation has its kernel stage
        runs[name] = [c.step(q, 1e-3) for q in qs]
    for a, b, off in zip(runs["numpy"], runs["kernel"], runs["off"], strict=True):
        scale = max(1.0, float(np.max(np.abs(a.tau))))
        assert np.max(np.abs(a.tau - b.tau)) <= 1e-12 * scale
        np.testing.assert_allclose(a.tau - off.tau, r.F_c * np.tanh(a.omega_d / 0.05),
                                   atol=1e-12 * scale)


@pytest.mark.parametrize("plant", ["pinocchio", "mujoco"])
def test_coulomb_compensation_cuts_the_contour_error(plant):
    """The paper's arm with Coulomb friction (0.6, 0.3) N m in model and plant: with the
    compensation the contour error RMS over the last half is < 1/5 of the run without it
    (measured: 0.28 vs 3.4 mm on Pinocchio, 0.13 vs 3.2 mm on MuJoCo's friction loss)."""
    if plant == "mujoco":
        pytest.importorskip("mujoco")
    base = [*QUIET, "simulation.duration=2.0", "robot.friction_coulomb=[0.6, 0.3]",
            f"simulation.plant={plant}"]
    on = run(load_scenario(None, base)).result.metrics.contour_error_rms
    off = run(load_scenario(None, [*base, "controller.coulomb=0"])).result.metrics
    assert on < 0.2 * off.contour_error_rms, (on, off.contour_error_rms)

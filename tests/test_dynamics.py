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


def test_the_coulomb_friction_is_set_by_the_scenario(tmp_path):
    """robot.friction_coulomb sets F_c beside the URDF's damping; the URDF's <dynamics friction>
    is parsed but not applied by default (item 4, gains above the friction, is not in yet)."""
    from pvfc.robot.urdf import read_urdf

    path = _urdf_with_friction(tmp_path, "0.25")
    assert read_urdf(path).joints["joint1"].friction == 0.25
    r = load_robot(urdf=path)
    assert not np.any(r.F_c)
    np.testing.assert_array_equal(load_robot(urdf=path, friction_coulomb=0.25).F_c, [0.25] * 2)
    np.testing.assert_array_equal(r.F_v, [0.2741, 0.1713])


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
    ff = [VelocityFieldController(rb, field, PositionFilter(base.n), Kv=5.0, coulomb=0.0)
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
    return VelocityFieldController(rb, field, PositionFilter(rb.n, A=300.0), Kv=5.0, **kw)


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


# --- 3. identification ------------------------------------------------------------------------
#: FR3-like drive parameters (MuJoCo Menagerie's FR3: joints 1-4, then 5, 6, 7)
FR3_ARMATURE = [0.195] * 4 + [0.074] * 3
FR3_COULOMB = [1.137] * 4 + [0.763, 0.44, 0.248]
PANDA = "panda_circle3d.yaml"


def _scenario_path(name):
    from pvfc._resources import data_dir

    return data_dir("fields") / name


def test_the_regressor_with_drive_columns_equals_mujoco_inverse_dynamics():
    """The oracle is MuJoCo's mj_inverse (no code shared with Pinocchio's regressor): at random
    states, [Y | diag(q'') | diag(q') | .] theta = qfrc_inverse with the plant's armature and
    damping (friction loss off: mj_inverse's constraint force is not a function of the state)."""
    mujoco = pytest.importorskip("mujoco")
    from pvfc.identify.fit import prior_parameters, regressor
    from pvfc.sim.plant_mujoco import MujocoPlant

    r = robot("panda").with_dynamics(armature=FR3_ARMATURE, F_v=np.linspace(0.1, 0.3, 7))
    mp = MujocoPlant(r, friction_coulomb=0.0)
    m, d = mp.model, mp.data
    rng = np.random.default_rng(8)
    q, qd, qdd = r.random_q(rng)[None], rng.normal(size=(1, 7)), rng.normal(size=(1, 7))
    theta = prior_parameters(r)
    for _ in range(5):
        q, qd, qdd = r.random_q(rng)[None], rng.normal(size=(1, 7)), 3 * rng.normal(size=(1, 7))
        d.qpos[mp._qadr], d.qvel[mp._vadr], d.qacc[mp._vadr] = q[0], qd[0], qdd[0]
        mujoco.mj_inverse(m, d)
        oracle = d.qfrc_inverse[mp._vadr]
        got = regressor(r, q, qd, qdd) @ theta
        assert np.max(np.abs(got - oracle)) <= 1e-8 * max(1.0, np.max(np.abs(oracle)))


@pytest.fixture(scope="module")
def fr3_like(tmp_path_factory):
    """`pvfc identify --params drive` on the MuJoCo Panda with FR3-like armature and Coulomb
    friction set in the plant only (5 s at 1 kHz)."""
    pytest.importorskip("mujoco")
    from pvfc.cli import main

    out = tmp_path_factory.mktemp("fr3") / "id"
    code = main(["identify", str(_scenario_path(PANDA)), "--out", str(out), "--params", "drive",
                 "--duration", "5", "--set", "simulation.plant=mujoco",
                 "--set", f"plant.armature={FR3_ARMATURE}",
                 "--set", f"plant.friction_coulomb={FR3_COULOMB}"])
    return code, out


def test_identify_recovers_fr3_like_armature_and_coulomb_on_mujoco(fr3_like):
    """Acceptance: armature and Coulomb friction within 10 % (measured: 0.1 %), the Panda's
    viscous 0.003 N m s/rad within 0.002; exit 0, the three files written."""
    import yaml

    code, out = fr3_like
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["dynamics.yaml", "excitation.npz",
                                                      "identify.json"]
    doc = yaml.safe_load((out / "dynamics.yaml").read_text())
    assert doc["format"] == "pvfc-dynamics-1" and doc["parameters"] == "drive"
    r = robot("panda")
    a = np.array([doc["joints"][j]["armature"]["value"] for j in r.joint_names])
    c = np.array([doc["joints"][j]["coulomb"]["value"] for j in r.joint_names])
    v = np.array([doc["joints"][j]["viscous"]["value"] for j in r.joint_names])
    np.testing.assert_allclose(a, FR3_ARMATURE, rtol=0.10)
    np.testing.assert_allclose(c, FR3_COULOMB, rtol=0.10)
    np.testing.assert_allclose(v, 0.003, atol=0.002)
    se = [doc["joints"][j]["coulomb"]["std_error"] for j in r.joint_names]
    assert all(s is not None and 0 < s < 0.05 for s in se)
    assert 1.0 <= doc["condition_number"] < 1e3
    assert doc["coulomb_smoothing"] == pytest.approx(0.001)  # MuJoCo's friction is a sign


def test_the_identified_model_brings_the_contour_error_back(fr3_like):
    """Acceptance: on the MuJoCo plant with the FR3-like drive in the plant only, the Panda
    circle's contour error RMS (last half) with robot.dynamics = the identified file is within
    1.5x of the run without mismatch (measured 0.95x; 15 mm with the mismatch unidentified)."""
    _, out = fr3_like
    base = [*QUIET, "simulation.plant=mujoco", "simulation.duration=3.0"]
    plant = [f"plant.armature={FR3_ARMATURE}", f"plant.friction_coulomb={FR3_COULOMB}"]
    path = _scenario_path(PANDA)
    nominal = run(load_scenario(path, base)).result.metrics.contour_error_rms
    ident = run(load_scenario(path, [*base, *plant, f"robot.dynamics={out / 'dynamics.yaml'}"]))
    assert ident.result.metrics.contour_error_rms <= 1.5 * nominal, (
        ident.result.metrics.contour_error_rms, nominal)
    setup = build(load_scenario(path, [*base, *plant, f"robot.dynamics={out / 'dynamics.yaml'}"]))
    np.testing.assert_allclose(setup.controller.robot.armature, FR3_ARMATURE, rtol=0.1)
    np.testing.assert_array_equal(setup.plant.robot.armature, FR3_ARMATURE)  # the truth
    assert setup.controller.coulomb_smoothing == pytest.approx(0.001)


def test_identify_all_on_the_paper_arm_names_the_structural_parameters(tmp_path):
    """--params all on the 2-link arm (Pinocchio plant, plant-only armature and Coulomb): joint
    2's armature and both Coulomb levels within 10 %; joint 1's armature is named structural
    (it only appears beside link 1's inertia about the same axis); the fitted model is
    physical and reads back."""
    from pvfc.cli import main

    code = main(["identify", str(_scenario_path("paper_circle.yaml")), "--out",
                 str(tmp_path / "id"), "--duration", "4",
                 "--set", "plant.armature=[0.05, 0.02]",
                 "--set", "plant.friction_coulomb=[0.6, 0.3]"])
    assert code == 0
    import yaml

    doc = yaml.safe_load((tmp_path / "id" / "dynamics.yaml").read_text())
    assert "joint1.armature" in doc["unidentifiable"]["structural"]
    assert "link1.m" in doc["unidentifiable"]["structural"]
    assert doc["joints"]["joint1"]["armature"]["std_error"] is None
    assert doc["joints"]["joint2"]["armature"]["value"] == pytest.approx(0.02, rel=0.1)
    for j, fc in (("joint1", 0.6), ("joint2", 0.3)):
        assert doc["joints"][j]["coulomb"]["value"] == pytest.approx(fc, rel=0.1)
    r = load_robot("paper", dynamics=tmp_path / "id" / "dynamics.yaml")
    # the structurally combined sum I_zz,1 + I_a,1 is what the data fixes: M(q) is right
    truth = robot("paper").with_dynamics(armature=[0.05, 0.02])
    for q in ([0.3, 0.4], [1.0, -0.7]):
        np.testing.assert_allclose(r.mass(np.array(q)), truth.mass(np.array(q)), rtol=0.02,
                                   atol=2e-3)


def test_an_unexcited_joint_is_named_and_exit_3(tmp_path, capsys, monkeypatch):
    """An excitation that leaves joint 2 still: its armature, viscous and Coulomb friction are
    not identified: exit 3 naming them, dynamics.yaml written with the model's values there."""
    import yaml

    from pvfc.cli import main
    from pvfc.identify import excitation

    init = excitation.MultiSine.__init__

    def frozen(self, *a, **k):
        init(self, *a, **k)
        self.scale = self.scale * np.array([1.0, 0.0])

    monkeypatch.setattr(excitation.MultiSine, "__init__", frozen)
    code = main(["identify", str(_scenario_path("paper_circle.yaml")), "--out",
                 str(tmp_path / "id"), "--params", "drive", "--duration", "2"])
    err = capsys.readouterr().err
    assert code == 3, err
    assert err.count("\n") == 1 and "ill-conditioned" in err
    for name in ("joint2.armature", "joint2.viscous", "joint2.coulomb"):
        assert name in err
    assert "joint1" not in err
    doc = yaml.safe_load((tmp_path / "id" / "dynamics.yaml").read_text())
    assert doc["joints"]["joint2"]["viscous"]["value"] == pytest.approx(0.1713)  # the prior
    assert doc["joints"]["joint2"]["viscous"]["std_error"] is None
    assert set(doc["unidentifiable"]["unexcited"]) == {"joint2.armature", "joint2.viscous",
                                                        "joint2.coulomb"}


def test_the_excitation_stays_within_limits():
    """The multi-sine reference: within POSITION_FRACTION of each range around its centre,
    VELOCITY_FRACTION of the speed limits, at rest at both ends; the model's torque along it
    within TORQUE_FRACTION of the effort limits."""
    from pvfc.identify import excitation as ex

    r = robot("panda")
    ref = ex.MultiSine(r, r.q_ref, 5.0, seed=3)
    t = np.linspace(0, 5.0, 2001)
    q, qd, qdd = ref.at(t)
    assert np.all(q >= r.position_lower) and np.all(q <= r.position_upper)
    assert np.all(np.abs(qd) <= ex.VELOCITY_FRACTION * r.velocity_limit + 1e-9)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(q[0], ref.centre, atol=1e-12)
    tau = np.array([r.rnea(q[k], qd[k], qdd[k]) for k in range(0, len(t), 10)])
    assert np.all(np.abs(tau) <= ex.TORQUE_FRACTION * r.effort_limit * 1.05)
    # the derivatives are the derivatives (finite differences, central, step 1e-4 s)
    h = 1e-4
    for tk in (0.3, 1.7, 4.8):
        qp, qm = ref.at(np.array([tk + h]))[0], ref.at(np.array([tk - h]))[0]
        np.testing.assert_allclose((qp - qm) / (2 * h), ref.at(np.array([tk]))[1], atol=1e-6)
        vp, vm = ref.at(np.array([tk + h]))[1], ref.at(np.array([tk - h]))[1]
        np.testing.assert_allclose((vp - vm) / (2 * h), ref.at(np.array([tk]))[2], atol=1e-5)


def test_a_derived_robot_pickles_with_its_derivations(tmp_path):
    """Item 5 (sweeps on Dask pickle robots): a robot made by with_dynamics, with_payload or
    with_model comes back from a pickle with the same armature, friction, smoothing, inertias
    and payload (before, the pickle reloaded the URDF's robot: armature 0, F_c 0). Oracle: the
    original object's own mass matrix, RNEA and friction, compared at random states."""
    import pickle

    base = robot("panda")
    rng = np.random.default_rng(5)
    inertias = np.array([base.model.inertias[i + 1].toDynamicParameters()
                         for i in range(base.n)]) * 1.1
    derived = (base.with_dynamics(armature=FR3_ARMATURE, F_c=FR3_COULOMB, F_v=0.2,
                                  coulomb_smoothing=0.003, inertias=inertias)
               .with_payload(0.7, (0.0, 0.0, 0.05)))
    model = derived.model.copy()
    model.inertias[3] = model.inertias[3] + model.inertias[3]
    derived = derived.with_model(model, "panda+2x3")
    back = pickle.loads(pickle.dumps(derived))
    assert back.name == derived.name
    np.testing.assert_array_equal(back.armature, FR3_ARMATURE)
    np.testing.assert_array_equal(back.F_c, FR3_COULOMB)
    np.testing.assert_array_equal(back.F_v, [0.2] * base.n)
    assert back.coulomb_smoothing == 0.003
    for _ in range(3):
        q = base.random_q(rng)
        w, a = rng.normal(size=(2, base.n))
        np.testing.assert_allclose(back.mass(q), derived.mass(q), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(back.rnea(q, w, a), derived.rnea(q, w, a), rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(back.friction_torque(w), derived.friction_torque(w))
    assert not np.allclose(back.mass(q), base.mass(q))
    # a loaded robot still pickles as its load arguments (no derivation)
    assert pickle.loads(pickle.dumps(base)).armature.tolist() == [0.0] * base.n
    # an identified file applied at load travels as the load argument robot.dynamics
    r = load_robot("panda", armature=FR3_ARMATURE)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(r)).armature, FR3_ARMATURE)


def test_identify_through_a_driver_that_adds_its_own_gravity(tmp_path):
    """Item 3 on a robot (`pvfc identify --franka`'s path, on the fake driver: pvfc's own plant
    behind the driver protocol, adding its g(q) like a Franka): the excitation runs behind the
    hardware profile from the measured posture, the regressor's torque is the command plus the
    robot's gravity (Driver.robot_gravity), and the FR3-like armature and Coulomb friction of
    the plant (the oracle: the values the fake was built with) come back within 10 %."""
    from pvfc.drivers.fake import FakeDriver
    from pvfc.identify import identify
    from pvfc.identify.dynfile import read_dynamics

    # compute_stop 10 s: a machine shared by other work stalls a step now and then (as in
    # tests/test_drivers.py); the fake has no real-time clock
    scn = load_scenario(_scenario_path(PANDA), [*QUIET, "driver.profile.compute_stop=10.0"])
    truth = robot("panda").with_dynamics(armature=FR3_ARMATURE, F_c=FR3_COULOMB)
    q0 = np.array(scn.robot.q0) + 0.05
    fake = FakeDriver(truth, q0)
    asked = []
    out = tmp_path / "ident"
    outcome = identify(scn, out, duration=3.0, mode="drive", driver=fake,
                       confirm=lambda question: asked.append(question) or True)
    assert asked and "moves by itself" in asked[0]
    rep = outcome.report
    assert rep["plant"] == "fake" and rep["driver"]["gravity"] == "robot"
    assert rep["driver"]["stop_reason"] == "" and rep["driver"]["fault"] == ""
    assert fake.calls[-2:] == ["finish", "stop"] or "finish" in fake.calls
    assert np.allclose(fake.sent[0], 0.0)  # the profile's first command: zero torque
    rec = outcome.recording
    np.testing.assert_allclose(rec.q[0], q0, atol=1e-9)  # centred at the measured posture
    dyn = read_dynamics(out / "dynamics.yaml", robot("panda"))
    np.testing.assert_allclose(dyn.armature, FR3_ARMATURE, rtol=0.10)
    np.testing.assert_allclose(dyn.F_c, FR3_COULOMB, rtol=0.10)
    # refused when not confirmed: nothing moved, nothing written
    fake2 = FakeDriver(truth, q0)
    from pvfc.drivers.base import DriverError

    with pytest.raises(DriverError, match="not confirmed"):
        identify(scn, tmp_path / "no", duration=3.0, mode="drive", driver=fake2,
                 confirm=lambda question: False)
    assert "start" not in fake2.calls and not (tmp_path / "no").exists()


def test_identify_franka_refuses_a_bad_address_before_anything(tmp_path, capsys):
    """`pvfc identify --franka not-an-ip`: exit 2, one line, the output folder not made."""
    from pvfc.cli import main

    path = str(_scenario_path(PANDA))
    out = tmp_path / "o"
    assert main(["identify", path, "--franka", "not-an-ip", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not an IP address" in err[0]
    assert not out.exists()

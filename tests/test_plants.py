"""Issue 15: the plant protocol, the MuJoCo plant, model error and process forces."""

from __future__ import annotations

import numpy as np
import pytest

from pvfc.config import load_scenario
from pvfc.exceptions import ConfigError, UncontrollableModelError
from pvfc.runner import build, run
from pvfc.sim.mismatch import mismatched_robot, moving_links
from pvfc.sim.plant import Plant
from tests.conftest import robot

mujoco = pytest.importorskip("mujoco")
from pvfc.sim.plant_mujoco import MujocoPlant, mujoco_urdf  # noqa: E402

QUIET = ["output.plots=false", "output.animation=false", "simulation.mode=sampled"]


@pytest.mark.parametrize("armature", [False, True])
@pytest.mark.parametrize("name", ["paper_2link", "panda", "kinova", "z1"])
def test_mujoco_one_step_acceleration_equals_pinocchio_aba_with_friction(name, armature):
    """Random (q, qdot, tau): MuJoCo's qacc = ABA(q, qdot, tau - F_v qdot) to 1e-9 (relative to
    the acceleration's size). Panda and z1 lock fingers / a gripper (fixed at pvfc's position),
    kinova has continuous joints (angles, not cos/sin), all mapped by joint name. With armature
    (issue 28: Pinocchio's model.armature in ABA, MuJoCo's joint armature) they still agree.
    Coulomb friction is off here (z1's URDF declares some): MuJoCo's friction loss is a
    constraint, not pvfc's tanh (tests/test_dynamics.py compares it)."""
    r = robot(name)
    assert np.any(r.F_v > 0) or name == "kinova"
    if armature:
        r = r.with_dynamics(armature=np.linspace(0.05, 0.2, r.n))
    p, mp = Plant(r, friction_coulomb=0.0), MujocoPlant(r, friction_coulomb=0.0)
    rng = np.random.default_rng(15)
    for _ in range(10):
        q = r.random_q(rng)
        if r.continuous.any():
            q[r.continuous] = rng.uniform(-6.0, 6.0, int(r.continuous.sum()))  # beyond +-pi
        qd = rng.uniform(-2.0, 2.0, r.n)
        tau = rng.uniform(-10.0, 10.0, r.n)
        a, b = p.acceleration(q, qd, tau), mp.acceleration(q, qd, tau)
        assert np.max(np.abs(a - b)) <= 1e-9 * max(1.0, np.max(np.abs(a)))


def test_mujoco_model_is_prepared_from_the_urdf():
    """No geometry, fingers fixed, one MuJoCo dof per pvfc joint; the map is by name."""
    r = robot("panda")
    text = mujoco_urdf(r)
    assert "<collision" not in text and "<visual" not in text and "package://" not in text
    mp = MujocoPlant(r)
    m = mp.model
    assert m.nv == r.n and m.ngeom == 0
    for i, name in enumerate(r.joint_names):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert mp._vadr[i] == m.jnt_dofadr[jid]
        assert m.dof_damping[m.jnt_dofadr[jid]] == r.F_v[i]
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert not np.any(m.jnt_limited)


def _pair(scenario, *extra):
    out = {}
    for eng in ("pinocchio", "mujoco"):
        o = run(load_scenario(scenario, [*QUIET, f"simulation.plant={eng}", *extra]))
        assert not o.result.diverged and o.summary["plant"] == eng
        out[eng] = o.result.metrics
    return out


@pytest.mark.parametrize("scenario", [None, "panda_circle3d.yaml", "kinova_circle3d.yaml",
                                      "z1_ellipse3d.yaml"])
def test_closed_loop_on_mujoco_matches_pinocchio_within_2_percent(scenario):
    from pvfc._resources import data_dir

    path = None if scenario is None else data_dir("fields") / scenario
    # Coulomb friction off (z1's URDF declares some, read since issue 28): MuJoCo's friction
    # loss is a soft constraint, pvfc's plant a tanh; they are compared in test_dynamics.py
    m = _pair(path, "simulation.duration=1.0", "robot.friction_coulomb=0")
    for key in ("contour_error_rms", "field_error_rms"):
        a, b = getattr(m["pinocchio"], key), getattr(m["mujoco"], key)
        assert abs(a - b) <= 0.02 * a, key


def test_controller_sees_only_encoder_positions():
    """On MuJoCo the controller's step works from the sensor's reading alone: every q it is
    given is a quantized encoder reading of the plant's state, and withholding the velocity the
    loop offers (read only by the ideal ``velocity`` reference) changes no torque, bit for bit."""
    from pvfc.runner import simulate_setup

    scn = load_scenario(None, [*QUIET, "simulation.plant=mujoco", "sensor.encoder_counts=4096",
                               "simulation.duration=0.05"])
    ref = simulate_setup(build(scn))
    setup = build(scn)
    seen = []
    step = setup.controller.step

    def spy(q, dt, qdot=None):
        seen.append(q.copy())
        return step(q, dt, None)  # positions only

    setup.controller.step = spy
    res = simulate_setup(setup)
    # the spied step runs the general loop, ref the fused period: equal by construction
    # (tests/test_fused_loop.py says why)
    assert np.array_equal(res.tau, ref.tau) and np.array_equal(res.q, ref.q)
    lsb = setup.sensor.resolution
    assert len(seen) == 50
    for q, q_true in zip(seen, res.q[1:], strict=True):
        assert np.allclose(q / lsb, np.round(q / lsb), rtol=0, atol=1e-6)  # whole counts
        assert np.all(np.abs(q - q_true) <= lsb)  # the reading of the plant's state


def test_continuous_mode_is_refused_for_mujoco():
    with pytest.raises(ConfigError, match="simulation.plant"):
        build(load_scenario(None, ["simulation.plant=mujoco", "simulation.mode=continuous"]))


# ------------------------------------------------------------------------------ mismatch
def test_nominal_mismatch_factors_reproduce_the_exact_model_bit_for_bit():
    base = [*QUIET, "simulation.duration=0.5"]
    a = run(load_scenario(None, base)).result
    b = run(load_scenario(None, [*base, 'plant.mismatch.mass={"*": 0.0}',
                                 'plant.mismatch.inertia={"*": 0.0}',
                                 'plant.mismatch.com={"*": [0, 0, 0]}',
                                 "plant.friction_scale=1.0"])).result
    # equal by construction: factors of exactly 1 and offsets of exactly 0 leave every
    # parameter, so every operation of the run, unchanged
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)


def test_doubling_every_mass_and_inertia_doubles_M_and_g_exactly():
    r = robot("panda")
    r2 = mismatched_robot(r, mass={"*": 1.0})
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = r.random_q(rng)
        assert np.array_equal(r2.mass(q), 2.0 * r.mass(q))
        assert np.array_equal(r2.gravity(q), 2.0 * r.gravity(q))


def test_inertia_and_com_errors_change_what_they_name():
    r = robot("paper_2link")
    links = moving_links(r)
    assert links == ["link1", "link2"]
    r_i = mismatched_robot(r, inertia={"link2": 0.5})
    q = np.array([0.3, 0.7])
    assert np.array_equal(r_i.gravity(q), r.gravity(q))  # mass and com kept
    dM = r_i.mass(q) - r.mass(q)
    I2 = float(np.asarray(r.model.inertias[2].inertia)[1, 1])  # about the joint axis
    assert dM == pytest.approx(np.full((2, 2), 0.5 * I2), rel=1e-12)
    r_c = mismatched_robot(r, com={"link1": [0.0, 0.0, -0.01]})  # 1 cm further down link 1
    m1 = float(r.model.inertias[1].mass)
    # g1 changes by m1 * 9.81 * 0.01 * sin(q1) (link 1's centre of mass moved along the link)
    assert r_c.gravity(q)[0] - r.gravity(q)[0] == pytest.approx(m1 * 9.81 * 0.01 * np.sin(q[0]),
                                                                rel=1e-9)


def test_random_mismatch_is_seeded_and_bounded():
    r = robot("panda")
    a = mismatched_robot(r, mass=0.1, seed=4)
    b = mismatched_robot(r, mass=0.1, seed=4)
    c = mismatched_robot(r, mass=0.1, seed=5)
    ma = [a.model.inertias[j].mass for j in range(1, r.n + 1)]
    assert ma == [b.model.inertias[j].mass for j in range(1, r.n + 1)]
    assert ma != [c.model.inertias[j].mass for j in range(1, r.n + 1)]
    for j in range(1, r.n + 1):
        ratio = a.model.inertias[j].mass / r.model.inertias[j].mass
        assert 0.9 <= ratio <= 1.1


def test_bad_mismatch_is_a_typed_error():
    with pytest.raises(ConfigError, match="not a moving link.*valid"):
        build(load_scenario(None, [*QUIET, 'plant.mismatch.mass={"linkX": 0.1}']))
    with pytest.raises(ConfigError, match="> -1"):
        build(load_scenario(None, [*QUIET, 'plant.mismatch.mass={"*": -1.0}']))
    # a centre of mass far off the body breaks nothing physical; an inertia that breaks the
    # triangle inequality does: rotational inertia scaled only about... use a negative one
    with pytest.raises((UncontrollableModelError, ConfigError)):
        mismatched_robot(robot("paper_2link"), inertia={"link1": -1.5})


def test_friction_scale_scales_the_plant_friction_only():
    setup = build(load_scenario(None, [*QUIET, "plant.friction_scale=2.0"]))
    assert np.array_equal(setup.plant.F_v, 2.0 * setup.robot.F_v)
    assert np.array_equal(setup.controller.F_v, setup.robot.F_v)


# ------------------------------------------------------------------------------ disturbance
def test_constant_wrench_is_J_transpose_w_on_both_plants():
    """A held world-frame force f at the tip: the plant's acceleration over one period is that
    of tau + J^T f (checked against a plant without disturbance driven by tau + J^T f)."""
    from pvfc.sim.disturbance import Disturbance

    r = robot("paper_2link")
    f = [3.0, 0.0, -2.0]
    q0, qd0 = np.array([0.4, 1.1]), np.zeros(2)
    tau = np.array([1.0, -0.5])
    # J^T f by finite differences of the tip position: f . dp/dq
    eps = 1e-6
    jt = np.array([(np.dot(f, r.ee_position(q0 + eps * e) - r.ee_position(q0 - eps * e)))
                   / (2 * eps) for e in np.eye(2)])
    for cls in (Plant, MujocoPlant):
        pd = cls(r, disturbance=Disturbance(r, "constant", f))
        ref = cls(r)
        pd.reset(q0, qd0, 1e-3, 2)
        ref.reset(q0, qd0, 1e-3, 2)
        a = pd.advance(tau)
        b = ref.advance(tau + jt)
        assert np.allclose(a[0], b[0], atol=1e-12) and np.allclose(a[1], b[1], atol=1e-8)


def test_random_disturbance_is_seeded_with_the_stated_std():
    from pvfc.sim.disturbance import Disturbance

    d = Disturbance(robot("paper_2link"), "random", [2.0, 0.0, 1.0], bandwidth=50.0, seed=1)
    d.reset(1e-3)
    w = np.array([d.wrench(k * 1e-3) for k in range(20000)])
    assert np.std(w[:, 0]) == pytest.approx(2.0, rel=0.1)
    assert np.std(w[:, 2]) == pytest.approx(1.0, rel=0.1)
    assert np.all(w[:, 1] == 0.0)
    d.reset(1e-3)
    assert np.array_equal(d.wrench(0.0), w[0])


def test_a_disturbance_raises_the_contour_error_on_both_plants():
    base = [*QUIET, "simulation.duration=1.0", "plant.disturbance.type=constant",
            "plant.disturbance.force=[0, 0, -20]"]
    clean = run(load_scenario(None, QUIET + ["simulation.duration=1.0"])).result.metrics
    m = _pair(None, *base[len(QUIET):])
    for eng in ("pinocchio", "mujoco"):
        assert m[eng].contour_error_rms > 2 * clean.contour_error_rms
    assert m["mujoco"].contour_error_rms == pytest.approx(m["pinocchio"].contour_error_rms,
                                                          rel=0.02)


def test_every_bundled_scenario_runs_sampled_on_mujoco():
    from pvfc.config import bundled_scenarios

    for path in bundled_scenarios():
        o = run(load_scenario(path, [*QUIET, "simulation.plant=mujoco",
                                     "simulation.duration=0.02", "simulation.check_reach=false"]))
        assert o.summary["plant"] == "mujoco" and o.result.t.size >= 2, path.name


ARM_URDF = """<?xml version="1.0"?>
<robot name="outside">
  <link name="base"/>
  <joint name="finger" type="prismatic">
    <parent link="l2"/><child link="f"/><origin xyz="0.05 0 0.3" rpy="0 0.3 0"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="10" velocity="1"/>
  </joint>
  <joint name="a" type="revolute">
    <parent link="base"/><child link="l1"/><origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="3"/>
    <dynamics damping="0.3"/>
  </joint>
  <joint name="b" type="continuous">
    <parent link="l1"/><child link="l2"/><origin xyz="0 0.1 0.2" rpy="0.2 0 0"/>
    <axis xyz="0 1 0"/><dynamics damping="0.1"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="l2"/><child link="tool"/><origin xyz="0 0 0.35"/>
  </joint>
  <link name="l1"><inertial><origin xyz="0 0.05 0.1"/><mass value="2.0"/>
    <inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.018" iyz="0.002" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.01 0 0.15" rpy="0.1 0 0"/><mass value="1.2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.004"/></inertial>
    <collision><geometry><mesh filename="package://nowhere/l2.stl"/></geometry></collision></link>
  <link name="f"><inertial><origin xyz="0.01 0 0"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="tool"><inertial><mass value="0.2"/>
    <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial></link>
</robot>
"""


def test_urdf_from_outside_the_catalog_with_a_locked_finger_and_a_continuous_joint(tmp_path):
    """Joints listed out of tree order, a finger locked at 3 cm (a prismatic joint made fixed
    with a rotated origin), a continuous joint, a fixed tool with mass, a collision mesh that
    does not exist: MuJoCo's acceleration equals ABA's, and the finger is fixed where pvfc fixed
    it (moving it would change g)."""
    from pvfc.robot import load_robot

    path = tmp_path / "outside.urdf"
    path.write_text(ARM_URDF)
    r = load_robot(urdf=path, ee_frame="tool", task="xy", lock_joints=["finger"],
                   locked_positions={"finger": 0.03})
    assert r.joint_names == ("a", "b") and r.continuous.tolist() == [False, True]
    p, mp = Plant(r), MujocoPlant(r)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = rng.uniform(-5.0, 5.0, 2)
        qd, tau = rng.uniform(-2.0, 2.0, 2), rng.uniform(-5.0, 5.0, 2)
        a, b = p.acceleration(q, qd, tau), mp.acceleration(q, qd, tau)
        assert np.max(np.abs(a - b)) <= 1e-9 * max(1.0, np.max(np.abs(a)))
    other = load_robot(urdf=path, ee_frame="tool", task="xy", lock_joints=["finger"],
                       locked_positions={"finger": 0.0})
    q = np.array([0.4, 0.9])
    assert not np.allclose(MujocoPlant(other).acceleration(q, np.zeros(2), np.zeros(2)),
                           mp.acceleration(q, np.zeros(2), np.zeros(2)), rtol=1e-6, atol=0)


def test_mujoco_writes_nothing_into_the_working_directory(tmp_path, monkeypatch):
    """MuJoCo's default warning handler appends to ./MUJOCO_LOG.TXT: pvfc routes its warnings
    to logging instead, so building and running plants leaves the working directory empty."""
    monkeypatch.chdir(tmp_path)
    for name in ("double_pendulum", "kinova"):
        mp = MujocoPlant(robot(name))
        mp.reset(robot(name).q_ref, np.zeros(mp.n), 1e-3, 1)
        mp.advance(np.full(mp.n, 1e6))  # a huge torque: MuJoCo may warn about instability
    assert mujoco.get_mju_user_warning() is not None
    assert list(tmp_path.iterdir()) == []

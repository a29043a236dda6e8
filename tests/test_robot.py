"""Robot layer: the paper arm against Appendix B / Section 5, every catalog arm against finite
differences and the structural properties of eqs. (2)-(5), the Workspace against the pure
methods, and the angle <-> configuration mapping."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pinocchio as pin
import pytest

from pvfc._resources import data_dir
from pvfc.robot import (
    ConfigMap,
    Workspace,
    catalog_names,
    describe_catalog,
    load_robot,
    parse_task,
)
from pvfc.robot.catalog import CATALOG

# ---- the paper's physical parameters (PAPER-NOTES.md, Appendix B) -------------------------
L1 = L2 = 0.26
M1, M2 = 6.5225, 2.0458
LC1, LC2 = 0.0983, 0.0229
I1, I2 = 0.1213, 0.0116
G0 = 9.81

_ROBOTS: dict[tuple[str, str | None], object] = {}


def robot_for(name: str, task: str | None = None):
    """Load once per test session (model building is cheap; keeps the file fast)."""
    key = (name, task)
    if key not in _ROBOTS:
        _ROBOTS[key] = load_robot(name, task=task)
    return _ROBOTS[key]


@pytest.fixture(scope="module")
def paper():
    return robot_for("paper_2link")


# ============================================================================================
# the paper arm
# ============================================================================================
def exact_model(q, w):
    """Appendix B's closed forms built from the physical parameters (no rounding)."""
    a = M1 * LC1**2 + M2 * (L1**2 + LC2**2) + I1 + I2
    b = M2 * L1 * LC2
    c = M2 * LC2**2 + I2
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    M = np.array([[a + 2 * b * c2, c + b * c2], [c + b * c2, c]])
    C = b * s2 * np.array([[-w[1], -(w[0] + w[1])], [w[0], 0.0]])
    g = G0 * np.array(
        [
            (M1 * LC1 + M2 * L1) * math.sin(q[0]) + M2 * LC2 * math.sin(q[0] + q[1]),
            M2 * LC2 * math.sin(q[0] + q[1]),
        ]
    )
    return M, C, g


def printed_model(q, w):
    """Appendix B exactly as printed (4 significant digits), with the rounding bound of every
    entry: each printed coefficient is within half a unit of its last digit of the true one,
    so |true - printed| <= sum over terms of (half unit) * |its q-dependent factor|."""
    s1, c2, s2 = math.sin(q[0]), math.cos(q[1]), math.sin(q[1])
    s12 = math.sin(q[0] + q[1])
    M = np.array(
        [[0.3353 + 0.02436 * c2, 0.01267 + 0.01218 * c2], [0.01267 + 0.01218 * c2, 0.01267]]
    )
    dM = np.array([[5e-5 + 5e-6 * abs(c2), 5e-6 + 5e-6 * abs(c2)], [5e-6 + 5e-6 * abs(c2), 5e-6]])
    C = np.array(
        [
            [-0.01218 * s2 * w[1], -0.01218 * s2 * w[0] - 0.01218 * s2 * w[1]],
            [0.01218 * s2 * w[0], 0.0],
        ]
    )
    dC = 5e-6 * abs(s2) * np.array([[abs(w[1]), abs(w[0]) + abs(w[1])], [abs(w[0]), 0.0]])
    g = G0 * np.array([1.1731 * s1 + 0.04685 * s12, 0.04685 * s12])
    dg = G0 * np.array([5e-5 * abs(s1) + 5e-6 * abs(s12), 5e-6 * abs(s12)])
    return (M, dM), (C, dC), (g, dg)


def paper_samples(n=60, seed=0):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-math.pi, math.pi, 2), rng.normal(0.0, 2.0, 2)) for _ in range(n)]


def test_paper_dynamics_equal_appendix_b(paper):
    checked = 0
    for q, w in paper_samples():
        M, C, g = paper.mass(q), paper.coriolis(q, w), paper.gravity(q)
        Me, Ce, ge = exact_model(q, w)
        # exact closed forms: only floating-point round-off separates them
        np.testing.assert_allclose(M, Me, rtol=0, atol=1e-12)
        np.testing.assert_allclose(C, Ce, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g, ge, rtol=0, atol=1e-12)
        # printed constants: the difference must stay within their rounding (4 digits);
        # this is 1e-4 relative or tighter except M22 = 0.01267 (rounding bound 4e-4 relative)
        for got, (ref, tol) in zip((M, C, g), printed_model(q, w), strict=True):
            assert np.all(np.abs(got - ref) <= tol + 1e-12), (q, w, got, ref, tol)
        checked += 1
    assert checked >= 50


def test_paper_constant_m11_matches_notes():
    # PAPER-NOTES: M11 = m1 lc1^2 + m2 (l1^2 + lc2^2) + I1 + I2 = 0.3353 at q2 = pi/2
    r = robot_for("paper_2link")
    assert r.mass([0.0, math.pi / 2])[0, 0] == pytest.approx(0.3353, abs=5e-5)


def test_paper_kinematics_equal_section_5(paper):
    for q, _ in paper_samples():
        q1, q12 = q[0], q[0] + q[1]
        # Section 5 with the misprints fixed (PAPER-NOTES 1): second row -l1 cos q1 - l2 cos q12,
        # Jacobian's second row starting l1 sin q1 (identical numbers here since l1 = l2)
        h = np.array(
            [L1 * math.sin(q1) + L2 * math.sin(q12), -L1 * math.cos(q1) - L2 * math.cos(q12)]
        )
        J = np.array(
            [
                [L1 * math.cos(q1) + L2 * math.cos(q12), L2 * math.cos(q12)],
                [L1 * math.sin(q1) + L2 * math.sin(q12), L2 * math.sin(q12)],
            ]
        )
        np.testing.assert_allclose(paper.h(q), h, rtol=0, atol=1e-12)
        np.testing.assert_allclose(paper.jacobian(q), J, rtol=0, atol=1e-12)
        # world frame: the plane of motion is x-z, y = 0 always
        assert abs(paper.ee_position(q)[1]) < 1e-12


def test_paper_arm_metadata(paper):
    assert paper.n == 2 and paper.m == 2 and paper.ny == 2
    assert paper.task.axes == ("x", "z")
    assert paper.ee_frame == "tip"
    assert paper.joint_names == ("joint1", "joint2")
    np.testing.assert_array_equal(paper.F_v, [0.2741, 0.1713])
    np.testing.assert_array_equal(paper.F_c, [0.0, 0.0])
    # q = 0 hangs straight down, the tip at (0, 0, -(l1 + l2))
    np.testing.assert_allclose(paper.ee_position([0.0, 0.0]), [0, 0, -0.52], atol=1e-15)
    # q_ref puts the tip at the centre (0.26, 0) of the paper's circle
    np.testing.assert_allclose(paper.h(paper.q_ref), [0.26, 0.0], atol=1e-12)
    np.testing.assert_array_equal(paper.effort_limit, [150.0, 15.0])
    assert np.all(np.isfinite(paper.position_lower)) and np.all(paper.velocity_limit > 3.9)
    # the bundled file is the one in the package data folder
    assert paper.urdf_path == (data_dir("robots") / "paper_2link.urdf").resolve()
    assert load_robot("PAPER").name == "paper_2link"  # alias, case-insensitive


def test_paper_urdf_inertias_physically_consistent():
    model = pin.buildModelFromUrdf(str(data_dir("robots") / "paper_2link.urdf"))
    for inertia, I_axis in zip(model.inertias[1:], (I1, I2), strict=True):
        inertia_com = inertia.inertia  # about the COM, link frame
        assert inertia_com[1, 1] == pytest.approx(I_axis)  # about the joint axis (y)
        d = np.linalg.eigvalsh(inertia_com)
        assert np.all(d > 0) and d[0] + d[1] >= d[2] - 1e-12  # triangle inequality


def test_paper_friction_and_forward_dynamics(paper):
    w = np.array([0.7, -1.3])
    np.testing.assert_allclose(paper.friction_torque(w), [0.2741 * 0.7, -0.1713 * 1.3], rtol=1e-15)
    q, a = np.array([0.4, 1.1]), np.array([2.0, -3.0])
    tau = paper.rnea(q, w, a)
    np.testing.assert_allclose(paper.forward_dynamics(q, w, tau), a, rtol=1e-10, atol=1e-10)


def test_coulomb_friction_override():
    r = load_robot("paper", friction_coulomb=[0.5, 0.2], friction_viscous=0.1)
    w = np.array([0.003, -2.0])
    expected = 0.1 * w + np.array([0.5, 0.2]) * np.tanh(w / r.coulomb_smoothing)
    np.testing.assert_allclose(r.friction_torque(w), expected, rtol=1e-14)


def test_paper_from_urdf_path_gets_defaults():
    r = load_robot(urdf=data_dir("robots") / "paper_2link.urdf")
    assert r.name == "paper_2link" and r.ee_frame == "tip"
    assert r.task.axes == ("x", "z")  # the two axes the tip moves along (y is the joint axis)
    np.testing.assert_array_equal(r.q_ref, [0.0, 0.0])  # middle of [-pi, pi]
    np.testing.assert_array_equal(r.F_v, [0.2741, 0.1713])


# ============================================================================================
# every catalog arm: finite differences and the properties of eq. (2)
# ============================================================================================
CASES = [(name, None) for name in catalog_names()] + [
    (name, "pose") for name in catalog_names() if CATALOG[name].dof >= 6
]
IDS = [f"{n}-{t or 'default'}" for n, t in CASES]
EPS = 1e-6  # central-difference step [rad]: truncation ~EPS^2, round-off ~1e-16/EPS


def samples(robot, k=4, seed=7):
    rng = np.random.default_rng(seed)
    return [(robot.random_q(rng, margin=1e-3), rng.normal(0.0, 1.0, robot.n)) for _ in range(k)]


def position_and_rotation(robot, q):
    return robot.ee_position(q), robot.ee_rotation(q)


def fd_jacobian(robot, q):
    """Central differences of the task coordinates; angular rows via log3(R+ R-^T) / (2 eps)."""
    cols = []
    for i in range(robot.n):
        dq = np.zeros(robot.n)
        dq[i] = EPS
        if robot.task.kind == "pose":
            pp, Rp = position_and_rotation(robot, q + dq)
            pm, Rm = position_and_rotation(robot, q - dq)
            col = np.concatenate([(pp - pm), pin.log3(Rp @ Rm.T)]) / (2 * EPS)
        else:
            col = (robot.h(q + dq) - robot.h(q - dq)) / (2 * EPS)
        cols.append(col)
    return np.array(cols).T


@pytest.mark.parametrize(("name", "task"), CASES, ids=IDS)
def test_jacobian_matches_finite_differences(name, task):
    r = robot_for(name, task)
    for q, _ in samples(r):
        J = r.jacobian(q)
        assert J.shape == (r.m, r.n)
        # error ~ EPS^2 * |h'''| + 1e-16 |h| / EPS  <~ 1e-9 for arms of ~1 m
        np.testing.assert_allclose(J, fd_jacobian(r, q), rtol=0, atol=1e-7)


@pytest.mark.parametrize(("name", "task"), CASES, ids=IDS)
def test_jacobian_dot_matches_finite_differences(name, task):
    r = robot_for(name, task)
    for q, w in samples(r):
        Jd = r.jacobian_dot(q, w)
        fd = (r.jacobian(q + EPS * w) - r.jacobian(q - EPS * w)) / (2 * EPS)
        # same error budget as above, scaled by |w| ~ 1
        np.testing.assert_allclose(Jd, fd, rtol=0, atol=1e-7 * (1 + np.abs(w).max()))
        # linear in w (any w, not only the current velocity)
        np.testing.assert_allclose(r.jacobian_dot(q, 2.5 * w), 2.5 * Jd, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("name", catalog_names())
def test_mass_derivative_is_c_plus_ct(name):
    r = robot_for(name)
    for q, w in samples(r):
        M = r.mass(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0  # positive definite
        Mdot = (r.mass(q + EPS * w) - r.mass(q - EPS * w)) / (2 * EPS)
        C = r.coriolis(q, w)
        # eq. (4): M' = C + C^T; FD error ~1e-9 relative to |M| (entries up to a few kg m^2)
        np.testing.assert_allclose(C + C.T, Mdot, rtol=0, atol=1e-7 * (1 + np.abs(M).max()))


@pytest.mark.parametrize("name", catalog_names())
def test_coriolis_property_2_and_rnea_identity(name):
    r = robot_for(name)
    rng = np.random.default_rng(11)
    for q, w in samples(r):
        x, y, a = rng.normal(size=r.n), rng.normal(size=r.n), rng.normal(size=r.n)
        # Property 2 (eq. (5)): C(q, x) y = C(q, y) x  (exact algebra: round-off only)
        lhs, rhs = r.coriolis(q, x) @ y, r.coriolis(q, y) @ x
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-10 * (1 + np.abs(lhs).max()))
        # M a + C(q, w) w + g = RNEA(q, w, a)  (PAPER-NOTES: the feedforward of (19))
        tau = r.rnea(q, w, a)
        lin = r.mass(q) @ a + r.coriolis(q, w) @ w + r.gravity(q)
        np.testing.assert_allclose(lin, tau, rtol=0, atol=1e-10 * (1 + np.abs(tau).max()))
        # ABA inverts RNEA (no friction in either)
        np.testing.assert_allclose(r.forward_dynamics(q, w, tau), a, rtol=0, atol=1e-8)


@pytest.mark.parametrize(("name", "task"), CASES, ids=IDS)
def test_workspace_agrees_with_pure_methods(name, task):
    r = robot_for(name, task)
    ws = r.workspace()
    assert isinstance(ws, Workspace)
    rng = np.random.default_rng(3)
    for q, w in samples(r, k=3):
        a = rng.normal(size=r.n)
        y, J = ws.kinematics(q)
        np.testing.assert_allclose(y, r.h(q), rtol=0, atol=1e-14)
        np.testing.assert_allclose(J, r.jacobian(q), rtol=0, atol=1e-14)
        # other passes must not disturb each other: mass first, then J', then the rest
        np.testing.assert_allclose(ws.mass(), r.mass(q), rtol=0, atol=1e-13)
        np.testing.assert_allclose(ws.jacobian_dot(w), r.jacobian_dot(q, w), rtol=0, atol=1e-13)
        np.testing.assert_allclose(ws.rnea(w, a), r.rnea(q, w, a), rtol=0, atol=1e-12)
        np.testing.assert_allclose(ws.coriolis(w), r.coriolis(q, w), rtol=0, atol=1e-13)
        np.testing.assert_allclose(ws.gravity(), r.gravity(q), rtol=0, atol=1e-12)
        tau = r.rnea(q, w, a)
        np.testing.assert_allclose(ws.forward_dynamics(w, tau), a, rtol=0, atol=1e-8)
        np.testing.assert_allclose(ws.q_config, r.to_config(q), rtol=0, atol=0)
        # set_q: the dynamics at another posture without a kinematics pass
        q2 = r.random_q(rng)
        ws.set_q(q2)
        np.testing.assert_allclose(ws.gravity(), r.gravity(q2), rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            ws.forward_dynamics(w, a), r.forward_dynamics(q2, w, a), atol=1e-9
        )
        if r.task.kind == "pose":
            R = y[3:].reshape(3, 3)  # row-major rotation matrix
            np.testing.assert_allclose(R, r.ee_rotation(q), atol=1e-14)
            np.testing.assert_allclose(y[:3], r.ee_position(q), atol=1e-14)


@pytest.mark.parametrize("name", catalog_names())
def test_catalog_entry_defaults(name):
    r, entry = robot_for(name), CATALOG[name]
    assert r.n == entry.dof and r.ee_frame == entry.ee_frame
    assert r.task == parse_task(entry.task)
    assert len(r.joint_names) == r.n and not set(r.joint_names) & set(entry.lock_joints)
    for arr in (r.F_v, r.F_c, r.effort_limit, r.velocity_limit, r.position_lower, r.q_ref):
        assert arr.shape == (r.n,)
    assert np.all(r.effort_limit > 0) and np.all(r.velocity_limit > 0) and np.all(r.F_v >= 0)
    assert np.all(r.position_lower < r.position_upper)
    # q_ref inside the limits and well away from singularities (condition number of J < 10)
    assert r.within_limits(r.q_ref)
    s = np.linalg.svd(r.jacobian(r.q_ref), compute_uv=False)
    assert s[-1] / s[0] > 0.1, s
    # a fixed base: every joint is a one-DOF joint, no free flyer
    assert all(r.model.joints[j].nv == 1 for j in range(1, r.model.njoints))


def test_catalog_specific_data():
    xarm = robot_for("xarm7")
    np.testing.assert_array_equal(xarm.F_v, [10, 10, 5, 5, 5, 2, 2])  # the URDF's damping
    np.testing.assert_array_equal(robot_for("ur5").F_v, np.zeros(6))  # none in the URDF
    dp = robot_for("double_pendulum")
    assert np.all(np.isinf(dp.position_lower)) and np.all(np.isinf(dp.position_upper))
    np.testing.assert_array_equal(dp.effort_limit, [2.5, 1.0])
    assert dp.task.axes == ("y", "z")  # joint axes along world x
    # the added tip is 0.22 m along link2 from joint 2
    p2 = dp.model.frames[dp.model.getFrameId("link2")]
    assert p2 is not None
    d = np.linalg.norm(dp.ee_position([0.0, 0.0]) - dp.ee_position([0.0, math.pi]))
    assert d == pytest.approx(0.44, abs=1e-12)
    so = robot_for("so101")
    assert so.n == 5 and "gripper" in so.locked_joints
    assert robot_for("panda").locked_joints == ("panda_finger_joint1", "panda_finger_joint2")


def test_describe_catalog_lists_every_robot():
    info = {i.name: i for i in describe_catalog()}
    assert tuple(info) == catalog_names()
    assert set(catalog_names()) == {
        "paper_2link",
        "panda",
        "ur5",
        "xarm7",
        "z1",
        "kinova",
        "so101",
        "double_pendulum",
    }
    assert info["paper_2link"].aliases == ("paper",)
    assert "paper" in catalog_names(include_aliases=True)
    for i in info.values():
        assert i.dof == CATALOG[i.name].dof and i.ee_frame and i.task and i.source
        assert i.get("dof") == i.dof and i.get("nonsense", "-") == "-"  # for `pvfc robots`


# ============================================================================================
# continuous joints: kinova's angle <-> configuration mapping
# ============================================================================================
def test_kinova_angle_config_mapping():
    r = robot_for("kinova")
    assert (r.n, r.nq) == (6, 9)
    cont = np.flatnonzero(r.continuous)
    np.testing.assert_array_equal(cont, [0, 3, 5])  # joints 1, 4, 6 are continuous
    assert np.all(np.isinf(r.position_lower[cont])) and np.all(np.isinf(r.position_upper[cont]))
    assert np.all(np.isfinite(np.delete(r.position_lower, cont)))
    q = np.array([2.5, 3.0, 1.2, -3.0, 2.0, 0.4])
    qp = r.to_config(q)
    np.testing.assert_allclose(
        qp,
        [
            math.cos(2.5),
            math.sin(2.5),
            3.0,
            1.2,
            math.cos(-3.0),
            math.sin(-3.0),
            2.0,
            math.cos(0.4),
            math.sin(0.4),
        ],
        atol=1e-15,
    )
    np.testing.assert_allclose(r.from_config(qp), q, atol=1e-14)
    # the configuration agrees with Pinocchio's own: integrate from neutral by the angles
    np.testing.assert_allclose(qp, pin.integrate(r.model, pin.neutral(r.model), q), atol=1e-14)
    # wrapping: +2 pi on a continuous joint is the same posture; from_config returns (-pi, pi]
    q2 = q.copy()
    q2[3] += 2 * math.pi
    np.testing.assert_allclose(r.h(q2), r.h(q), atol=1e-13)
    np.testing.assert_allclose(r.from_config(r.to_config(q2)), q, atol=1e-13)
    # a non-normalised (cos, sin) pair still gives its angle
    qp_scaled = qp.copy()
    qp_scaled[:2] *= 3.0
    assert r.from_config(qp_scaled)[0] == pytest.approx(2.5, abs=1e-14)
    # J in angle coordinates across the +-pi seam of joint 1
    q_seam = q.copy()
    q_seam[0] = math.pi - 1e-7
    np.testing.assert_allclose(r.jacobian(q_seam), fd_jacobian(r, q_seam), atol=1e-7)


def test_config_map_identity_for_revolute_arms():
    r = robot_for("panda")
    cm = ConfigMap(r.model)
    assert cm.identity and not r.continuous.any()
    q = np.linspace(-1, 1, 7)
    np.testing.assert_array_equal(r.to_config(q), q)
    np.testing.assert_array_equal(r.from_config(q), q)


# ============================================================================================
# odds and ends
# ============================================================================================
def test_overrides_and_locking():
    r = load_robot("panda", lock_joints=[], task="xz")
    assert r.n == 9 and r.locked_joints == () and r.task.axes == ("x", "z")
    # the catalog's posture is kept by joint name; the unlocked fingers get mid-range
    np.testing.assert_array_equal(r.q_ref, list(CATALOG["panda"].q_ref) + [0.02, 0.02])
    dp = load_robot("double_pendulum", lock_joints=["joint1"], task="z")
    assert dp.n == 1 and dp.effort_limit.tolist() == [1.0] and dp.q_ref.tolist() == [1.0]
    # a one-joint model: Pinocchio hands back 1-D Jacobians, the robot layer keeps (m, n)
    y, J = dp.workspace().kinematics(dp.q_ref)
    assert J.shape == (1, 1) and dp.jacobian_dot(dp.q_ref, [1.0]).shape == (1, 1)
    np.testing.assert_allclose(J, fd_jacobian(dp, dp.q_ref), atol=1e-7)
    z1 = load_robot("z1", locked_positions={"jointGripper": -0.5})
    z1_closed = robot_for("z1")
    # the gripper mover is not the ee frame: the stator does not move with the locked angle
    np.testing.assert_allclose(z1.h(z1.q_ref), z1_closed.h(z1.q_ref), atol=1e-15)
    # but the inertia does change with the locked gripper angle
    assert not np.allclose(z1.mass(z1.q_ref), z1_closed.mass(z1.q_ref))
    r2 = load_robot("ur5", ee_frame="wrist_3_link", friction_viscous=[1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(r2.F_v, [1, 2, 3, 4, 5, 6])
    assert r2.ee_frame == "wrist_3_link"


def test_robot_is_immutable_and_picklable(paper):
    with pytest.raises(AttributeError):
        paper.n = 3
    with pytest.raises(ValueError):
        paper.F_v[0] = 1.0  # read-only array
    clone = pickle.loads(pickle.dumps(paper))
    q, w = np.array([0.3, -0.2]), np.array([1.0, 2.0])
    np.testing.assert_array_equal(clone.mass(q), paper.mass(q))
    np.testing.assert_array_equal(clone.jacobian_dot(q, w), paper.jacobian_dot(q, w))
    assert clone.task == paper.task and clone.name == paper.name


def test_robot_pickles_without_the_loader_module_importing_back():
    # the loader hands the rebuild function to the Robot; model.py never imports the loader
    import ast
    import inspect

    import pvfc.robot.model as model_mod

    tree = ast.parse(inspect.getsource(model_mod))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert "pvfc.robot.loader" not in imported
    paper = load_robot("paper")
    # issue 28 (item 5): a derived robot comes back derived (before, the loaded one)
    loaded = pickle.loads(pickle.dumps(paper.with_payload(0.1)))
    assert loaded.name == "paper_2link+payload"
    np.testing.assert_allclose(loaded.mass(paper.q_ref),
                               paper.with_payload(0.1).mass(paper.q_ref))
    bare = object.__new__(model_mod.Robot)
    object.__setattr__(bare, "name", "bare")
    object.__setattr__(bare, "_rebuild", None)
    with pytest.raises(TypeError, match="only robots from pvfc.robot.load_robot"):
        pickle.dumps(bare)


def test_with_model_copies_the_robot_onto_a_checked_model():
    from pvfc.exceptions import UncontrollableModelError

    paper = load_robot("paper")
    model = paper.model.copy()
    model.inertias[2] = pin.Inertia(2.0 * model.inertias[2].mass, model.inertias[2].lever,
                                    model.inertias[2].inertia)
    heavy = paper.with_model(model, "paper+heavy")
    assert heavy.name == "paper+heavy" and heavy.joint_names == paper.joint_names
    assert heavy.task == paper.task and heavy.model is model
    q = np.array([0.3, -0.2])
    assert not np.allclose(heavy.mass(q), paper.mass(q))
    np.testing.assert_array_equal(heavy.jacobian(q), paper.jacobian(q))
    broken = paper.model.copy()
    broken.inertias[2] = pin.Inertia(-1.0, np.zeros(3), np.eye(3))
    with pytest.raises(UncontrollableModelError, match=r"paper \(test\)"):
        paper.with_model(broken, "broken", label="paper (test)")


def test_visual_models_build_with_resolved_meshes():
    paper = load_robot("paper")
    vm = paper.visual_model
    assert vm is not None and vm.ngeoms == 6  # boxes, cylinders and a sphere; no meshes
    dp = load_robot("double_pendulum")
    vm = dp.visual_model
    assert vm is not None and vm.ngeoms == 3
    from pathlib import Path

    for obj in vm.geometryObjects:
        p = Path(obj.meshPath)
        assert p.is_absolute() and p.is_file() and ".." not in p.parts
        assert obj.parentJoint < dp.model.njoints


@pytest.mark.parametrize("name", ["paper_2link", "panda", "ur5"])
def test_workspace_placement_is_live_after_the_frame_jacobian(name):
    """The workspace reads the end-effector placement through one reference to data.oMf[frame]
    and never calls updateFramePlacement: computeFrameJacobian must keep updating that entry
    (equal to the last bit to a fresh updateFramePlacement at every q)."""
    from conftest import robot

    r = robot(name)
    ws = r.workspace()
    rng = np.random.default_rng(1)
    for _ in range(4):
        q = r.random_q(rng)
        y, _ = ws.kinematics(q)
        live = ws._oMf.homogeneous.copy()
        fresh = pin.updateFramePlacement(ws._model, ws._data, ws._fid).homogeneous
        assert np.array_equal(live, fresh)
        np.testing.assert_allclose(ws.ee_position(), r.ee_position(q), rtol=0, atol=1e-12)

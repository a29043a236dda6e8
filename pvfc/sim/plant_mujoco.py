"""MuJoCo as the plant: an independent physics engine integrating the same arm.

``simulation.plant: mujoco``; ``pip install .[mujoco]``; headless, no viewer needed.

The MuJoCo model is built by the program from the robot's own URDF (:func:`mujoco_urdf` then
:func:`build_mujoco_model`):

* every ``<visual>``, ``<collision>``, ``<transmission>``, ``<gazebo>`` and ``<mimic>`` element
  is dropped (meshes given as ``package://`` paths would not be found, and contacts are off), and
  so are the joints' position ranges (limits are off);
* every joint pvfc locks (fingers, grippers) becomes a ``fixed`` joint whose origin carries the
  locked position (taken from the Pinocchio reduced model's frame of that joint, so MuJoCo and
  pvfc fix the fingers at the same place);
* inertias are used as given (``balanceinertia`` off, no inertia from geometry), static bodies
  are fused into their moving parent as Pinocchio merges fixed joints;
* joint damping is the plant's F_v, armature the Pinocchio model's, friction loss the plant's
  F_c (MuJoCo's friction loss is a constraint, not pvfc's smooth F_c tanh(qdot / v_eps): the
  two agree only where F_c = 0, the default);
* RK4 with the time step T / substeps; joint limits and contacts off; gravity (0, 0, -9.81)
  [m/s^2] in the world frame as Pinocchio's.

MuJoCo's joints are mapped to pvfc's by name (``qpos`` / ``qvel`` addresses), so its order does
not matter; a continuous joint is an unlimited hinge whose ``qpos`` is the angle itself.

The torque enters as ``qfrc_applied`` (generalized force, held over the period); the controller
still sees only what the sensor reads from the returned joint angles.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET

import numpy as np

from pvfc.exceptions import ConfigError, RobotError
from pvfc.sim.plant_base import PlantBase

#: eps [rad/s] of the smooth sign that stands for MuJoCo's friction loss in the law's
#: compensation: the friction loss is a constraint, nearly a sign (it holds a joint at rest);
#: on the Panda circle with FR3-like friction the contour error was 0.28 mm with eps = 0.01,
#: 0.079 with 0.003, 0.055 with 0.001 and 0.053 with 0.0003 rad/s (0.059 without friction)
SIGN_SMOOTHING = 0.001

#: URDF elements MuJoCo does not need for the dynamics (and whose meshes it could not find)
DROPPED_ELEMENTS = ("visual", "collision", "transmission", "gazebo", "mimic", "safety_controller")


_log = logging.getLogger(__name__)

#: MuJoCo's and Pinocchio's M(q), g(q) agree within this, relative to the largest entry (both
#: compile the same URDF in double precision: the differences seen are ~1e-12)
ENGINE_RTOL = 1e-6
#: postures of that comparison (q_ref and random ones)
ENGINE_POSTURES = 4


def _warn(text: str) -> None:
    _log.warning("MuJoCo: %s", text.strip())


def _import_mujoco():
    try:
        import mujoco
    except ImportError:  # pragma: no cover - the test extra installs it
        raise ConfigError(
            "simulation.plant: 'mujoco' needs the mujoco package: pip install 'pvfc[mujoco]' "
            "(valid without it: 'pinocchio')"
        ) from None
    # MuJoCo's default warning handler appends to MUJOCO_LOG.TXT in the working directory;
    # pvfc writes nothing outside its output folder, so warnings go to logging instead (unless
    # the application installed its own handler)
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_warn)
    return mujoco


def _origin_text(placement) -> tuple[str, str]:
    import pinocchio as pin

    xyz = " ".join(repr(float(x)) for x in placement.translation)
    rpy = " ".join(repr(float(x)) for x in pin.rpy.matrixToRpy(placement.rotation))
    return xyz, rpy


def mujoco_urdf(robot) -> str:
    """The robot's URDF text prepared for MuJoCo's URDF compiler (see the module docstring).

    Args:
        robot: a :class:`pvfc.robot.Robot`.

    Returns:
        URDF text with a ``<mujoco><compiler .../></mujoco>`` element.

    Raises:
        RobotError: a locked joint has no frame in the reduced model.
    """
    text = getattr(robot, "urdf_text", None)  # the repaired URDF the model was built from
    root = ET.fromstring(text) if text is not None else ET.parse(robot.urdf_path).getroot()
    for parent in list(root.iter()):
        for child in list(parent):
            if child.tag in DROPPED_ELEMENTS or child.tag == "mujoco":
                parent.remove(child)
    model = robot.model
    joints = {j.get("name"): j for j in root.findall("joint")}
    for el in joints.values():  # limits are off in the plant: drop the ranges (0..0 warns)
        for lim in el.findall("limit"):
            lim.attrib.pop("lower", None)
            lim.attrib.pop("upper", None)
    for name in robot.locked_joints:
        el = joints.get(name)
        fids = [i for i, f in enumerate(model.frames) if f.name == name]
        if el is None or not fids:
            raise RobotError(f"locked joint {name!r} of {robot.name!r} has no frame to fix it at")
        frame = model.frames[fids[0]]
        parent_link = el.find("parent").get("link")
        pids = [i for i, f in enumerate(model.frames) if f.name == parent_link]
        parent_placement = model.frames[pids[0]].placement if pids else None
        if parent_placement is None or model.frames[pids[0]].parentJoint != frame.parentJoint:
            raise RobotError(f"locked joint {name!r}: its parent link {parent_link!r} is not "
                             "a frame of the same body in the reduced model")
        rel = parent_placement.inverse() * frame.placement  # parent link -> locked child link
        el.set("type", "fixed")
        for tag in ("axis", "limit", "dynamics", "calibration"):
            for sub in el.findall(tag):
                el.remove(sub)
        origin = el.find("origin")
        if origin is None:
            origin = ET.SubElement(el, "origin")
        origin.attrib["xyz"], origin.attrib["rpy"] = _origin_text(rel)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", {
        "discardvisual": "true", "balanceinertia": "false", "fusestatic": "true",
        "strippath": "false", "inertiafromgeom": "false", "angle": "radian",
    })
    return ET.tostring(root, encoding="unicode")


def build_mujoco_model(robot, F_v, F_c, timestep: float):
    """Compile the MuJoCo model of ``robot`` (URDF prepared by :func:`mujoco_urdf`).

    Args:
        robot: the plant's robot (its URDF, locked joints, armature).
        F_v: joint damping (n,) [N m s/rad] (pvfc joint order).
        F_c: friction loss (n,) [N m] (pvfc joint order).
        timestep: RK4 step [s].

    Returns:
        (mjModel, qpos addresses (n,), dof addresses (n,)) with the addresses in pvfc's order.
    """
    mujoco = _import_mujoco()
    try:
        spec = mujoco.MjSpec.from_string(mujoco_urdf(robot))
    except Exception as exc:  # MuJoCo raises ValueError and its own types
        raise RobotError(f"MuJoCo could not read the URDF of {robot.name!r}: {exc}") from None
    armature = np.asarray(robot.model.armature, dtype=float)
    by_name = {j.name: j for j in spec.joints}
    for i, name in enumerate(robot.joint_names):
        j = by_name.get(name)
        if j is None:
            raise RobotError(f"MuJoCo's model of {robot.name!r} has no joint {name!r}")
        j.damping = [float(F_v[i]), 0.0, 0.0]  # MuJoCo 4: linear term first
        j.frictionloss = float(F_c[i])
        j.armature = float(armature[i]) if armature.size == robot.n else 0.0
        j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        j.stiffness = [0.0, 0.0, 0.0]
    if len(spec.joints) != robot.n:
        extra = sorted(set(by_name) - set(robot.joint_names))
        raise RobotError(f"MuJoCo's model of {robot.name!r} has joints pvfc does not control: "
                         f"{extra}")
    opt = spec.option
    opt.timestep = float(timestep)
    opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    opt.gravity = [0.0, 0.0, -9.81]
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(
        mujoco.mjtDisableBit.mjDSBL_LIMIT) | int(mujoco.mjtDisableBit.mjDSBL_EQUALITY)
    if not np.any(F_c):
        opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    try:
        m = spec.compile()
    except Exception as exc:
        raise RobotError(f"MuJoCo could not compile {robot.name!r}: {exc}") from None
    qadr = np.empty(robot.n, dtype=np.intp)
    vadr = np.empty(robot.n, dtype=np.intp)
    for i, name in enumerate(robot.joint_names):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        qadr[i] = m.jnt_qposadr[jid]
        vadr[i] = m.jnt_dofadr[jid]
    if m.nv != robot.n:
        raise RobotError(f"MuJoCo's model of {robot.name!r} has {m.nv} dofs, pvfc {robot.n}")
    return m, qadr, vadr


class MujocoPlant(PlantBase):
    """The arm integrated by MuJoCo (RK4, held generalized torque), same interface as Plant.

    Args:
        robot: the robot whose dynamics are simulated (possibly mismatched).
        friction_viscous: F_v (n,) [N m s/rad]; default the robot's.
        friction_coulomb: F_c (n,) [N m] as MuJoCo friction loss; default the robot's.
        disturbance: a process force or None.
        timestep: MuJoCo's step [s] before :meth:`reset` sets T / substeps.
    """

    name = "mujoco"
    capabilities = frozenset()

    def __init__(self, robot, friction_viscous=None, friction_coulomb=None, disturbance=None,
                 timestep: float = 1e-3) -> None:
        self._mujoco = _import_mujoco()
        n = robot.n
        self.robot = robot
        self.n = n
        self._set_friction(robot, friction_viscous, friction_coulomb)
        # auto_substeps reads v_eps (MuJoCo's friction loss has no smoothing scale)
        self.v_eps = float(getattr(robot, "coulomb_smoothing", 0.01))
        if np.any(self.F_v < 0) or np.any(self.F_c < 0):
            raise ConfigError(f"plant friction must be >= 0; got F_v={self.F_v}, F_c={self.F_c}")
        self.disturbance = disturbance
        self.model, self._qadr, self._vadr = build_mujoco_model(robot, self.F_v, self.F_c,
                                                                timestep)
        self.data = self._mujoco.MjData(self.model)
        self.check_agrees(robot)

    def check_agrees(self, robot, postures: int = ENGINE_POSTURES) -> None:
        """Refuse a MuJoCo model whose M(q) or g(q) differs from ``robot``'s Pinocchio ones.

        At q_ref and ``postures`` - 1 postures drawn within the limits (fixed seed), MuJoCo's
        mass matrix (``mj_fullM``) and gravity torque (``qfrc_bias`` at rest) must match
        Pinocchio's within :data:`ENGINE_RTOL` relative to their largest entry, so that a run on
        MuJoCo simulates the arm the law was given, not a different one.

        Raises:
            RobotError: naming the largest difference and where it is.
        """
        mj, m, d = self._mujoco, self.model, self.data
        rng = np.random.default_rng(7)
        qs = [np.asarray(robot.q_ref, float)] + [robot.random_q(rng) for _ in range(postures - 1)]
        dense = np.zeros((m.nv, m.nv))
        saved = d.qpos.copy(), d.qvel.copy()
        try:
            for q in qs:
                d.qpos[self._qadr] = q
                d.qvel[:] = 0.0
                mj.mj_forward(m, d)
                mj.mj_fullM(m, d, dense)
                M_mj = dense[np.ix_(self._vadr, self._vadr)]
                g_mj = d.qfrc_bias[self._vadr]
                M_pin, g_pin = robot.mass(q), robot.gravity(q)
                for what, a, b, unit in (("M(q)", M_mj, M_pin, "kg m^2"),
                                         ("g(q)", g_mj, g_pin, "N m")):
                    scale = max(float(np.max(np.abs(b))), 1e-9)
                    err = float(np.max(np.abs(a - b)))
                    if err > ENGINE_RTOL * scale:
                        raise RobotError(
                            f"simulation.plant: 'mujoco' builds a different arm from "
                            f"{robot.name!r}: its {what} differs from Pinocchio's by "
                            f"{err:.3g} {unit} ({100 * err / scale:.3g} % of the largest entry, "
                            f"tolerance {100 * ENGINE_RTOL:g} %) at q = "
                            f"{np.round(q, 4).tolist()} rad; MuJoCo reads only the URDF (no "
                            "plant mismatch or payload), so use simulation.plant: pinocchio "
                            "for such a plant, or check the URDF's inertias"
                        )
        finally:
            d.qpos[:], d.qvel[:] = saved

    @property
    def friction_smoothing(self) -> float:
        """:data:`SIGN_SMOOTHING`: MuJoCo's friction loss is a constraint, nearly a sign."""
        return SIGN_SMOOTHING

    def _load(self, q, qd, tau) -> None:
        d = self.data
        d.qpos[self._qadr] = q
        d.qvel[self._vadr] = qd
        d.qfrc_applied[self._vadr] = tau

    def acceleration(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """MuJoCo's qddot (n,) [rad/s^2] at (q [rad], qd [rad/s]) under tau [N m] (pvfc order)."""
        self._load(q, qd, tau)
        self._mujoco.mj_forward(self.model, self.data)
        return self.data.qacc[self._vadr].copy()

    def integrate(self, q, qd, tau, h, steps):
        """``steps`` MuJoCo RK4 steps of h [s] under the constant generalized torque tau [N m]."""
        mj, m, d = self._mujoco, self.model, self.data
        if m.opt.timestep != h:
            m.opt.timestep = h
        self._load(q, qd, tau)
        for _ in range(steps):
            mj.mj_step(m, d)
        return d.qpos[self._qadr].copy(), d.qvel[self._vadr].copy()

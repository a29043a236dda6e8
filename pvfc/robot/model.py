"""The robot model: kinematics and dynamics of a fixed-base arm in angle coordinates.

:class:`Robot` answers the quantities of the paper's model with Pinocchio:

* eq. (2): M(q) q'' + C(q, q') q' + g(q) + F_v q' = tau (``mass``, ``coriolis``, ``gravity``,
  ``rnea``, ``forward_dynamics``, ``friction_torque``);
* eqs. (7)-(8): y = h(q), y' = J(q) q' (``h``, ``jacobian``) and J'(q, w) (``jacobian_dot``).

Joint positions q are **angles** in R^n (what encoders measure): n = model.nv. Pinocchio's own
configuration vector can be longer: a ``continuous`` joint (``JointModelRUBZ`` etc.) is stored as
(cos theta, sin theta). :meth:`Robot.to_config` and :meth:`Robot.from_config` map at this
boundary; revolute and prismatic joints map by identity. Joint velocities and accelerations are
the same in both worlds.

All Cartesian quantities are in the **world frame** (Pinocchio's ``LOCAL_WORLD_ALIGNED`` for
the end-effector frame's velocity: linear velocity of the frame origin and angular velocity,
both expressed in world axes). Gravity is Pinocchio's default (0, 0, -9.81) [m/s^2].

:class:`Robot` methods validate their inputs and compute from scratch; for the 1 kHz control
step use a :class:`Workspace` (``robot.workspace()``), which skips validation, reuses one
kinematics pass for several quantities and preallocates its outputs.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pvfc.exceptions import (
    FloatingBaseError,
    NonFiniteInputError,
    RobotError,
    ShapeError,
)
from pvfc.robot.checks import check_controllable
from pvfc.robot.task import TaskSpec

_log = logging.getLogger(__name__)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

COULOMB_SMOOTHING = 0.01
"""Default velocity scale eps [rad/s] of the smooth Coulomb model F_c tanh(w / eps)."""


# --------------------------------------------------------------------------------------------
# angle <-> Pinocchio configuration
# --------------------------------------------------------------------------------------------
class ConfigMap:
    """Map joint angles q in R^n to Pinocchio configurations in R^nq and back.

    Revolute, prismatic (and other one-coordinate) joints map by identity; a continuous joint
    (``JointModelRUBX/RUBY/RUBZ``, ``JointModelRevoluteUnboundedUnaligned``) stores its angle
    theta as (cos theta, sin theta).

    Args:
        model: A Pinocchio model whose joints are all one-DOF.
        name: Robot name, for error messages.

    Raises:
        FloatingBaseError: The model has a free-flyer or planar joint.
        RobotError: A joint type pvfc does not support (e.g. spherical).
    """

    def __init__(self, model: pin.Model, name: str = "robot") -> None:
        id_q: list[int] = []
        id_v: list[int] = []
        c_q: list[int] = []
        c_v: list[int] = []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            kind = jm.shortname()
            if jm.nq == 1 and jm.nv == 1:
                id_q.append(jm.idx_q)
                id_v.append(jm.idx_v)
            elif jm.nq == 2 and jm.nv == 1:
                c_q.append(jm.idx_q)
                c_v.append(jm.idx_v)
            elif "FreeFlyer" in kind or "Planar" in kind:
                raise FloatingBaseError(
                    f"joint {model.names[j]!r} of {name!r} is a {kind}: pvfc controls fixed-base "
                    "arms only; load the model without a root joint (a fixed base)"
                )
            else:
                raise RobotError(
                    f"joint {model.names[j]!r} of {name!r} is a {kind} (nq={jm.nq}, nv={jm.nv}); "
                    "pvfc supports revolute, continuous and prismatic joints"
                )
        self.nq: int = model.nq
        self.nv: int = model.nv
        self._id_q = np.array(id_q, dtype=np.intp)
        self._id_v = np.array(id_v, dtype=np.intp)
        self._c_q = np.array(c_q, dtype=np.intp)
        self._c_v = np.array(c_v, dtype=np.intp)
        self.continuous: np.ndarray = np.zeros(model.nv, dtype=bool)
        """Boolean mask (nv,): True for the continuous joints (angles wrap)."""
        self.continuous[self._c_v] = True
        self.identity: bool = (
            self.nq == self.nv
            and np.array_equal(self._id_q, np.arange(self.nq))
            and np.array_equal(self._id_v, np.arange(self.nv))
        )
        """True when the configuration is the angle vector itself (no continuous joints)."""

    def to_config(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio configuration (nq,) of the joint angles ``q`` (nv,) [rad] / [m]."""
        if out is None:
            out = np.empty(self.nq)
        if self.identity:
            out[:] = q
            return out
        out[self._id_q] = q[self._id_v]
        theta = q[self._c_v]
        out[self._c_q] = np.cos(theta)
        out[self._c_q + 1] = np.sin(theta)
        return out

    def from_config(self, qp: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Joint angles (nv,) of a configuration ``qp`` (nq,); continuous ones in (-pi, pi]."""
        if out is None:
            out = np.empty(self.nv)
        if self.identity:
            out[:] = qp
            return out
        out[self._id_v] = qp[self._id_q]
        out[self._c_v] = np.arctan2(qp[self._c_q + 1], qp[self._c_q])
        return out


# --------------------------------------------------------------------------------------------
# input checks of the pure methods
# --------------------------------------------------------------------------------------------
def _vector(x: Any, size: int, name: str, unit: str, where: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (size,):
        raise ShapeError(f"{where}: {name} must have shape ({size},) {unit}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise NonFiniteInputError(
            f"{where}: {name}[{bad}] = {arr[bad]} is not finite; {name} must be finite {unit}"
        )
    return arr


def _replay(rebuild: Any, load_args: dict[str, Any], steps: tuple) -> Robot:
    """Unpickle a derived :class:`Robot`: load it again, then replay its derivations."""
    robot = rebuild(load_args)
    for method, kwargs in steps:
        robot = getattr(robot, method)(**kwargs)
    return robot


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


# --------------------------------------------------------------------------------------------
# Robot
# --------------------------------------------------------------------------------------------
class Robot:
    """A fixed-base arm, its end-effector frame and its task coordinates.

    Build one with :func:`pvfc.robot.load_robot`. The object is immutable (its arrays are
    read-only); it owns one ``pinocchio.Data`` for its query methods, so one Robot must not be
    queried from several threads at once (give each thread its own :meth:`workspace`). A robot
    pickles as the loader's arguments and unpickles by loading it again (Dask workers): the
    loader hands the function for that to the constructor (``rebuild``), so this module needs
    no import of the loader.

    Attributes:
        name: Catalog name, or the URDF's file stem.
        n: Number of controlled joints (the reduced model's nv).
        task: Task specification (which coordinates y are controlled).
        m: Task velocity dimension (rows of J).
        ny: Length of y = h(q) (m for a position task; 12 for the pose task).
        ee_frame: Name of the end-effector frame.
        ee_frame_id: Its index in ``model.frames``.
        joint_names: Names of the n controlled joints, in velocity order.
        model: The reduced Pinocchio model (locked joints removed). Its own limit and friction
            fields are as built from the URDF; the attributes below are authoritative.
        urdf_path: The URDF file.
        package_dirs: Directories searched for ``package://`` meshes.
        locked_joints: Names of the joints locked out of the full URDF model.
        F_v: Viscous friction coefficients (n,) [N m s/rad] (eq. (2); [N s/m] for prismatic).
        F_c: Coulomb friction levels (n,) [N m]; see :meth:`friction_torque`.
        coulomb_smoothing: Velocity scale eps [rad/s] of the smooth Coulomb term.
        effort_limit: Torque limits (n,) [N m]; +inf where none.
        velocity_limit: Joint speed limits (n,) [rad/s]; +inf where none.
        position_lower: Lower joint-angle limits (n,) [rad]; -inf where none (continuous).
        position_upper: Upper joint-angle limits (n,) [rad]; +inf where none.
        continuous: Boolean mask (n,), True for continuous joints (their angles wrap).
        q_ref: Reference posture (n,) [rad], inside the limits and away from singularities.
        source: Where the model came from (for ``pvfc robots`` and reports).
    """

    _frozen = False

    def __init__(
        self,
        *,
        name: str,
        model: pin.Model,
        ee_frame: str,
        ee_frame_id: int,
        task: TaskSpec,
        urdf_path: Path,
        package_dirs: tuple[Path, ...],
        locked_joints: tuple[str, ...],
        F_v: np.ndarray,
        F_c: np.ndarray,
        effort_limit: np.ndarray,
        velocity_limit: np.ndarray,
        position_lower: np.ndarray,
        position_upper: np.ndarray,
        q_ref: np.ndarray,
        source: str = "",
        coulomb_smoothing: float = COULOMB_SMOOTHING,
        visual_builder: Any = None,
        load_args: dict[str, Any] | None = None,
        inertia_repairs: tuple = (),
        urdf_text: str | None = None,
        rebuild: Callable[[dict[str, Any]], Robot] | None = None,
    ) -> None:
        self.name = name
        self.model = model
        self.n = int(model.nv)
        self.task = task
        self.m = task.m
        self.ny = task.ny
        self.ee_frame = ee_frame
        self.ee_frame_id = int(ee_frame_id)
        self.joint_names = tuple(model.names[j] for j in range(1, model.njoints))
        self.urdf_path = Path(urdf_path)
        self.package_dirs = tuple(Path(p) for p in package_dirs)
        self.locked_joints = tuple(locked_joints)
        self.F_v = _readonly(F_v)
        self.F_c = _readonly(F_c)
        self.coulomb_smoothing = float(coulomb_smoothing)
        self.effort_limit = _readonly(effort_limit)
        self.velocity_limit = _readonly(velocity_limit)
        self.position_lower = _readonly(position_lower)
        self.position_upper = _readonly(position_upper)
        self.q_ref = _readonly(q_ref)
        self.source = source
        self._cmap = ConfigMap(model, name)
        continuous = self._cmap.continuous.copy()
        continuous.flags.writeable = False
        self.continuous = continuous
        self._rows = np.array(task.rows, dtype=np.intp)
        self._data = model.createData()
        self._visual_builder = visual_builder
        self._visual: Any = None
        self._visual_done = visual_builder is None
        self._load_args = dict(load_args or {})
        #: the inertia repairs made at load (``repair_inertia``; ``InertiaRepair`` tuples)
        self.inertia_repairs: tuple = tuple(inertia_repairs)
        #: the URDF text the model was built from when it differs from the file (repairs)
        self.urdf_text = urdf_text
        self._rebuild = rebuild
        #: the derivations (``with_payload``, ``with_model``, ``with_dynamics``: (method,
        #: keyword arguments)) that made this robot from the loaded one, replayed by the pickle
        self._derivation: tuple = ()
        self._frozen = True

    # -- immutability, pickling, repr --------------------------------------------------------
    def __setattr__(self, key: str, value: Any) -> None:
        if self._frozen and not key.startswith("_visual"):
            raise AttributeError(f"Robot is immutable: cannot set {key!r}")
        object.__setattr__(self, key, value)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # Pinocchio Data is not part of the state: the pickle holds the function that built
        # this robot (given by the loader, pickled by reference) and its arguments.
        # A derived robot (with_payload / with_model / with_dynamics) replays its derivations
        # on the loaded one (a sweep on Dask pickles the plant's and the identified robots).
        if self._rebuild is None:
            raise TypeError(f"Robot {self.name!r} was built without a rebuild function: "
                            "only robots from pvfc.robot.load_robot can be pickled")
        if not self._derivation:
            return self._rebuild, (self._load_args,)
        return _replay, (self._rebuild, self._load_args, self._derivation)

    def __repr__(self) -> str:
        return (
            f"Robot(name={self.name!r}, n={self.n}, ee_frame={self.ee_frame!r}, "
            f"task={self.task.label!r})"
        )

    # -- geometry ----------------------------------------------------------------------------
    @property
    def armature(self) -> np.ndarray:
        """Rotor inertia reflected at each joint (n,) [kg m^2]: Pinocchio's ``model.armature``.

        ``crba`` adds it to M's diagonal, ``rnea`` adds I_a q'' and ``aba`` honours it, so
        :meth:`mass`, :meth:`rnea` and :meth:`forward_dynamics` include it (a new read-only
        array).
        """
        return _readonly(np.asarray(self.model.armature, dtype=float).reshape(-1)[: self.n])

    @property
    def nq(self) -> int:
        """Length of Pinocchio's configuration vector (> n when there are continuous joints)."""
        return int(self.model.nq)

    @property
    def prismatic(self) -> np.ndarray:
        """Boolean mask (n,): True for the prismatic joints (positions [m], forces [N])."""
        return np.array([self.model.joints[j].shortname().startswith("JointModelP")
                         for j in range(1, self.model.njoints)], dtype=bool)

    @property
    def joint_units(self) -> tuple[str, ...]:
        """The position unit of each joint: ``"m"`` (prismatic) or ``"rad"``, shape (n,)."""
        return tuple("m" if p else "rad" for p in self.prismatic)

    @property
    def visual_model(self) -> pin.GeometryModel | None:
        """Visual ``pinocchio.GeometryModel`` of the reduced model, mesh paths resolved.

        Built on first access (loading meshes is slow and the numerical core never needs
        them); ``None`` if it could not be built (e.g. a mesh file is missing: logged).
        """
        if not self._visual_done:
            try:
                self._visual = self._visual_builder()
            except Exception as exc:  # mesh loaders raise many types
                _log.warning("visual model of %r could not be built: %s", self.name, exc)
                self._visual = None
            self._visual_done = True
        return self._visual

    def workspace(self) -> Workspace:
        """Return a new hot-path :class:`Workspace` with its own ``pinocchio.Data``."""
        return Workspace(self)

    # -- configuration mapping ---------------------------------------------------------------
    def to_config(self, q: Any) -> np.ndarray:
        """Pinocchio configuration of joint angles.

        Args:
            q: Joint angles (n,) [rad] ([m] for prismatic joints).

        Returns:
            Configuration (nq,): identity for revolute/prismatic joints, (cos, sin) pairs
            for continuous joints.
        """
        return self._cmap.to_config(self._q(q, "to_config"))

    def from_config(self, qp: Any) -> np.ndarray:
        """Joint angles of a Pinocchio configuration.

        Args:
            qp: Configuration (nq,). A continuous joint's (cos, sin) pair need not be unit.

        Returns:
            Joint angles (n,) [rad]; continuous joints in (-pi, pi].
        """
        qp = _vector(qp, self.nq, "qp", "(Pinocchio configuration)", f"{self.name}.from_config")
        return self._cmap.from_config(qp)

    def clip_to_limits(self, q: Any) -> np.ndarray:
        """Return ``q`` (n,) [rad] clipped to [position_lower, position_upper]."""
        return np.clip(self._q(q, "clip_to_limits"), self.position_lower, self.position_upper)

    def within_limits(self, q: Any, tol: float = 0.0) -> bool:
        """Return True if every joint angle of ``q`` (n,) [rad] is within its limits +- ``tol``."""
        q = self._q(q, "within_limits")
        return bool(
            np.all(q >= self.position_lower - tol) and np.all(q <= self.position_upper + tol)
        )

    def random_q(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """Draw joint angles uniformly within the limits.

        Args:
            rng: Random generator.
            margin: Distance [rad] kept from each finite limit.

        Returns:
            Angles (n,) [rad]; joints without finite limits are drawn in [-pi, pi].
        """
        lo = np.where(np.isfinite(self.position_lower), self.position_lower + margin, -math.pi)
        hi = np.where(np.isfinite(self.position_upper), self.position_upper - margin, math.pi)
        return rng.uniform(lo, np.maximum(lo, hi))

    # -- kinematics --------------------------------------------------------------------------
    def _q(self, q: Any, where: str) -> np.ndarray:
        return _vector(q, self.n, "q", "[rad] (joint angles)", f"{self.name}.{where}")

    def _w(self, w: Any, where: str, name: str = "w", unit: str = "[rad/s]") -> np.ndarray:
        return _vector(w, self.n, name, unit, f"{self.name}.{where}")

    def _placement(self, q: np.ndarray) -> pin.SE3:
        pin.forwardKinematics(self.model, self._data, self._cmap.to_config(q))
        return pin.updateFramePlacement(self.model, self._data, self.ee_frame_id)

    def h(self, q: Any) -> np.ndarray:
        """Return the task coordinates y of the end-effector frame in the world frame (eq. (7)).

        Args:
            q: Joint angles (n,) [rad].

        Returns:
            y (ny,): the selected world position coordinates [m]; for the pose task the
            position (3,) [m] followed by the frame's rotation matrix in the world frame,
            row-major (9,).
        """
        oMf = self._placement(self._q(q, "h"))
        if self.task.kind == "pose":
            return np.concatenate([oMf.translation, oMf.rotation.reshape(-1)])
        return oMf.translation[self._rows]

    def ee_position(self, q: Any) -> np.ndarray:
        """World-frame position (3,) [m] of the end-effector frame's origin at ``q`` [rad]."""
        return np.array(self._placement(self._q(q, "ee_position")).translation)

    def ee_rotation(self, q: Any) -> np.ndarray:
        """Rotation matrix (3, 3) of the end-effector frame in the world frame at ``q`` [rad]."""
        return np.array(self._placement(self._q(q, "ee_rotation")).rotation)

    def jacobian(self, q: Any) -> np.ndarray:
        """Task Jacobian J(q) (m, n) with y' = J(q) q' (eq. (8)).

        The rows of the end-effector frame's ``LOCAL_WORLD_ALIGNED`` Jacobian that the task
        selects: world linear velocity rows [m/rad]; for the pose task the 3 linear rows then
        the 3 world angular velocity rows [1].

        Args:
            q: Joint angles (n,) [rad].
        """
        qp = self._cmap.to_config(self._q(q, "jacobian"))
        J6 = pin.computeFrameJacobian(self.model, self._data, qp, self.ee_frame_id, _LWA)
        # (pinocchio returns a 1-D array when n = 1)
        return J6.reshape(6, self.n)[self._rows]

    def jacobian_dot(self, q: Any, w: Any) -> np.ndarray:
        """Time derivative J'(q, w) (m, n) of the task Jacobian when q' = w.

        J' is linear in w; the paper's controller evaluates it along the desired velocity
        w = omega_d (after eq. (20)), not along the measured q'.

        Args:
            q: Joint angles (n,) [rad].
            w: Joint velocity (n,) [rad/s] along which to differentiate: any vector.

        Returns:
            dJ/dt (m, n), rows as in :meth:`jacobian` (world-aligned).
        """
        qp = self._cmap.to_config(self._q(q, "jacobian_dot"))
        w = self._w(w, "jacobian_dot")
        pin.computeJointJacobiansTimeVariation(self.model, self._data, qp, w)
        Jd6 = pin.getFrameJacobianTimeVariation(self.model, self._data, self.ee_frame_id, _LWA)
        return Jd6.reshape(6, self.n)[self._rows]

    # -- dynamics (eq. (2)) ------------------------------------------------------------------
    def mass(self, q: Any) -> np.ndarray:
        """Joint-space inertia matrix M(q) (n, n) [kg m^2], symmetric positive definite (CRBA)."""
        qp = self._cmap.to_config(self._q(q, "mass"))
        M = pin.crba(self.model, self._data, qp)
        M = np.triu(M)
        return M + np.triu(M, 1).T

    def coriolis(self, q: Any, w: Any) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, w) (n, n) [N m s/rad], Christoffel-consistent.

        It satisfies M'(q) = C(q, q') + C(q, q')^T (eq. (4)) and C(q, x) y = C(q, y) x
        (Property 2, eq. (5)).

        Args:
            q: Joint angles (n,) [rad].
            w: Joint velocity (n,) [rad/s].
        """
        qp = self._cmap.to_config(self._q(q, "coriolis"))
        return pin.computeCoriolisMatrix(self.model, self._data, qp, self._w(w, "coriolis"))

    def gravity(self, q: Any) -> np.ndarray:
        """Gravity torque g(q) (n,) [N m] for gravity (0, 0, -9.81) [m/s^2] in the world frame."""
        qp = self._cmap.to_config(self._q(q, "gravity"))
        return pin.computeGeneralizedGravity(self.model, self._data, qp)

    def rnea(self, q: Any, w: Any, a: Any) -> np.ndarray:
        """Inverse dynamics M(q) a + C(q, w) w + g(q) (n,) [N m] by RNEA (no friction).

        Args:
            q: Joint angles (n,) [rad].
            w: Joint velocity (n,) [rad/s].
            a: Joint acceleration (n,) [rad/s^2].
        """
        qp = self._cmap.to_config(self._q(q, "rnea"))
        w = self._w(w, "rnea")
        a = self._w(a, "rnea", "a", "[rad/s^2]")
        return pin.rnea(self.model, self._data, qp, w, a)

    def forward_dynamics(self, q: Any, w: Any, tau: Any) -> np.ndarray:
        """Joint acceleration q'' (n,) [rad/s^2] solving M q'' + C(q, w) w + g = tau (ABA).

        No friction is included: the plant adds :meth:`friction_torque` to the right-hand side
        (tau - friction) itself.

        Args:
            q: Joint angles (n,) [rad].
            w: Joint velocity (n,) [rad/s].
            tau: Joint torque (n,) [N m].
        """
        qp = self._cmap.to_config(self._q(q, "forward_dynamics"))
        w = self._w(w, "forward_dynamics")
        tau = self._w(tau, "forward_dynamics", "tau", "[N m]")
        return pin.aba(self.model, self._data, qp, w, tau)

    def with_payload(self, mass: float, position: Any = (0.0, 0.0, 0.0)) -> Robot:
        """A copy of this robot carrying a point-mass payload (a model mismatch for the plant).

        Args:
            mass: Payload mass [kg], >= 0.
            position: Payload position in the end-effector frame (3,) [m].

        Returns:
            A new :class:`Robot` whose model has the payload added to the inertia of the body
            that carries the end-effector frame; everything else (limits, friction, task) is
            unchanged. Used as the simulated plant while the controller keeps the nominal model.
        """
        mass = float(mass)
        p = _vector(position, 3, "position", "[m]", "payload")
        if not math.isfinite(mass) or mass < 0:
            raise RobotError(f"payload mass must be finite and >= 0 [kg]; got {mass}")
        model = self.model.copy()
        frame = model.frames[self.ee_frame_id]
        com_in_joint = frame.placement.act(p)
        model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + pin.Inertia(
            mass, com_in_joint, np.zeros((3, 3))
        )
        return self._on_model(model, f"{self.name}+payload",
                              ("with_payload", {"mass": mass, "position": p.tolist()}))

    def with_model(self, model: pin.Model, name: str, label: str | None = None) -> Robot:
        """A copy of this robot on another Pinocchio model of the same joints (a plant's).

        For a plant with model errors (changed masses, inertias, centres of mass): joints,
        frames, limits, friction and task stay this robot's; only ``model`` (and a
        ``pinocchio.Data`` of it) and the name change. The model is checked first, as a loaded
        one is (:func:`pvfc.robot.checks.check_controllable` at ``q_ref``).

        Args:
            model: A copy of :attr:`model` with changed inertial parameters.
            name: The new robot's name.
            label: How the check's error message names the model (default: ``name``).

        Raises:
            UncontrollableModelError: the model is not physical (e.g. M(q_ref) not positive
                definite).
        """
        check_controllable(model, self.to_config(self.q_ref), label=label or name)
        return self._on_model(model, name, ("with_model", {"model": model.copy(), "name": name,
                                                            "label": label}))

    def with_dynamics(self, *, armature: Any = None, F_v: Any = None, F_c: Any = None,
                      inertias: Any = None, coulomb_smoothing: float | None = None,
                      name: str | None = None, label: str | None = None) -> Robot:
        """A copy of this robot with other joint dynamics (a plant's truth, an identified model).

        Args:
            armature: rotor inertias (n,) [kg m^2] (Pinocchio's ``model.armature``); None keeps.
            F_v: viscous friction (n,) [N m s/rad]; None keeps.
            F_c: Coulomb friction (n,) [N m]; None keeps.
            inertias: per moving body, Pinocchio's 10 dynamic parameters (n, 10) (m, m c [kg m],
                I about the joint frame's origin [kg m^2]: xx, xy, yy, xz, yz, zz); None keeps.
            coulomb_smoothing: eps [rad/s] of the smooth Coulomb sign (> 0); None keeps.
            name: the new robot's name (default: this one's).
            label: how the controllable-model check names it.

        Raises:
            ShapeError / NonFiniteInputError: a vector of the wrong length or with NaN/inf.
            RobotError: a negative armature or friction.
            UncontrollableModelError: the changed model is not physical.
        """
        where = label or name or self.name
        model = self.model.copy()
        if armature is not None:
            a = _vector(np.broadcast_to(np.asarray(armature, dtype=float), (self.n,)), self.n,
                        "armature", "[kg m^2]", where)
            if np.any(a < 0):
                raise RobotError(f"{where}: armature must be >= 0 [kg m^2]; got {a.tolist()}")
            model.armature[:] = a
        if inertias is not None:
            p = np.asarray(inertias, dtype=float)
            if p.shape != (self.n, 10) or not np.all(np.isfinite(p)):
                raise ShapeError(f"{where}: inertias must be finite, shape ({self.n}, 10)")
            for i in range(self.n):
                model.inertias[i + 1] = pin.Inertia.FromDynamicParameters(p[i])
        fric = {}
        for key, value in (("F_v", F_v), ("F_c", F_c)):
            if value is not None:
                f = _vector(np.broadcast_to(np.asarray(value, dtype=float), (self.n,)), self.n,
                            key, "(friction)", where)
                if np.any(f < 0):
                    raise RobotError(f"{where}: {key} must be >= 0; got {f.tolist()}")
                fric[key] = _readonly(f)
        if coulomb_smoothing is not None:
            eps = float(coulomb_smoothing)
            if not (math.isfinite(eps) and eps > 0):
                raise RobotError(f"{where}: coulomb_smoothing must be > 0 [rad/s]; got {eps}")
            fric["coulomb_smoothing"] = eps
        check_controllable(model, self.to_config(self.q_ref), label=where)
        step = {"armature": armature, "F_v": F_v, "F_c": F_c, "inertias": inertias,
                "coulomb_smoothing": coulomb_smoothing, "name": name, "label": label}
        step = {k: (np.array(v, dtype=float) if k in ("armature", "F_v", "F_c", "inertias")
                    else v) for k, v in step.items() if v is not None}
        clone = self._on_model(model, name or self.name, ("with_dynamics", step))
        for key, value in fric.items():
            object.__setattr__(clone, key, value)
        return clone

    def _on_model(self, model: pin.Model, name: str, step: tuple[str, dict[str, Any]]) -> Robot:
        clone = object.__new__(Robot)
        state = {k: v for k, v in self.__dict__.items() if k not in ("_frozen",)}
        state.update(model=model, _data=model.createData(), name=name,
                     _derivation=(*self.__dict__.get("_derivation", ()), step))
        for key, value in state.items():
            object.__setattr__(clone, key, value)
        object.__setattr__(clone, "_frozen", True)
        return clone

    def friction_torque(self, w: Any) -> np.ndarray:
        """Friction torque (n,) [N m] at joint velocity ``w`` [rad/s]: F_v w + F_c tanh(w / eps).

        The viscous part is the paper's F_v q' of eq. (2). The Coulomb part is smoothed with
        eps = ``coulomb_smoothing`` [rad/s] so the plant stays an ODE; F_c is zero unless set
        when loading (the paper's model has viscous friction only).
        """
        w = self._w(w, "friction_torque")
        out = self.F_v * w
        if np.any(self.F_c):
            out = out + self.F_c * np.tanh(w / self.coulomb_smoothing)
        return out


# --------------------------------------------------------------------------------------------
# Workspace: the controller's hot path
# --------------------------------------------------------------------------------------------
class Workspace:
    """Preallocated, unchecked evaluation of one robot's model for a control step.

    Call :meth:`kinematics` first at the current joint angles q (or :meth:`set_q` when y and J
    are not needed); the other methods then evaluate at that q. Each call is one Pinocchio
    pass. Inputs are **not** validated (shapes (n,), finite values are the caller's duty:
    :class:`Robot` methods check them).

    Returned arrays may be internal buffers (or Pinocchio's results) that are overwritten by
    the next call of the same method: copy them if you keep them.

    Performance notes (a control step is a few microseconds of Pinocchio work, so the Python
    and NumPy glue around it matters): the task rows are selected with a basic slice where
    they are evenly spaced (``xz`` -> rows 0, 2), a view instead of a fancy-index copy; the
    kinematics pass is one ``computeFrameJacobian`` (forward kinematics of the supporting chain,
    the frame's placement ``data.oMf[frame]`` and its Jacobian in one call): the placement is
    read through a live reference to that entry taken once, so no ``updateFramePlacement``
    repeats it (``tests/test_robot.py`` checks that Pinocchio keeps updating it).

    Args:
        robot: The robot to evaluate; the workspace owns its own ``pinocchio.Data``.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self._model = robot.model
        self._data = robot.model.createData()
        self._fid = robot.ee_frame_id
        rows = tuple(robot.task.rows)
        self._rows = np.array(rows, dtype=np.intp)
        self._sel = _as_slice(rows)
        self._pose = robot.task.kind == "pose"
        self._cmap = robot._cmap
        self._identity = robot._cmap.identity
        n = robot.n
        self._n1 = n == 1
        self._qp = np.zeros(robot.nq)
        self._y = np.zeros(robot.ny)
        self._M = np.zeros((n, n))
        self._lower = np.tril_indices(n, -1)
        # data.oMf[frame]: a live reference (computeFrameJacobian updates it in place)
        self._oMf = self._data.oMf[self._fid]

    @property
    def q_config(self) -> np.ndarray:
        """Pinocchio configuration (nq,) of the last :meth:`kinematics` or :meth:`set_q`."""
        return self._qp

    def set_q(self, q: np.ndarray) -> None:
        """Store joint angles ``q`` (n,) [rad] for the dynamics methods, without kinematics.

        For callers that need only M, C, g, RNEA, ABA or J' at q (e.g. a plant), this saves
        the Jacobian pass of :meth:`kinematics`; after it, call :meth:`kinematics` before
        relying on y or J.
        """
        if self._identity:
            self._qp[:] = q
        else:
            self._cmap.to_config(q, out=self._qp)

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics and Jacobian at joint angles ``q`` (n,) [rad]; stores q.

        Returns:
            ``(y, J)``: y = h(q) (ny,) and J(q) (m, n) in the world frame, as
            :meth:`Robot.h` and :meth:`Robot.jacobian` (y is an internal buffer; J a view of
            a fresh array, not necessarily contiguous).
        """
        qp = self._qp
        if self._identity:
            qp[:] = q
        else:
            self._cmap.to_config(q, out=qp)
        model, data, fid = self._model, self._data, self._fid
        J6 = pin.computeFrameJacobian(model, data, qp, fid, _LWA)  # also updates data.oMf[fid]
        oMf = self._oMf
        if self._n1:  # pinocchio returns a 1-D array when n = 1
            J6 = J6.reshape(6, 1)
        y = self._y
        if self._pose:
            y[:3] = oMf.translation
            y[3:] = oMf.rotation.reshape(-1)
        else:
            y[:] = oMf.translation[self._sel]
        return y, J6[self._sel]

    def ee_position(self) -> np.ndarray:
        """World position (3,) [m] of the end-effector frame at the last :meth:`kinematics` q.

        A view into Pinocchio's data (overwritten by the next kinematics call): copy it to
        keep it.
        """
        return self._oMf.translation

    def jacobian_dot(self, w: np.ndarray) -> np.ndarray:
        """J'(q, w) (m, n) at the q of the last :meth:`kinematics` call, for q' = w [rad/s]."""
        pin.computeJointJacobiansTimeVariation(self._model, self._data, self._qp, w)
        Jd6 = pin.getFrameJacobianTimeVariation(self._model, self._data, self._fid, _LWA)
        if self._n1:
            Jd6 = Jd6.reshape(6, 1)
        return Jd6[self._sel]

    def rnea(self, w: np.ndarray, a: np.ndarray) -> np.ndarray:
        """M(q) a + C(q, w) w + g(q) (n,) [N m] at the stored q (w [rad/s], a [rad/s^2])."""
        return pin.rnea(self._model, self._data, self._qp, w, a)

    def mass(self) -> np.ndarray:
        """M(q) (n, n) [kg m^2] at the stored q, symmetrised (internal buffer)."""
        M = self._M
        M[:] = pin.crba(self._model, self._data, self._qp)
        M[self._lower] = M.T[self._lower]
        return M

    def coriolis(self, w: np.ndarray) -> np.ndarray:
        """C(q, w) (n, n) [N m s/rad] at the stored q for velocity ``w`` [rad/s]."""
        return pin.computeCoriolisMatrix(self._model, self._data, self._qp, w)

    def gravity(self) -> np.ndarray:
        """g(q) (n,) [N m] at the stored q."""
        return pin.computeGeneralizedGravity(self._model, self._data, self._qp)

    def forward_dynamics(self, w: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint acceleration (n,) [rad/s^2] from M a + C(q, w) w + g = tau at the stored q.

        ABA; no friction (as :meth:`Robot.forward_dynamics`). The result is a new array.
        """
        return pin.aba(self._model, self._data, self._qp, w, tau)

    def forward_dynamics_at(self, q: np.ndarray, w: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """:meth:`set_q` then :meth:`forward_dynamics`, in one call (a plant's RK4 stages).

        Args:
            q: joint angles (n,) [rad].
            w: joint velocity (n,) [rad/s].
            tau: joint torque (n,) [N m].

        Returns:
            Joint acceleration (n,) [rad/s^2], a new array.
        """
        if self._identity:  # the angles are Pinocchio's configuration: no copy needed
            return pin.aba(self._model, self._data, q, w, tau)
        self._cmap.to_config(q, out=self._qp)
        return pin.aba(self._model, self._data, self._qp, w, tau)


def _as_slice(rows: tuple[int, ...]) -> slice | np.ndarray:
    """A basic slice selecting ``rows`` when they are evenly spaced and increasing, else indices.

    A slice gives a view (no copy, ~10x cheaper than fancy indexing on small arrays).
    """
    if len(rows) == 1:
        return slice(rows[0], rows[0] + 1)
    step = rows[1] - rows[0]
    if step > 0 and all(b - a == step for a, b in zip(rows, rows[1:], strict=False)):
        return slice(rows[0], rows[-1] + 1, step)
    return np.array(rows, dtype=np.intp)

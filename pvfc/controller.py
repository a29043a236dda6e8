"""The position-only hierarchical velocity field controller, eqs. (15), (19)-(20).

Two loops, as in the paper:

1. **Kinematic control** (15): omega_d(q) = J(q)^+ v(y(q)), with the damped right pseudoinverse of
   :mod:`pvfc.dls` (exactly J^T (J J^T)^-1 away from singularities). For redundant arms an optional
   null-space term pulls towards a posture: omega_d += (I - J^+ J) k_N (q_posture - q); with
   undamped J^+ it keeps J omega_d = v.
2. **Joint velocity loop** (19)::

       tau = M(q) omega_d*' + C(q, omega_d) omega_d + g(q) + K_v tanh(xi) + F_v omega_d
             + F_c tanh(omega_d / eps)

   with xi = omega_d - vartheta (20) from an estimator (:mod:`pvfc.estimators`; the paper's filter
   (23)-(24) by default) and the desired acceleration evaluated along omega_d, not along a measured
   velocity (none is measured)::

       omega_d*' = Jdot(q, omega_d)^+ v + J^+ (dv/dy) ydot_d,     ydot_d = J omega_d

   (the paper writes v for ydot_d; they are equal wherever J^+ is undamped, and J omega_d is the
   exact derivative of omega_d(q) along qdot = omega_d otherwise). The feedforward
   M a + C(q, w) w + g is one RNEA call at (q, omega_d, omega_d*') (``torque_path="rnea"``, the
   default) or the explicit M, C, g of the paper (``"explicit"``); both agree to rounding.
   The last term is pvfc's extension of (19) for joints with Coulomb friction (the paper's (2)
   has viscous friction only): a smooth sign of the *desired* velocity, so it needs no velocity
   measurement. M includes the joints' armature (Pinocchio's ``model.armature``).

   What it changes in the paper's stability argument (Section 3.4; ``docs/dynamics.md``): with
   a plant friction F_c s(q') (s = tanh(. / eps) or sign), (27) gains the term
   D = F_c [tanh(omega_d / eps) - s(q')]. Where the model matches (same F_c and s), s is
   monotone, so omega~^T D >= 0: in W' and V' the term -omega~^T D only adds dissipation, like
   -omega~^T F_v omega~; the cross term alpha tanh(xi)^T D of V' is bounded by
   alpha (lambda_max{F_c} / eps) ||tanh(xi)|| ||omega~|| (tanh is 1/eps-Lipschitz), so
   gamma_1 of (32) grows by lambda_max{F_c} / eps and the admissible alpha of (35) shrinks: a
   sharper sign (smaller eps) asks more of the gains. Where F_c or s differ (an estimate, or a
   plant whose friction is a constraint), D keeps a bounded part |D_i| <= |F_c,i - F^_c,i| +
   F_c,i |tanh(omega_d,i / eps) - s(omega_d,i)|: the error is then ultimately bounded (it
   shrinks with K_v), not asymptotically zero.

The public step has the shape of a real-time loop callback (libfranka): :meth:`reset` once with
the first measurement, then :meth:`step` with each new joint position measurement and the time
since the last one; it returns the torque to apply. Positions are the only measurement: a velocity
passed to :meth:`step` is handed to the estimator and read only by the ideal ``velocity``
reference estimator.

Units: joint positions [rad], velocities [rad/s], torques [N m] (or [m], [m/s], [N] for prismatic
joints); task positions [m] and velocities [m/s] in the robot's world frame (angular part of a pose
task [rad/s], world-aligned).
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal, NamedTuple

import numpy as np

from pvfc import kernels as _kernels
from pvfc.dls import DEFAULT_DAMPING, Damping, damped_gram
from pvfc.estimators import Estimator, positive_gain
from pvfc.exceptions import (
    ConfigError,
    ControllerError,
    InvalidGainError,
    NonFiniteInputError,
    NotResetError,
    ShapeError,
    TaskSpecError,
)

TorquePath = Literal["rnea", "explicit"]
JdotPinv = Literal["analytic", "finite_difference"]

#: step along omega_d for the finite-difference J^+ derivative [rad]; ~cbrt(machine eps), the
#: optimum of truncation O(delta^2) against rounding O(eps/delta) for central differences.
FD_STEP = 6e-6
#: K_v [N m] used (with a FutureWarning) when ``VelocityFieldController`` is given no Kv
PAPER_KV = 5.0
#: deprecated names (issue 29: only tests read them, and they differed from the lists the
#: compiled step uses, :mod:`pvfc.kernels.programs`) -> their old values; removed next version
_DEPRECATED = {
    "FIELD_EVALUATIONS": ("velocity", "jacobian", "velocity_and_jacobian", "_eval"),
    "ESTIMATOR_EVALUATIONS": ("update", "_update"),
}


def __getattr__(name: str):
    """Deprecated names: the old value, with a DeprecationWarning (PEP 562)."""
    if name in _DEPRECATED:
        import warnings

        warnings.warn(f"pvfc.controller.{name} is deprecated and will be removed in the next "
                      f"version; the compiled step's lists are pvfc.kernels.programs.{name}",
                      DeprecationWarning, stacklevel=2)
        return _DEPRECATED[name]
    raise AttributeError(f"module 'pvfc.controller' has no attribute {name!r}")


class KinematicState(NamedTuple):
    """The kinematic control (15) at one configuration (:meth:`VelocityFieldController.resolve`).

    Attributes:
        y: task coordinates h(q), shape (ny,) [m] (pose: position then rotation row-major).
        J: task Jacobian, shape (m, n), LOCAL_WORLD_ALIGNED rows.
        v: field velocity v(y), shape (m,) [m/s].
        Jv: field Jacobian dv/dy (along the task velocity), shape (m, m) [1/s].
        G: damped inverse Gram matrix (J J^T + lambda^2 I)^-1, shape (m, m).
        u: G v, shape (m,).
        z: null-space target velocity k_N (q_posture - q), shape (n,), or None.
        omega_d: desired joint velocity (15), shape (n,) [rad/s].
        sigma_min: smallest singular value of J [m].
        lambda2: damping lambda^2 in use [m^2].
        dlambda2_coef: see :class:`pvfc.dls.Gram`.
        u_min: eigenvector of J J^T for sigma_min^2 (None when undamped).
        scale: the velocity limit's factor s(q) in (0, 1] (:mod:`pvfc.limits`; 1: unscaled);
            ``omega_d`` is already scaled.
        omega_free: omega_d before the scaling, shape (n,) [rad/s] (None when s = 1).
        scaling: the limit's :class:`pvfc.limits.Scaling` (None when s = 1).
    """

    y: np.ndarray
    J: np.ndarray
    v: np.ndarray
    Jv: np.ndarray
    G: np.ndarray
    u: np.ndarray
    z: np.ndarray | None
    omega_d: np.ndarray
    sigma_min: float
    lambda2: float
    dlambda2_coef: float
    u_min: np.ndarray | None
    scale: float = 1.0
    omega_free: np.ndarray | None = None
    scaling: object | None = None


class StepOutput(NamedTuple):
    """What one controller step computes (all at the measured q).

    Attributes:
        tau: torque to apply, shape (n,) [N m], after saturation if enabled.
        omega_d: desired joint velocity (15), shape (n,) [rad/s].
        omega_d_dot: desired joint acceleration omega_d*' (after (20)), shape (n,) [rad/s^2].
        v: field velocity v(y), shape (m,) [m/s].
        y: task coordinates h(q), shape (ny,) [m].
        xi: estimator signal xi = omega_d - vartheta (20), shape (n,) [rad/s].
        tau_feedforward: M omega_d*' + C(q, omega_d) omega_d + g, shape (n,) [N m].
        saturated: whether any torque was clipped at its limit.
        sigma_min: smallest singular value of J [m] (distance to a singularity).
        lambda2: pseudoinverse damping in use [m^2] (0: the exact J^+).
        velocity_scale: the velocity limit's factor s(q) (1: omega_d not slowed down).
    """

    tau: np.ndarray
    omega_d: np.ndarray
    omega_d_dot: np.ndarray
    v: np.ndarray
    y: np.ndarray
    xi: np.ndarray
    tau_feedforward: np.ndarray
    saturated: bool
    sigma_min: float
    lambda2: float
    velocity_scale: float = 1.0


class VelocityFieldController:
    """The paper's controller (15), (19)-(20) for any n-DOF arm and any field.

    Args:
        robot: a :class:`pvfc.robot.Robot` (supplies h, J, Jdot, M, C, g, RNEA, F_v, limits).
        field: a :class:`pvfc.fields.Field` of the robot's task dimension.
        estimator: the source of xi (e.g. :class:`pvfc.estimators.PositionFilter`).
        Kv: velocity-loop gain K_v, scalar or diagonal (n,) [N m] (the paper: 5). Omitting it
            is deprecated (a ``FutureWarning``; K_v = 5 N m, the paper's 2-link value, is still
            used in this version, the next one requires it): 5 N m is far too soft for most
            arms (20.9 mm off the circle on the Panda). :func:`pvfc.make_controller` builds a
            controller with ``pvfc run``'s automatic gains.
        damping: pseudoinverse damping schedule (:class:`pvfc.dls.Damping`; epsilon = 0 disables).
        torque_path: ``"rnea"`` (one RNEA call, default) or ``"explicit"`` (M, C, g).
        jdot_pinv: ``"analytic"`` (from Pinocchio's Jdot along omega_d, default) or
            ``"finite_difference"`` (central differences of J^+ along omega_d).
        friction: the controller's model of the viscous friction F_v, (n,) [N m s/rad];
            default the robot's. ``0`` drops the F_v omega_d term.
        coulomb: the controller's model of the Coulomb friction F_c, (n,) [N m]; default the
            robot's. ``0`` drops the compensation F_c tanh(omega_d / eps).
        coulomb_smoothing: eps [rad/s] of the compensation (> 0); default the robot's
            ``coulomb_smoothing`` (0.01 rad/s, the Pinocchio plant's own smoothing).
        torque_limit: ``None`` (no saturation), ``"effort"`` (the robot's effort limits) or
            per-joint limits (n,) [N m].
        nullspace_gain: k_N [1/s] of the posture term (redundant arms); ``None`` disables it.
        posture: the posture q_posture [rad] (default the robot's reference posture q_ref).
        velocity_limit: ``"robot"`` (default: the URDF's or the catalog's joint speed limits;
            none where the file gives none), ``None`` (off) or per-joint limits (n,) [rad/s]:
            omega_d is scaled by a C^1 factor s(q) in (0, 1] that keeps its direction, and its
            derivative enters omega_d*' (:class:`pvfc.limits.VelocityLimit`).
        joint_limit_gain: k_L [1/s] of the null-space joint-limit avoidance (redundant arms;
            ``None``: off): z += k_L (q_mid - q) on every joint with finite position limits, the
            gradient of -(1/2) sum_i (q_i - q_mid,i)^2, projected like the posture term.

    Raises:
        InvalidGainError: non-positive or non-finite gains; TaskSpecError: field and robot task
        dimensions differ; ConfigError: unknown option values.
    """

    #: ``controller.type`` of this law and what it works with (pvfc.controllers, CONTRACTS)
    name: ClassVar[str] = "paper"
    capabilities: ClassVar[frozenset[str]] = frozenset({
        "continuous", "sampled", "estimator", "safety", "fused", "kernel", "tune", "inspect",
        "auto_gains", "driver",
    })

    def __init__(
        self,
        robot,
        field,
        estimator: Estimator,
        Kv: float | np.ndarray | None = None,
        *,
        damping: Damping | tuple[float, float] = DEFAULT_DAMPING,
        torque_path: TorquePath = "rnea",
        jdot_pinv: JdotPinv = "analytic",
        friction: float | np.ndarray | None = None,
        torque_limit: str | float | np.ndarray | None = None,
        nullspace_gain: float | None = None,
        posture: np.ndarray | None = None,
        velocity_limit: str | float | np.ndarray | None = "robot",
        joint_limit_gain: float | None = None,
        coulomb: float | np.ndarray | None = None,
        coulomb_smoothing: float | None = None,
    ) -> None:
        self.robot = robot
        self.field = field
        self.n = n = int(robot.n)
        self.m = int(robot.m)
        if int(field.dim) != self.m or int(field.ny) != int(robot.ny):
            raise TaskSpecError(
                f"field '{getattr(field, 'type_name', type(field).__name__)}' has dimension "
                f"{field.dim} (y of length {field.ny}) but the robot's task "
                f"{''.join(robot.task.axes)} has m = {self.m} (y of length {robot.ny}); "
                "choose a field of the task's dimension or another robot.task"
            )
        if estimator.n != n:
            raise ShapeError(f"estimator is for {estimator.n} joints, robot has {n}")
        self.estimator = estimator
        if Kv is None:
            import warnings

            warnings.warn(
                "VelocityFieldController(...) without Kv: K_v = 5 N m (the paper's 2-link value) "
                "is used in this version, the next one requires Kv; pvfc.make_controller(robot, "
                "field, control_period) picks the automatic gains of `pvfc run`",
                FutureWarning, stacklevel=2)
            Kv = PAPER_KV
        self.Kv = positive_gain(Kv, n, "controller.Kv")
        self.damping = Damping(*damping).validated()
        if torque_path not in ("rnea", "explicit"):
            raise ConfigError(
                f"controller.torque_path: unknown {torque_path!r}; valid: 'rnea', 'explicit'"
            )
        if jdot_pinv not in ("analytic", "finite_difference"):
            raise ConfigError(
                f"controller.jdot_pinv: unknown {jdot_pinv!r}; valid: 'analytic', "
                "'finite_difference'"
            )
        self.torque_path: TorquePath = torque_path
        self.jdot_pinv: JdotPinv = jdot_pinv
        fv = robot.F_v if friction is None else friction
        fv = np.broadcast_to(np.asarray(fv, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(fv)) or np.any(fv < 0):
            raise InvalidGainError(f"controller.friction must be finite and >= 0; got {fv}")
        self.F_v = fv
        self._use_friction = bool(np.any(fv))
        fc = getattr(robot, "F_c", 0.0) if coulomb is None else coulomb
        fc = np.broadcast_to(np.asarray(fc, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(fc)) or np.any(fc < 0):
            raise InvalidGainError(f"controller.coulomb must be finite and >= 0 [N m]; got {fc}")
        eps = (getattr(robot, "coulomb_smoothing", 0.01) if coulomb_smoothing is None
               else coulomb_smoothing)
        eps = float(eps)
        if not (math.isfinite(eps) and eps > 0):
            raise InvalidGainError(
                f"controller.coulomb_smoothing must be > 0 [rad/s]; got {eps}")
        #: F_c of the compensation (n,) [N m] and its 1 / eps [s/rad]
        self.F_c = fc
        self.coulomb_smoothing = eps
        self._use_coulomb = bool(np.any(fc))
        self.torque_limit = self._torque_limit(torque_limit)
        if nullspace_gain is not None:
            k = float(nullspace_gain)
            if not math.isfinite(k) or k <= 0:
                raise InvalidGainError(
                    f"controller.nullspace_gain must be > 0 [1/s] (or null to disable); got {k}"
                )
            if n <= self.m:
                raise ConfigError(
                    f"controller.nullspace_gain: the robot has no redundancy (n = {n} joints, "
                    f"task dimension m = {self.m}); remove the posture term"
                )
            self.nullspace_gain: float | None = k
            p = robot.q_ref if posture is None else posture
            self.posture = self._vector(p, "controller.posture")
        else:
            self.nullspace_gain = None
            self.posture = None
        self._null_space_terms(joint_limit_gain)
        self.velocity_limit = self._velocity_limit(velocity_limit)
        self._ws = robot.workspace()
        self._ws_fd = robot.workspace()  # the finite-difference J^+ derivative's evaluations
        self._q_shape = (n,)
        self._ready = False
        self._compiled = None  # the compiled step (pvfc.kernels), set at reset

    # ------------------------------------------------------------------ helpers
    def _vector(self, value, name: str) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.shape != (self.n,):
            raise ShapeError(f"{name} must have shape ({self.n},); got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise NonFiniteInputError(f"{name} has non-finite entries: {arr.tolist()}")
        return arr

    def _null_space_terms(self, joint_limit_gain: float | None) -> None:
        """z = K_z (q_z - q): the posture term and the joint-limit avoidance in one gain.

        k_N (q_p - q) + k_L w (q_mid - q) = (k_N + k_L w) (q_z - q) with q_z their weighted
        mean (w_i = 1 on joints with finite limits): one expression for resolve's z and
        desired_acceleration's zdot = -K_z omega_d.
        """
        kn = np.zeros(self.n) if self.nullspace_gain is None else np.full(self.n,
                                                                         self.nullspace_gain)
        target = np.zeros(self.n) if self.posture is None else self.posture.copy()
        self.joint_limit_gain: float | None = None
        if joint_limit_gain is not None:
            k = float(joint_limit_gain)
            if not math.isfinite(k) or k <= 0:
                raise InvalidGainError(
                    f"controller.joint_limit_gain must be > 0 [1/s] (or null to disable); got {k}"
                )
            if self.n <= self.m:
                raise ConfigError(
                    f"controller.joint_limit_gain: the robot has no redundancy (n = {self.n} "
                    f"joints, task dimension m = {self.m}); remove joint_limit_gain"
                )
            lo = np.asarray(self.robot.position_lower, dtype=float)
            hi = np.asarray(self.robot.position_upper, dtype=float)
            w = (np.isfinite(lo) & np.isfinite(hi)).astype(float)
            mid = np.where(w > 0, 0.5 * (np.where(w > 0, lo, 0) + np.where(w > 0, hi, 0)), 0.0)
            kl = k * w
            tot = kn + kl
            target = np.where(tot > 0, (kn * target + kl * mid) / np.where(tot > 0, tot, 1), 0.0)
            kn = tot
            self.joint_limit_gain = k
        self._z_gain = kn if np.any(kn > 0) else None
        self._z_target = target

    def _velocity_limit(self, spec):
        from pvfc.limits import VelocityLimit

        lim = self._per_joint_limit(spec, "velocity_limit", "robot", "velocity_limit",
                                    "'robot' (the URDF's), null (off) or per-joint limits [rad/s]")
        if lim is None:
            return None
        limit = VelocityLimit(lim)
        return limit if limit.binds_anywhere else None

    def _torque_limit(self, spec) -> np.ndarray | None:
        lim = self._per_joint_limit(spec, "torque_limit", "effort", "effort_limit",
                                    "null, 'effort' or per-joint limits [N m]")
        if lim is not None and np.any(~(lim > 0)):
            raise InvalidGainError(
                f"controller.torque_limit must be > 0 on every joint [N m]; got {lim.tolist()}"
            )
        return lim

    def _per_joint_limit(self, spec, key: str, keyword: str, attr: str, valid: str
                         ) -> np.ndarray | None:
        """A per-joint limit (shape (n,)) from its option, or None when it is off.

        ``spec``: None (off), ``keyword`` (the robot's ``attr``), a scalar or a length-n list.
        """
        if spec is None:
            return None
        if isinstance(spec, str):
            if spec != keyword:
                raise ConfigError(f"controller.{key}: unknown {spec!r}; valid: {valid}")
            return np.asarray(getattr(self.robot, attr), dtype=float)
        arr = np.asarray(spec, dtype=float)
        if arr.ndim > 1 or arr.size not in (1, self.n):
            raise ConfigError(f"controller.{key}: one value for every joint or one per joint "
                              f"({self.n}); got {arr.size} values; valid: {valid}")
        return np.broadcast_to(arr.reshape(-1)[0] if arr.size == 1 else arr, (self.n,)).copy()

    def _check_q(self, q) -> np.ndarray:
        if type(q) is not np.ndarray or q.dtype != np.float64:
            q = np.asarray(q, dtype=float)
        if q.shape != self._q_shape:
            raise ShapeError(
                f"joint positions must have shape ({self.n},) [rad]; got shape {q.shape}"
            )
        # one pass over plain floats (NaN and inf propagate through the sum); ~4x cheaper than
        # ndarray.sum() or np.isfinite(q).all() on a handful of joints
        if not math.isfinite(sum(q.tolist())):
            raise NonFiniteInputError(f"joint positions contain NaN or inf: {q.tolist()}")
        return q

    # ------------------------------------------------------------------ the two loops
    # Hot path: a control step is ~6 Pinocchio calls of ~0.5-2 us each, and every NumPy call on
    # these tiny arrays costs ~0.5-1 us, so the algebra below is written with as few array
    # operations as possible (products fused, no copies of what is freshly allocated anyway,
    # closed-form m x m algebra in :func:`pvfc.dls.damped_gram`).
    def resolve(self, q: np.ndarray) -> KinematicState:
        """Kinematic control (15) at joint positions q [rad]: omega_d and what it was made of.

        Runs one forward-kinematics + Jacobian pass on the controller's workspace; the
        workspace then holds q for :meth:`torque`. ``y`` of the result is the workspace's
        buffer (overwritten by the next call): copy it to keep it.
        """
        y, J = self._ws.kinematics(q)
        v, Jv = self.field.velocity_and_jacobian(y)
        G, sigma, lam2, coef, u_min = damped_gram(J, self.damping)
        u = G @ v
        omega_d = J.T @ u
        z = None
        if self._z_gain is not None:
            z = self._z_gain * (self._z_target - q)
            omega_d = omega_d + z - J.T @ (G @ (J @ z))
        lim = self.velocity_limit
        if lim is not None:  # the law's limits act here, and only here (pvfc.limits)
            sc = lim.scale(omega_d)
            if sc.s < 1.0:
                return KinematicState(y, J, v, Jv, G, u, z, sc.s * omega_d, sigma, lam2, coef,
                                      u_min, sc.s, omega_d, sc)
        return KinematicState(y, J, v, Jv, G, u, z, omega_d, sigma, lam2, coef, u_min)

    def desired_acceleration(self, q: np.ndarray, k: KinematicState) -> np.ndarray:
        """omega_d*' = Jdot(q, omega_d)^+ v + J^+ (dv/dy) J omega_d (+ null-space terms).

        With J^+ = J^T G, G = (J J^T + lambda^2 I)^-1 (see :mod:`pvfc.dls`), the analytic
        derivative along qdot = omega_d is, for any p in R^m::

            Jdot^+ p = Jdot^T G p - J^T G (Jdot J^T G p + J Jdot^T G p + lambda2' G p)

        and with p = v, G v = u and J^T u = omega_d (no posture term) the two terms of
        omega_d*' fuse into omega_d*' = r + J^T G (Jv ydot_d - Jdot omega_d - J r - lambda2' u)
        with r = Jdot^T u, ydot_d = J omega_d.

        Must follow :meth:`resolve` at the same q (uses the workspace's q). When the velocity
        limit scaled omega_d (``k.scale`` < 1) the result is the scaled command's derivative
        along qdot = s omega_d (:meth:`pvfc.limits.Limit.apply`).

        Returns:
            Desired joint acceleration, shape (n,) [rad/s^2].
        """
        if k.omega_free is not None:
            free = k._replace(omega_d=k.omega_free, scale=1.0, omega_free=None, scaling=None)
            a = self.desired_acceleration(q, free)
            return self.velocity_limit.apply(k.omega_free, a, k.scaling)[1]
        J, G, wd, u = k.J, k.G, k.omega_d, k.u
        analytic = self.jdot_pinv == "analytic"
        Jdot = self._ws.jacobian_dot(wd) if analytic or k.z is not None else None
        ydot_d = J @ wd
        lam2dot = 0.0
        if analytic:
            if k.dlambda2_coef != 0.0:
                um = k.u_min
                lam2dot = k.dlambda2_coef * float(um @ (Jdot @ (J.T @ um)))
            w0 = wd if k.z is None else J.T @ u  # J^+ v (omega_d without the posture term)
            r = Jdot.T @ u
            s = k.Jv @ ydot_d - Jdot @ w0 - J @ r
            if lam2dot != 0.0:
                s -= lam2dot * u
            a = r + J.T @ (G @ s)
            Pdot = None
        else:
            Pdot = self._pinv_dot_fd(q, wd)
            a = Pdot @ k.v + J.T @ (G @ (k.Jv @ ydot_d))
        if k.z is not None:
            z = k.z
            zdot = -self._z_gain * wd
            Jz = J @ z
            pz = Pdot @ Jz if Pdot is not None else _jdot_pinv(J, G, Jdot, lam2dot, Jz)
            # d/dt[(I - J^+ J) z] = -(Jdot^+ J + J^+ Jdot) z + (I - J^+ J) zdot
            a = a - pz - J.T @ (G @ (Jdot @ z)) + zdot - J.T @ (G @ (J @ zdot))
        return a

    def _pinv_dot_fd(self, q: np.ndarray, wd: np.ndarray) -> np.ndarray:
        speed = math.sqrt(float(wd @ wd))
        if speed == 0.0:
            return np.zeros((self.n, self.m))
        d = wd * (FD_STEP / speed)
        ws = self._ws_fd
        plus = ws.kinematics(q + d)[1]
        P1 = plus.T @ damped_gram(plus, self.damping).G
        minus = ws.kinematics(q - d)[1]
        P0 = minus.T @ damped_gram(minus, self.damping).G
        return (P1 - P0) * (speed / (2.0 * FD_STEP))

    def torque(
        self, q: np.ndarray, k: KinematicState, xi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Joint velocity loop (19) at q given the kinematic state and the estimator's xi.

        Returns:
            (tau, tau_feedforward, omega_d_dot, saturated) with tau (n,) [N m].
        """
        a = self.desired_acceleration(q, k)
        wd = k.omega_d
        ws = self._ws
        if self.torque_path == "rnea":
            tau_ff = ws.rnea(wd, a)  # a new array
        else:
            tau_ff = ws.mass() @ a + ws.coriolis(wd) @ wd + ws.gravity()
        tau = np.tanh(xi)
        tau *= self.Kv
        tau += tau_ff
        if self._use_friction:
            tau += self.F_v * wd
        if self._use_coulomb:
            tau += self.F_c * np.tanh(wd / self.coulomb_smoothing)
        tau, saturated = self._limit_torque(tau, q, "the torque")
        return tau, tau_ff, a, saturated

    def _limit_torque(self, tau: np.ndarray, q: np.ndarray, what: str
                      ) -> tuple[np.ndarray, bool]:
        """tau [N m] clipped to ``torque_limit`` (and whether it was), checked finite.

        Raises:
            ControllerError: a non-finite torque (``what`` names it, with q [rad]).
        """
        saturated = False
        lim = self.torque_limit
        if lim is not None and np.any(np.abs(tau) > lim):
            tau = np.clip(tau, -lim, lim)
            saturated = True
        if not math.isfinite(sum(tau.tolist())):
            raise ControllerError(
                f"{what} is not finite ({tau.tolist()}) at q = {q.tolist()}: check the field, "
                "the gains and the robot model near this configuration"
            )
        return tau, saturated

    # ------------------------------------------------------------------ real-time API
    def reset(self, q0: np.ndarray, qdot0: np.ndarray | None = None) -> StepOutput:
        """Start a run at the first measurement q0 [rad] and compute its torque (dt = 0).

        Args:
            q0: measured joint positions, shape (n,) [rad].
            qdot0: the estimator's initial velocity estimate vartheta(0), shape (n,) [rad/s];
                default zeros (robot at rest).

        Returns:
            The step output at q0 (the torque to apply until the next sample).
        """
        q0 = self._check_q(q0)
        qd0 = np.zeros(self.n) if qdot0 is None else self._vector(qdot0, "qdot0")
        k = self.resolve(q0)
        self.estimator.reset(q0, k.omega_d, qd0)
        self._ready = True
        out = self._finish(q0, k, 0.0, qd0)
        # the one dispatch point to the compiled kernels (None: this module's NumPy path)
        self._compiled = _kernels.compiled_step(self, StepOutput)
        return out

    def step(
        self, q_measured: np.ndarray, dt: float, qdot_measured: np.ndarray | None = None
    ) -> StepOutput:
        """One control period: positions in, torque out.

        Args:
            q_measured: joint positions from the encoders, shape (n,) [rad].
            dt: time since the previous call [s] (> 0; 0 repeats the last sample's estimate).
            qdot_measured: measured joint velocities [rad/s], read only by the ``velocity``
                reference estimator; every other estimator ignores it.

        Returns:
            The :class:`StepOutput` with the torque tau [N m] to hold until the next call.

        Raises:
            NotResetError: before :meth:`reset`; ShapeError / NonFiniteInputError: bad q or dt;
            SingularityError: singular J with damping disabled.
        """
        compiled = self._compiled  # None before reset (and where the NumPy path runs)
        if compiled is not None:
            return compiled.call(q_measured, dt, qdot_measured)
        if not self._ready:
            raise NotResetError("call reset(q0) with the first measurement before step()")
        q = self._check_q(q_measured)
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise NonFiniteInputError(f"dt must be finite and >= 0 [s]; got {dt}")
        return self._finish(q, self.resolve(q), dt, qdot_measured)

    def _finish(self, q, k: KinematicState, dt: float, qdot) -> StepOutput:
        xi = self.estimator.update(q, k.omega_d, dt, qdot)
        tau, tau_ff, a, sat = self.torque(q, k, xi)
        return StepOutput(
            tau, k.omega_d, a, k.v, k.y.copy(), xi, tau_ff, sat, k.sigma_min, k.lambda2, k.scale
        )

    # ------------------------------------------------------------------ offline helpers
    def desired_velocity(self, q: np.ndarray) -> np.ndarray:
        """omega_d(q) of (15) at joint positions q [rad], shape (n,) [rad/s]."""
        return self.resolve(self._check_q(q)).omega_d.copy()

    def feedforward(self, q: np.ndarray) -> np.ndarray:
        """The model part of (19), M omega_d*' + C omega_d + g + F_v omega_d, at q [N m].

        With the Coulomb compensation, + F_c tanh(omega_d / eps).
        """
        q = self._check_q(q)
        k = self.resolve(q)
        a = self.desired_acceleration(q, k)
        tau = self._ws.rnea(k.omega_d, a)
        return (tau + self.F_v * k.omega_d
                + self.F_c * np.tanh(k.omega_d / self.coulomb_smoothing))


def _jdot_pinv(J: np.ndarray, G: np.ndarray, Jdot: np.ndarray, lam2dot: float, p: np.ndarray
               ) -> np.ndarray:
    """Jdot^+ p = Jdot^T G p - J^T G (Jdot J^T G p + J Jdot^T G p + lambda2' G p), shape (n,)."""
    g = G @ p
    r = Jdot.T @ g
    return r - J.T @ (G @ (Jdot @ (J.T @ g) + J @ r + lam2dot * g))

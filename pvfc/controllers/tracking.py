"""Timed tracking of the field's curve: what a user picks when not using a velocity field.

**Reference.** The field's desired curve (:meth:`pvfc.fields.Field.curve_points`, N = 4096
points) is interpolated by a cubic spline S(u) in its chord length u (periodic for a closed
curve; chord and arc length agree to ~1e-7 relative at this density, so |S'(u)| = 1). The
reference starts at the curve point nearest the start y(q0) and runs along the field's own
direction of travel there at the field's nominal speed v_nom::

    u(t) = u0 + sigma v_nom t,   y_r = S(u),  y_r' = sigma v_nom S'(u),  y_r'' = v_nom^2 S''(u)

(sigma = sign of v(S(u0)) . S'(u0); an open curve holds its end). Position tasks only.

**Laws** (the same model and estimator as the other laws: vartheta = omega_d - xi with omega_d
the reference joint velocity, J^+ y_r' or q_r' below, which the estimator is handed (with
``feedforward: field``); J^+ the damped pseudoinverse of (15); e = y_r - h(q),
e' = y_r' - J vartheta):

* ``computed_torque`` -- resolved-acceleration control (J. Y. S. Luh, M. W. Walker and
  R. P. C. Paul, "Resolved-acceleration control of mechanical manipulators", IEEE T-AC 25(3),
  1980), the task-space computed torque::

      a_q = J^+ (y_r'' + K_D e' + K_P e - J'(q, vartheta) vartheta) - k_n (I - J^+ J) vartheta
      tau = M(q) a_q + C(q, vartheta) vartheta + g(q) + F_v vartheta

  with K_P = wn^2, K_D = 2 zeta wn (the error obeys e'' + K_D e' + K_P e = 0 on the model).
* ``pd_plus`` -- PD+ (B. Paden and R. Panja, "Globally asymptotically stable 'PD+' controller
  for robot manipulators", Int. J. Control 47(6), 1988) in joint space, on a joint reference
  q_r(t) resolved from y_r(t) by closed-loop inverse kinematics (the law's state;
  B. Siciliano, "A closed-loop inverse kinematic scheme for on-line joint-based robot control",
  Robotica 8(3), 1990), started on the curve (q_r(0) solves h(q_r) = y_r(0) by damped Newton
  steps from q0)::

      q_r'  = J(q_r)^+ (y_r' + k_c (y_r - h(q_r))),   k_c = ``clik_gain`` [1/s]
      q_r'' = J(q_r)^+ (y_r'' + k_c (y_r' - J(q_r) q_r') - J'(q_r, q_r') q_r')
      tau   = M(q) q_r'' + C(q, vartheta) q_r' + g(q) + F_v vartheta
              + K_p (q_r - q) + K_d (q_r' - vartheta)

  with K_p = wn^2 diag M(q0), K_d = 2 zeta wn diag M(q0) (each joint's error critically damped
  at q0 for zeta = 1). The estimator is handed q_r' here.

k_n [1/s] (``nullspace_damping``) damps the self-motion of a redundant arm (0 otherwise).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from pvfc.controllers.base import ControllerParam, FeedbackLaw
from pvfc.exceptions import ConfigError

#: points of the curve the reference spline interpolates
CURVE_POINTS = 4096


class CurveReference:
    """The timed reference along a field's curve (see the module): y_r(t), y_r'(t), y_r''(t).

    Args:
        field: a position field with a curve (``curve_points`` returns more than one point).
        y0: the start's task position (m,) [m].
        speed: the reference speed [m/s] (> 0).

    Raises:
        ConfigError: a field without a curve, or without a direction of travel on it.
    """

    def __init__(self, field, y0: np.ndarray, speed: float) -> None:
        from scipy.interpolate import CubicSpline

        P = np.asarray(field.curve_points(CURVE_POINTS), dtype=float)
        if P.ndim != 2 or P.shape[0] < 4 or P.shape[1] != y0.size:
            raise ConfigError(
                f"controller.type 'tracking' needs a field with a desired curve; field "
                f"'{field.type_name}' gives {P.shape[0] if P.ndim == 2 else 0} point(s): use "
                "a curve field (e.g. paper_circle, circle3d, spline) or another controller.type")
        if not (math.isfinite(speed) and speed > 0):
            raise ConfigError(f"controller.type 'tracking': the field's nominal speed is "
                              f"{speed!r} m/s; it needs a moving curve (> 0)")
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        gap = float(np.linalg.norm(P[-1] - P[0]))
        self.closed = gap < 3.0 * float(np.median(seg))
        if self.closed:
            P = np.vstack([P, P[:1]])
            seg = np.append(seg, gap)
        u = np.concatenate([[0.0], np.cumsum(seg)])
        keep = np.concatenate([[True], seg > 0])
        u, P = u[keep], P[keep]
        if self.closed:
            P[-1] = P[0]
        self.length = float(u[-1])
        self._S = CubicSpline(u, P, bc_type="periodic" if self.closed else "not-a-knot")
        self._dS = self._S.derivative(1)
        self._ddS = self._S.derivative(2)
        i0 = int(np.argmin(np.linalg.norm(P - y0, axis=1)))
        self.u0 = float(u[i0])
        v = np.asarray(field.velocity(P[i0]), dtype=float)
        along = float(v @ self._dS(self.u0))
        if not (abs(along) > 1e-9 * max(speed, 1.0)):
            raise ConfigError(
                f"controller.type 'tracking': field '{field.type_name}' has no direction of "
                "travel along its curve at the point nearest the start")
        self.sign = 1.0 if along > 0 else -1.0
        self.speed = float(speed)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_r [m], y_r' [m/s], y_r'' [m/s^2]) at time t [s] after the start."""
        u = self.u0 + self.sign * self.speed * t
        if self.closed:
            u = u % self.length
        elif not 0.0 <= u <= self.length:  # an open curve: hold its end
            u = min(max(u, 0.0), self.length)
            y = self._S(u)
            return y, np.zeros_like(y), np.zeros_like(y)
        return (self._S(u), self.sign * self.speed * self._dS(u),
                self.speed**2 * self._ddS(u))


class TimedTracking(FeedbackLaw):
    """Timed tracking of the field's curve by computed torque or PD+; see the module.

    ``controller.params``: ``variant`` (``computed_torque``, ``pd_plus``), ``bandwidth`` wn
    [1/s], ``damping_ratio`` zeta, ``nullspace_damping`` k_n [1/s], ``speed`` [m/s] (null: the
    field's nominal speed).
    """

    name: ClassVar[str] = "tracking"
    description: ClassVar[str] = (
        "timed tracking of the field's curve at its nominal speed: computed torque or PD+")
    PARAMS: ClassVar[dict[str, ControllerParam]] = {
        "variant": ControllerParam("", "computed_torque", "computed_torque (resolved "
                                   "acceleration) or pd_plus (PD+ with a task-space PD)",
                                   kind="choice", choices=("computed_torque", "pd_plus")),
        "bandwidth": ControllerParam("1/s", 20.0, "wn of the task-space error dynamics"),
        "damping_ratio": ControllerParam("", 1.0, "zeta of the task-space error dynamics"),
        "nullspace_damping": ControllerParam("1/s", 10.0, "k_n: damping of the self-motion "
                                             "(redundant arms)", kind="nonnegative"),
        "speed": ControllerParam("m/s", None, "reference speed (null: the field's nominal "
                                 "speed)", nullable=True),
        "clik_gain": ControllerParam("1/s", 100.0, "k_c of the pd_plus variant's inverse "
                                     "kinematics"),
    }

    def __init__(self, robot, field, estimator, params=None, **options) -> None:
        super().__init__(robot, field, estimator, params, **options)
        if robot.task.kind == "pose" or int(robot.ny) != int(robot.m):
            raise ConfigError("controller.type 'tracking' follows position tasks only (robot."
                              "task is a pose); use a position task or another controller.type")
        self.reference: CurveReference | None = None

    def _start(self, q0: np.ndarray, qd0: np.ndarray) -> np.ndarray:
        y0 = self._ws.kinematics(q0)[0]
        speed = self.params["speed"]
        speed = self.field.nominal_speed if speed is None else speed
        self.reference = CurveReference(self.field, y0.copy(), float(speed))
        wn, zeta = self.params["bandwidth"], self.params["damping_ratio"]
        self._kp, self._kd = wn * wn, 2.0 * zeta * wn
        d = np.diag(self._ws.mass()).copy()
        self.Kp_joint, self.Kd_joint = wn * wn * d, 2.0 * zeta * wn * d
        self._redundant = self.n > self.m
        if self.params["variant"] == "pd_plus":
            self._ws_ref = self.robot.workspace()
            return self.inverse_kinematics(self.reference.at(0.0)[0], q0)
        return np.zeros(0)

    def inverse_kinematics(self, y: np.ndarray, q: np.ndarray, iterations: int = 200,
                           tol: float = 1e-10) -> np.ndarray:
        """Joint angles reaching task position y [m] from q [rad]: damped Newton steps.

        q <- q + J^+ (y - h(q)) (each step at most 0.2 rad long), up to ``iterations`` steps.

        Raises:
            ConfigError: y not reached to ``tol`` [m].
        """
        from pvfc.dls import damped_gram

        q = np.array(q, dtype=float)
        ws = self._ws_ref
        err = math.inf
        for _ in range(iterations):
            yq, J = ws.kinematics(q)
            e = y - yq
            err = float(np.linalg.norm(e))
            if err <= tol:
                return q
            dq = J.T @ (damped_gram(J, self.damping).G @ e)
            step = float(np.linalg.norm(dq))
            q = q + (dq if step <= 0.2 else dq * (0.2 / step))
        raise ConfigError(f"controller.type 'tracking' (pd_plus): the reference's start "
                          f"{y.tolist()} m is not reached by inverse kinematics from q0 "
                          f"({err:.3g} m off)")

    def joint_reference(self, t: float, qr: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """(q_r' [rad/s], q_r'' [rad/s^2]) of the CLIK at time t [s] and q_r [rad]."""
        from pvfc.dls import damped_gram

        yr, ydr, yddr = self.reference.at(t)
        ws = self._ws_ref
        y, J = ws.kinematics(qr)
        G = damped_gram(J, self.damping).G
        kc = self.params["clik_gain"]
        qdr = J.T @ (G @ (ydr + kc * (yr - y)))
        Jdot = ws.jacobian_dot(qdr)
        qddr = J.T @ (G @ (yddr + kc * (ydr - J @ qdr) - Jdot @ qdr))
        return qdr, qddr

    def law_kinematics(self, t, q, c):
        """(15) at q with omega_d replaced by the reference joint velocity at t [rad/s]."""
        k = self.resolve(q)  # the field's v(y) for the metrics, J and the damped Gram matrix
        if self.params["variant"] == "pd_plus":
            wr = self.joint_reference(t, c[: self.n])[0]
        else:
            wr = k.J.T @ (k.G @ self.reference.at(t)[1])
        return k._replace(omega_d=wr, scale=1.0, omega_free=None, scaling=None)

    def law_command(self, t, q, k, xi, c):
        """The variant's torque (see the module); the PD+ state's rate is q_r'."""
        ws = self._ws
        J, G = k.J, k.G
        theta = k.omega_d - xi  # vartheta
        yr, ydr, yddr = self.reference.at(t)
        e = yr - k.y
        ed = ydr - J @ theta
        Jdot = ws.jacobian_dot(theta)
        kn = self.params["nullspace_damping"] if self._redundant else 0.0
        if self.params["variant"] == "computed_torque":
            a = J.T @ (G @ (yddr + self._kd * ed + self._kp * e - Jdot @ theta))
            if kn:
                a -= kn * (theta - J.T @ (G @ (J @ theta)))
            tau = ws.rnea(theta, a)
            model = tau.copy()
        else:  # PD+ on the joint reference (the own state c = q_r)
            qr = c[: self.n]
            qdr, qddr = self.joint_reference(t, qr)
            model = ws.mass() @ qddr + ws.coriolis(theta) @ qdr + ws.gravity()
            tau = model + self.Kp_joint * (qr - q) + self.Kd_joint * (qdr - theta)
            if self._use_friction:
                tau = tau + self.F_v * theta
            return tau, model, qdr
        if self._use_friction:
            tau = tau + self.F_v * theta
        return tau, model, np.zeros(0)

"""The base of the alternative control laws: parameters, the law's own state, the step.

A law here reuses the paper's kinematic control (15) of
:class:`pvfc.controller.VelocityFieldController` (the damped right pseudoinverse, the joint
velocity limit, the null-space terms: :meth:`~pvfc.controller.VelocityFieldController.resolve`)
and its estimator (handed omega_d; the velocity estimate is vartheta = omega_d - xi, (20)), and
replaces the joint velocity loop (19) by its own torque. A subclass gives:

* :meth:`FeedbackLaw.law_command` -- the torque at (t, q, the kinematic state, xi, the law's
  state c) and the derivative dc/dt of its state;
* optionally :meth:`FeedbackLaw.law_kinematics` (what the estimator is handed; default the
  field's omega_d of (15)), :meth:`FeedbackLaw._start` (gains from the model at q0, the initial
  state) and :data:`FeedbackLaw.PARAMS` (its ``controller.params``).

The same three methods serve the sampled step (:meth:`FeedbackLaw.step`: the state advanced by
one explicit Euler step of the period, then the torque) and the continuous mode
(:func:`pvfc.sim.loop.simulate` integrates the state with the plant and the estimator: capability
``law_state``). These laws run the NumPy path: :meth:`reset` never builds the compiled step
(docs/CONTRACTS.md "Compiled kernels") and the sampled loop takes its general form.

Units: joint positions [rad], velocities [rad/s], torques [N m], time [s].
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from pvfc._limits import short
from pvfc._paramcheck import check_mapping, finite_numbers
from pvfc.controller import KinematicState, StepOutput, VelocityFieldController
from pvfc.exceptions import (
    ConfigError,
    NonFiniteInputError,
    NotResetError,
)

#: the estimator's feedforward, a parameter of every law here (see FeedbackLaw)
FEEDFORWARD_PARAMS: dict[str, ControllerParam] = {}  # filled below ControllerParam

#: the capabilities every law of this package declares (docs/CONTRACTS.md)
LAW_CAPABILITIES = frozenset({
    "continuous", "sampled", "estimator", "law_state", "safety", "inspect", "auto_gains",
})


@dataclass(frozen=True)
class ControllerParam:
    """One entry of a law's ``controller.params``.

    Attributes:
        unit: SI unit ("" for dimensionless).
        default: the value used when the scenario does not set it (``None``: derived from the
            model at the start, see the description).
        description: one line.
        kind: ``"positive"`` (a finite number > 0, or one per joint when ``per_joint``),
            ``"nonnegative"`` (finite >= 0), ``"bool"`` or ``"choice"`` (a string of
            ``choices``).
        choices: the valid values of a ``"choice"``; for a number kind, the words valid
            beside a number (e.g. ``"effort"``: a value the law derives).
        nullable: ``None`` is valid (the derived default).
        per_joint: a list with one value per joint is valid too.
    """

    unit: str
    default: Any
    description: str
    kind: str = "positive"
    choices: tuple[str, ...] = ()
    nullable: bool = False
    per_joint: bool = False

    def check(self, law: str, key: str, value: Any) -> Any:
        """Return ``value`` validated, or raise :class:`ConfigError` naming the key path."""
        where = f"controller.params.{key}"
        if value is None:
            if self.nullable:
                return None
            raise ConfigError(f"{where}: controller '{law}' needs a value [{self.unit}]")
        if self.kind in ("positive", "nonnegative"):
            if isinstance(value, str) and value in self.choices:
                return value
            value, vals = finite_numbers(value, lists=self.per_joint, max_len=64,
                                         positive=self.kind == "positive")
            if vals is None:
                what = "> 0" if self.kind == "positive" else ">= 0"
                per = " (or one per joint)" if self.per_joint else ""
                words = "".join(f" or '{c}'" for c in self.choices)
                raise ConfigError(f"{where}: must be a finite number {what} [{self.unit}]{per}"
                                  f"{words}; got {short(value)}")
            return vals if isinstance(value, list) else vals[0]
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: must be true or false; got {short(value)}")
            return value
        if not isinstance(value, str) or value not in self.choices:
            valid = ", ".join(repr(c) for c in self.choices)
            raise ConfigError(f"{where}: must be one of {valid}; got {short(value)}")
        return value


FEEDFORWARD_PARAMS.update({
    "feedforward": ControllerParam(
        "", "estimate", "what the estimator is handed as omega_d: 'estimate' (its own "
        "velocity estimate, followed at feedforward_rate) or 'field' (omega_d of (15))",
        kind="choice", choices=("estimate", "field")),
    "feedforward_rate": ControllerParam(
        "1/s", 300.0, "rate a_f at which the handed velocity follows the estimate"),
})


def check_law_params(law: str, spec: Mapping[str, ControllerParam], params: Any
                     ) -> dict[str, Any]:
    """Validate ``controller.params`` against a law's parameters.

    Returns:
        The validated parameters (only those given).

    Raises:
        ConfigError: not a mapping, an unknown key (the message lists the valid ones) or a bad
            value.
    """
    return check_mapping("controller.params", "controller", law, spec, params)


class FeedbackLaw(VelocityFieldController):
    """A control law on the paper's kinematic control and estimator, with its own torque.

    Args:
        robot: a :class:`pvfc.robot.Robot`.
        field: a :class:`pvfc.fields.Field` of the robot's task dimension.
        estimator: the source of xi = omega_d - vartheta (:mod:`pvfc.estimators`).
        params: the law's ``controller.params`` (validated here; defaults filled in).
        **options: the kinematic control's options of
            :class:`~pvfc.controller.VelocityFieldController` (``damping``, ``friction``,
            ``torque_limit``, ``velocity_limit``, ``nullspace_gain``, ``posture``,
            ``joint_limit_gain``); ``Kv``, ``torque_path`` and ``jdot_pinv`` belong to the
            paper's loop (19) and are ignored.

    Raises:
        ConfigError: unknown parameters or option values; InvalidGainError, TaskSpecError as
        the paper's controller.
    """

    #: ``controller.type``
    name: ClassVar[str] = ""
    #: one line for ``pvfc.controllers.describe``
    description: ClassVar[str] = ""
    #: the law's ``controller.params``
    PARAMS: ClassVar[dict[str, ControllerParam]] = {}
    capabilities: ClassVar[frozenset[str]] = LAW_CAPABILITIES

    def __init__(self, robot, field, estimator, params: Mapping[str, Any] | None = None,
                 **options: Any) -> None:
        for key in ("Kv", "torque_path", "jdot_pinv"):
            options.pop(key, None)
        super().__init__(robot, field, estimator, 1.0, **options)
        spec = self.all_params()
        given = check_law_params(self.name, spec, params or {})
        self.params: dict[str, Any] = {k: p.default for k, p in spec.items()}
        self.params.update(given)
        for key, value in given.items():
            if isinstance(value, list) and len(value) != self.n:
                raise ConfigError(f"controller.params.{key}: {len(value)} values for {self.n} "
                                  f"joints: give one number or {self.n} (one per joint)")
        self._own = 0  # size of the law's own state (the feedforward's follows it)
        self._t = 0.0
        self._c = np.zeros(0)
        self._dc: np.ndarray | None = None

    @classmethod
    def all_params(cls) -> dict[str, ControllerParam]:
        """The law's ``controller.params``: its own, then the estimator feedforward's."""
        return {**cls.PARAMS, **FEEDFORWARD_PARAMS}

    # ------------------------------------------------------------------ what a law gives
    def _start(self, q0: np.ndarray, qd0: np.ndarray) -> np.ndarray:
        """Prepare a run at q0 [rad] with the initial velocity estimate qd0 [rad/s].

        Returns:
            The law's initial state c(0), shape (k,) (default: none).
        """
        return np.zeros(0)

    def law_kinematics(self, t: float, q: np.ndarray, c: np.ndarray) -> KinematicState:
        """The kinematic state at time t [s] and q [rad]: (15) by default.

        Its ``omega_d`` is what the estimator is handed; its ``v`` must be the field's v(y(q))
        (the metrics read it).
        """
        return self.resolve(q)

    def law_command(self, t: float, q: np.ndarray, k: KinematicState, xi: np.ndarray,
                    c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The law's torque before saturation and its state's derivative.

        Args:
            t: the law's clock [s] (0 at reset).
            q: measured joint positions (n,) [rad] (the workspace holds them after
                :meth:`law_kinematics`).
            k: the kinematic state at q.
            xi: the estimator's xi = omega_d - vartheta (n,) [rad/s].
            c: the law's state.

        Returns:
            (tau (n,) [N m], tau_model (n,) [N m]: the model-based part of tau, reported as
            ``tau_feedforward``, dc/dt: shape of c).
        """
        raise NotImplementedError

    def _clamp_state(self, c: np.ndarray) -> np.ndarray:
        """The state after a step (a law with a bounded state clamps it here)."""
        return c

    # ------------------------------------------------------------------ shared machinery
    def _initial(self, q0: np.ndarray, qd0: np.ndarray) -> np.ndarray:
        """c(0): the law's own state, then (feedforward 'estimate') the handed velocity."""
        own = np.asarray(self._start(q0, qd0), dtype=float).reshape(-1)
        self._own = own.size
        if self.params["feedforward"] == "estimate":
            return np.concatenate([own, qd0])
        return own.copy()

    def estimator_input(self, k: KinematicState, c: np.ndarray) -> np.ndarray:
        """What the estimator is handed as omega_d [rad/s]: the followed estimate or (15)'s.

        The paper's filter (23)-(24) estimates q' only while |omega_d - q'| stays inside the
        linear part of tanh (below ~1 rad/s per joint): its law (19) keeps it there, a law
        that lets q' and omega_d differ (the flywheel's start, a timed reference, a blocked
        arm) hands it a velocity close to q' instead: its own estimate, followed at rate a_f
        (w' = a_f (vartheta - w); with the filter's xi' = -A tanh(xi) + A (w - q') the pair is
        a stable second-order loop for every a_f, A > 0).
        """
        if self.params["feedforward"] == "estimate":
            return c[self._own:]
        return k.omega_d

    def evaluate(self, t: float, q: np.ndarray, k: KinematicState, c: np.ndarray,
                 xi_of) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool,
                                 np.ndarray, np.ndarray]:
        """The law at one instant given the estimator (shared by the step and the ODE).

        Args:
            t: the law's clock [s].
            q: joint positions (n,) [rad].
            k: the kinematic state of :meth:`law_kinematics`.
            c: the state (own, then the handed velocity).
            xi_of: the estimator's xi for a handed omega_d (``w -> xi``).

        Returns:
            (w: the handed omega_d, xi_e: the estimator's xi = w - vartheta, xi = omega_d -
            vartheta (as logged), tau [N m], saturated, tau_model [N m], dc/dt).
        """
        w = self.estimator_input(k, c)
        xi_e = xi_of(w)
        theta = w - xi_e
        xi = k.omega_d - theta
        own = c[: self._own]
        tau, tau_model, sat, dc = self.command(t, q, k, xi, own)
        if self.params["feedforward"] == "estimate":
            dc = np.concatenate([np.asarray(dc, dtype=float).reshape(-1),
                                 self.params["feedforward_rate"] * (theta - w)])
        return w, xi_e, xi, tau, sat, tau_model, dc

    def continuous_start(self, q0: np.ndarray, qd0: np.ndarray | None
                         ) -> tuple[np.ndarray, KinematicState]:
        """Start a continuous-time run: (c(0), the kinematic state at q0, t = 0)."""
        q0 = self._check_q(q0)
        qd = np.zeros(self.n) if qd0 is None else self._vector(qd0, "qdot0")
        c0 = self._initial(q0, qd)
        self._c = c0.copy()
        return c0, self.law_kinematics(0.0, q0, c0)

    def command(self, t: float, q: np.ndarray, k: KinematicState, xi: np.ndarray,
                c: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, np.ndarray]:
        """:meth:`law_command` with the torque limit and the finiteness check.

        Args:
            t: the law's clock [s].
            q: joint positions (n,) [rad].
            k: the kinematic state.
            xi: omega_d - vartheta (n,) [rad/s].
            c: the law's own state (without the handed velocity).

        Returns:
            (tau [N m], tau_model [N m], saturated, dc/dt of the own state).

        Raises:
            ControllerError: a non-finite torque.
        """
        tau, tau_model, dc = self.law_command(t, q, k, xi, c)
        tau, saturated = self._limit_torque(tau, q, f"controller '{self.name}': the torque")
        return tau, tau_model, saturated, dc

    def reset(self, q0: np.ndarray, qdot0: np.ndarray | None = None) -> StepOutput:
        """Start a run at the first measurement q0 [rad] (t = 0) and compute its torque.

        Args:
            q0: measured joint positions (n,) [rad].
            qdot0: the estimator's initial velocity estimate vartheta(0) (n,) [rad/s];
                default zeros (at rest).
        """
        q0 = self._check_q(q0)
        qd0 = np.zeros(self.n) if qdot0 is None else self._vector(qdot0, "qdot0")
        self._t = 0.0
        self._c = self._initial(q0, qd0)
        self._dc = None
        k = self.law_kinematics(0.0, q0, self._c)
        self.estimator.reset(q0, self.estimator_input(k, self._c), qd0)
        self._ready = True
        self._compiled = None  # the NumPy path (docs/CONTRACTS.md "Compiled kernels")
        return self._output(q0, k, 0.0, qd0)

    def step(self, q_measured: np.ndarray, dt: float, qdot_measured: np.ndarray | None = None
             ) -> StepOutput:
        """One control period: positions in, torque out (the law's state advanced by dt).

        The state takes one explicit Euler step of dt with the previous sample's derivative
        (the handed velocity the exact step of its linear follower: w += (1 - exp(-a_f dt))
        (vartheta - w)), then the torque is computed at the new sample.

        Args:
            q_measured: joint positions (n,) [rad].
            dt: time since the previous call [s] (>= 0).
            qdot_measured: read only by the ``velocity`` reference estimator.
        """
        if not self._ready:
            raise NotResetError("call reset(q0) with the first measurement before step()")
        q = self._check_q(q_measured)
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise NonFiniteInputError(f"dt must be finite and >= 0 [s]; got {dt}")
        if self._dc is not None and self._c.size:
            c, dc, o = self._c.copy(), self._dc, self._own
            c[:o] = self._clamp_state(c[:o] + dt * dc[:o])
            if c.size > o:
                a = self.params["feedforward_rate"]
                c[o:] += (-math.expm1(-a * dt) / a) * dc[o:]
            self._c = c
        self._t += dt
        return self._output(q, self.law_kinematics(self._t, q, self._c), dt, qdot_measured)

    def _output(self, q: np.ndarray, k: KinematicState, dt: float, qdot) -> StepOutput:
        est = self.estimator
        w, xi_e, xi, tau, sat, tau_model, dc = self.evaluate(
            self._t, q, k, self._c, lambda w: est.update(q, w, dt, qdot).copy())
        self._dc = dc
        return StepOutput(tau, k.omega_d, np.zeros(self.n), k.v, k.y.copy(), xi, tau_model,
                          sat, k.sigma_min, k.lambda2, k.scale)

    @property
    def state(self) -> np.ndarray:
        """The law's state now (a copy: its own state, then the handed velocity)."""
        return self._c.copy()

    @property
    def time(self) -> float:
        """The law's clock [s] (0 at reset, advanced by each step's dt)."""
        return self._t

    def velocity_field_at(self, q: np.ndarray) -> np.ndarray:
        """omega_d(q) of (15) on the second workspace (does not disturb the main one) [rad/s]."""
        ws, self._ws = self._ws, self._ws_fd
        try:
            return self.resolve(q).omega_d.copy()
        finally:
            self._ws = ws

    def field_rate(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """d/dt omega_d(q(t)) along qdot = u: (d omega_d / dq) u [rad/s^2], central differences.

        The step is FD_STEP [rad] along u (the optimum of truncation against rounding, as the
        paper controller's finite-difference J^+ derivative); exact enough (~1e-9 relative)
        for the law's coupling, whose energy identity does not depend on it.
        """
        from pvfc.controller import FD_STEP

        speed = math.sqrt(float(u @ u))
        if speed == 0.0:
            return np.zeros(self.n)
        d = u * (FD_STEP / speed)
        plus = self.velocity_field_at(q + d)
        minus = self.velocity_field_at(q - d)
        return (plus - minus) * (speed / (2.0 * FD_STEP))

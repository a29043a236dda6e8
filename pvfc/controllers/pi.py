"""A model-free proportional-integral velocity field law on the estimated joint velocity.

The law (issue 31; the paper's Introduction cites a PI velocity field controller that needs no
robot model, its reference [6], whose exact form is not available here)::

    tau = K_p (omega_d - vartheta) + K_i integral_0^t (omega_d - vartheta) dt  [+ g(q)]
        = K_p xi + K_i c,        c' = xi,  c(0) = 0

with omega_d = J(q)^+ v(h(q)) the paper's kinematic control (15) and xi = omega_d - vartheta
(20) from any pvfc estimator (the paper's filter by default). It is the inner velocity loop of
industrial drives (the PI velocity loops of the paper's Section 4 remark, its [26, 27]) fed
with the field's joint velocity: no inertia, Coriolis or friction model; only the kinematics
(h, J) for (15), and optionally the gravity g(q) of the model (``gravity: true``). Without the
gravity term the integral takes over the gravity load, so the joint velocity error tends to 0
only where omega_d is constant along the motion (a slowly varying field): a steady velocity
error remains on a curved path, and it shrinks as K_p grows.

Gains: ``Kp`` [N m s/rad] and ``Ki`` [N m/rad] per joint, or (when null) from ``bandwidth``
wb [1/s] and the inertia diagonal at the start, K_p = wb M_ii(q0), K_i = K_p wb / 4 (the
critically damped PI on a joint of inertia M_ii: M s^2 + K_p s + K_i = M (s + wb/2)^2). That
default reads the model once at the start; given gains the law uses none.
``integral_limit`` [N m] clamps |K_i c_i| (anti-windup by clamping the state): by default
(``"effort"``) the joint's effort limit (URDF ``<limit effort>``; joints without one unbounded),
so a held or blocked arm cannot wind the integral past what the joint can apply (unbounded, it
reached 1628 N m on the paper's arm and 7008 N m on the Panda in the baselines study); a
number or one per joint [N m] sets it; ``null`` removes it.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from pvfc.controllers.base import ControllerParam, FeedbackLaw


class PIVelocityField(FeedbackLaw):
    """tau = K_p xi + K_i integral(xi) dt [+ g(q)], xi = omega_d - vartheta; see the module."""

    name: ClassVar[str] = "pi"
    description: ClassVar[str] = (
        "model-free proportional-integral velocity field law on the estimated velocity")
    PARAMS: ClassVar[dict[str, ControllerParam]] = {
        "Kp": ControllerParam("N m s/rad", None, "proportional gain (null: bandwidth x "
                              "M_ii(q0))", nullable=True, per_joint=True),
        "Ki": ControllerParam("N m/rad", None, "integral gain (null: Kp x bandwidth / 4)",
                              nullable=True, per_joint=True),
        "bandwidth": ControllerParam("1/s", 100.0, "wb of the default gains"),
        "gravity": ControllerParam("", False, "add the model's g(q) (false: model-free)",
                                   kind="bool"),
        "integral_limit": ControllerParam("N m", "effort", "bound on |K_i integral| per joint "
                                          "('effort': the joint's effort limit; null: none)",
                                          nullable=True, per_joint=True, choices=("effort",)),
    }

    def _start(self, q0: np.ndarray, qd0: np.ndarray) -> np.ndarray:
        n, p = self.n, self.params
        wb = p["bandwidth"]
        if p["Kp"] is None or p["Ki"] is None:
            self._ws.set_q(q0)
            diag = np.diag(self._ws.mass()).copy()
        Kp = wb * diag if p["Kp"] is None else np.broadcast_to(p["Kp"], (n,))
        Ki = Kp * wb / 4.0 if p["Ki"] is None else np.broadcast_to(p["Ki"], (n,))
        self.Kp = np.asarray(Kp, dtype=float).copy()
        self.Ki = np.asarray(Ki, dtype=float).copy()
        lim = p["integral_limit"]
        if isinstance(lim, str):  # "effort": the joint's limit (+inf where the URDF has none)
            lim = np.asarray(self.robot.effort_limit, dtype=float)
        self._c_max = None if lim is None else np.broadcast_to(lim, (n,)) / self.Ki
        return np.zeros(n)

    def _clamp_state(self, c: np.ndarray) -> np.ndarray:
        return c if self._c_max is None else np.clip(c, -self._c_max, self._c_max)

    def law_command(self, t, q, k, xi, c):
        """tau = K_p xi + K_i c [+ g(q)], c' = xi (held at the integral limit)."""
        model = self._ws.gravity().copy() if self.params["gravity"] else np.zeros(self.n)
        tau = self.Kp * xi + self.Ki * c + model
        dc = xi.copy()
        if self._c_max is not None:  # no integration beyond the bound (continuous mode)
            dc[(c >= self._c_max) & (dc > 0)] = 0.0
            dc[(c <= -self._c_max) & (dc < 0)] = 0.0
        return tau, model, dc

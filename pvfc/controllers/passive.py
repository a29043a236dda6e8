"""Passive velocity field control (PVFC): the arm augmented with a fictitious flywheel.

Source: P. Y. Li and R. Horowitz, "Passive velocity field control of mechanical manipulators",
IEEE Transactions on Robotics and Automation 15(4), 751-763, 1999; the same law in its geometric
form in "Passive velocity field control (PVFC): Part I - Geometry and robustness", IEEE
Transactions on Automatic Control 46(9), 2001. Implemented as follows (their notation; the
joint velocity field is the paper's kinematic control (15), V(q) = omega_d(q) = J(q)^+ v(h(q));
equation numbers of the sources are not quoted here: their text was not at hand).

**Augmented system.** The arm (2) without friction and with gravity compensated, and a
flywheel of constant inertia M_F with speed q_F' (its angle plays no part):

    Mbar(q) qbar'' + Cbar(q, qbar') qbar' = taubar + taubar_e,
    Mbar = diag(M(q), M_F),  Cbar = diag(C(q, q'), 0),  qbar' = (q', q_F').

Its kinetic energy is E = (1/2) qbar'^T Mbar qbar'. **Augmented field**, chosen so that its
kinetic energy is a constant Ebar::

    Vbar(q) = (V(q), V_F(q)),  V_F = sqrt((2 / M_F) (Ebar - (1/2) V^T M V)).

**Control law** (``gain`` is gamma0 = 2 Ebar gamma [1/s])::

    taubar = (1 / (2 Ebar)) (w Pbar^T - Pbar w^T) qbar' + gamma (Pbar p^T - p Pbar^T) qbar'
    Pbar = Mbar Vbar          (the desired momentum)
    p    = Mbar qbar'         (the momentum)
    w    = Mbar Vbar' + Cbar(q, qbar') Vbar,   Vbar' = (dVbar/dq) q'

with the flywheel rows w_F = M_F V_F' = -(V^T w_arm) / V_F (from d/dt (Vbar^T Mbar Vbar) = 0).
Both matrices are skew-symmetric, so qbar'^T taubar = 0: the law neither supplies nor takes
energy, and E is conserved when taubar_e = 0 (the property the tests check); with an external
torque, dE/dt = q'^T tau_e: the closed loop is passive with respect to the environment. On the
field (qbar' = Vbar) the first term is the inverse dynamics Mbar Vbar' + Cbar Vbar; the second
turns qbar' towards Vbar (it converges to beta Vbar with beta = sqrt(E / Ebar)).

**What is applied** to the arm: tau = taubar_arm + g(q) + F_v vartheta, with the gravity of
the model and the controller's model of the viscous friction (``controller.friction``; 0 drops
it) along the velocity estimate; the flywheel is the law's state, q_F'' = taubar_F / M_F.

**Velocity**: q' is the estimator's vartheta = omega_d - xi (any pvfc estimator; the true
velocity with ``estimator.type: velocity``): the energy identity holds for the law's own
vartheta exactly, for the arm's true velocity only when vartheta = q'.

Choices the source leaves open, stated: M_F = 1 kg m^2 (the law depends on M_F q_F'^2 only);
Ebar (``energy`` [J]) defaults to ``energy_factor`` x the largest (1/2) V^T M V along the
field's kinematic flow q' = V(q) from q0 (:meth:`PassiveVelocityField.flow_energy`: the arm's
kinetic energy where it follows the field), and at least (1 + 1e-3) x the kinetic energy of the
initial estimate; q_F'(0) makes E(0) = Ebar.
Where (1/2) V^T M V > Ebar the flywheel field V_F is clipped at 0 (and w_F = 0): the law stays
power-less, the arm then moves slower than the field. V' is a central difference along q'
(:meth:`~pvfc.controllers.base.FeedbackLaw.field_rate`).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from pvfc.controllers.base import ControllerParam, FeedbackLaw

#: the flywheel's inertia M_F [kg m^2] (the law depends on M_F q_F'^2 only)
FLYWHEEL_INERTIA = 1.0
#: below this flywheel field speed V_F [rad/s] its rate w_F is taken as 0 (V_F is clipped)
VF_FLOOR = 1e-9


class PassiveVelocityField(FeedbackLaw):
    """Li-Horowitz passive velocity field control (IEEE T-RA 15(4), 1999); see the module.

    ``controller.params``: ``gain`` gamma0 [1/s], ``energy`` Ebar [J] (null: derived),
    ``energy_factor`` [1], ``gravity`` (compensate g(q) with the model).
    """

    name: ClassVar[str] = "passive"
    description: ClassVar[str] = (
        "Li-Horowitz passive velocity field control: flywheel-augmented, energy-conserving "
        "coupling (IEEE T-RA 1999)")
    PARAMS: ClassVar[dict[str, ControllerParam]] = {
        "gain": ControllerParam("1/s", 20.0, "gamma0 = 2 Ebar gamma: rate at which the "
                                "velocity turns towards the augmented field"),
        "energy": ControllerParam("J", None, "augmented kinetic energy Ebar (null: "
                                  "energy_factor x the field flow's largest kinetic energy)",
                                  nullable=True),
        "energy_factor": ControllerParam("", 2.0, "Ebar / max (1/2) V^T M V along the field's "
                                         "flow from q0, when energy is null"),
        "gravity": ControllerParam("", True, "add the model's g(q)", kind="bool"),
    }

    def flow_energy(self, q0: np.ndarray) -> float:
        """The largest (1/2) V^T M V along the field's kinematic flow q' = V(q) from q0 [J].

        The flow is integrated by Heun's method (step 2 ms) over 1.5 x the curve's length /
        v_nom (at most 5 s; 1 s for a field without a curve): the arm's kinetic energy where
        it follows the field exactly, which Ebar must exceed.
        """
        pts = np.asarray(self.field.curve_points(512), dtype=float)
        speed = max(float(self.field.nominal_speed), 1e-9)
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))) if pts.ndim == 2 \
            and pts.shape[0] > 1 else 0.0
        horizon = min(5.0, 1.5 * length / speed) if length > 0 else 1.0
        h = 2e-3
        q = np.array(q0, dtype=float)
        best = 0.0
        from pvfc.exceptions import PvfcError

        try:
            for _ in range(max(1, int(horizon / h))):
                V = self.velocity_field_at(q)
                self._ws_fd.set_q(q)
                best = max(best, 0.5 * float(V @ self._ws_fd.mass() @ V))
                V2 = self.velocity_field_at(q + h * V)
                q = q + 0.5 * h * (V + V2)
        except PvfcError:  # the flow left the field's domain: what was seen so far
            pass
        return best

    def _start(self, q0: np.ndarray, qd0: np.ndarray) -> np.ndarray:
        self._ws.set_q(q0)
        M = self._ws.mass()
        kinetic0 = 0.5 * float(qd0 @ M @ qd0)
        e = self.params["energy"]
        if e is None:
            e = self.params["energy_factor"] * self.flow_energy(q0)
        self.energy = max(float(e), (1.0 + 1e-3) * kinetic0, 1e-12)
        self.flywheel_inertia = FLYWHEEL_INERTIA
        wf0 = math.sqrt(2.0 * (self.energy - kinetic0) / FLYWHEEL_INERTIA)
        return np.array([wf0])

    def augmented_energy(self, M: np.ndarray, qd: np.ndarray, wf: float) -> float:
        """E = (1/2) q'^T M q' + (1/2) M_F q_F'^2 [J]."""
        return 0.5 * float(qd @ M @ qd) + 0.5 * FLYWHEEL_INERTIA * wf * wf

    def coupling(self, q: np.ndarray, V: np.ndarray, qd: np.ndarray, wf: float
                 ) -> tuple[np.ndarray, float]:
        """taubar at q [rad] for the arm field V (n,) [rad/s], velocity qd [rad/s], q_F' [rad/s].

        Must follow a kinematics pass at q on the controller's workspace.

        Returns:
            (taubar_arm (n,) [N m], taubar_F [N m]); qbar'^T taubar = 0 up to rounding.
        """
        ws = self._ws
        M = ws.mass().copy()
        C = ws.coriolis(qd)
        MF, E = FLYWHEEL_INERTIA, self.energy
        Vdot = self.field_rate(q, qd)
        MV = M @ V
        w_arm = M @ Vdot + C @ V
        VF2 = 2.0 * (E - 0.5 * float(V @ MV)) / MF
        VF = math.sqrt(VF2) if VF2 > 0.0 else 0.0
        w_F = -float(V @ w_arm) / VF if VF > VF_FLOOR else 0.0
        P_arm, P_F = MV, MF * VF
        p_arm, p_F = M @ qd, MF * wf
        P_qd = float(P_arm @ qd) + P_F * wf      # Pbar^T qbar'
        w_qd = float(w_arm @ qd) + w_F * wf      # w^T qbar'
        p_qd = float(p_arm @ qd) + p_F * wf      # p^T qbar' = 2 E
        c1 = 1.0 / (2.0 * E)
        gamma = self.params["gain"] / (2.0 * E)
        tau_arm = c1 * (w_arm * P_qd - P_arm * w_qd) + gamma * (P_arm * p_qd - p_arm * P_qd)
        tau_F = c1 * (w_F * P_qd - P_F * w_qd) + gamma * (P_F * p_qd - p_F * P_qd)
        return tau_arm, tau_F

    def law_command(self, t, q, k, xi, c):
        """tau = taubar_arm + g(q) + F_v vartheta; the flywheel's rate q_F'' = taubar_F / M_F."""
        theta = k.omega_d - xi  # the velocity estimate vartheta (20)
        wf = float(c[0])
        tau_arm, tau_F = self.coupling(q, k.omega_d, theta, wf)
        model = np.zeros(self.n)
        if self.params["gravity"]:
            model = model + self._ws.gravity()
        if self._use_friction:
            model = model + self.F_v * theta
        return tau_arm + model, model, np.array([tau_F / FLYWHEEL_INERTIA])

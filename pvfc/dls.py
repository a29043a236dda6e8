"""Damped least-squares right pseudoinverse of a task Jacobian and its time derivative.

For a task Jacobian J (m x n, m <= n) the right pseudoinverse used by the kinematic control (15)
is J^+ = J^T G with G = (J J^T + lambda^2 I)^-1. The damping lambda^2 is a function of the
smallest singular value sigma of J (Section 4 of the paper: damped least squares near
singularities, Nakamura/Chiaverini style)::

    lambda^2 = 0                                       if sigma >= epsilon
    lambda^2 = lambda_max^2 (1 - (sigma/epsilon)^2)^2  if sigma <  epsilon

so J^+ is exactly the paper's J^T (J J^T)^-1 away from singularities, and lambda^2 is C^1 in
sigma. The time derivative along qdot = w follows from d(J^T G) = dJ^T G - J^T G (dJ J^T + J dJ^T
+ d(lambda^2) I) G; with d(sigma^2)/dt = 2 u^T dJ J^T u (u the unit eigenvector of J J^T for
sigma^2) we get d(lambda^2)/dt = -4 lambda_max^2 (1 - sigma^2/epsilon^2)/epsilon^2 u^T dJ J^T u,
which needs no division by sigma.

Units: for position tasks J maps [rad/s] to [m/s], so sigma, epsilon and lambda are in [m]
(per rad). For pose tasks the rows mix [m] and [rad]; the same thresholds then apply to a mixed
quantity (scale the task if that matters).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from pvfc.exceptions import InvalidGainError, SingularityError


class Damping(NamedTuple):
    """Damping schedule of the pseudoinverse.

    Attributes:
        epsilon: singular value below which damping starts [m]; 0 disables damping (then an
            exactly singular J raises :class:`SingularityError`).
        lambda_max: damping reached at sigma = 0 [m].
    """

    epsilon: float = 0.02
    lambda_max: float = 0.02

    def validated(self) -> Damping:
        """Return self after checking the values (both >= 0 and finite; lambda_max > 0 if on)."""
        eps, lam = float(self.epsilon), float(self.lambda_max)
        if not (math.isfinite(eps) and math.isfinite(lam)) or eps < 0 or lam < 0:
            raise InvalidGainError(
                "controller.damping: epsilon and lambda_max must be finite and >= 0 [m]; "
                f"got epsilon={self.epsilon}, lambda_max={self.lambda_max}"
            )
        if eps > 0 and lam == 0:
            raise InvalidGainError(
                "controller.damping: lambda_max must be > 0 when epsilon > 0 "
                "(set epsilon: 0 to disable damping)"
            )
        return Damping(eps, lam)


class Gram(NamedTuple):
    """The damped inverse Gram matrix of J at one configuration.

    Attributes:
        G: (J J^T + lambda^2 I)^-1, shape (m, m).
        sigma_min: smallest singular value of J [m].
        lambda2: the damping lambda^2 [m^2].
        dlambda2_coef: d(lambda^2)/dt = dlambda2_coef * (u^T dJ J^T u); 0 when undamped.
        u_min: unit eigenvector of J J^T for sigma_min^2, shape (m,) (None when undamped).
    """

    G: np.ndarray
    sigma_min: float
    lambda2: float
    dlambda2_coef: float
    u_min: np.ndarray | None


#: sigma_min^2 / trace(J J^T) below which an undamped J counts as exactly singular.
SINGULAR_RTOL = 1e-14


def damped_gram(J: np.ndarray, damping: Damping) -> Gram:
    """Return the damped inverse Gram matrix (J J^T + lambda^2 I)^-1 and the damping data.

    Args:
        J: task Jacobian, shape (m, n), m <= n.
        damping: the schedule (validated).

    Raises:
        SingularityError: damping is disabled and J is (numerically) rank deficient.
    """
    JJt = J @ J.T
    m = JJt.shape[0]
    if m == 1:
        s2 = float(JJt[0, 0])
        u = np.ones(1)
    elif m == 2:
        a, b, c = float(JJt[0, 0]), float(JJt[0, 1]), float(JJt[1, 1])
        mean = 0.5 * (a + c)
        rad = math.hypot(0.5 * (a - c), b)
        s2 = max(mean - rad, 0.0)
        u = None
    else:
        w, U = np.linalg.eigh(JJt)
        s2 = max(float(w[0]), 0.0)
        u = U[:, 0]
    sigma = math.sqrt(s2)
    eps, lam_max = damping
    if sigma >= eps:  # includes eps == 0: undamped
        trace = float(np.trace(JJt))
        if eps == 0.0 and s2 <= SINGULAR_RTOL * max(trace, 1e-300):
            raise SingularityError(
                f"the task Jacobian is singular (smallest singular value {sigma:.3g}) and "
                "damping is disabled (controller.damping.epsilon = 0); enable damping or keep "
                "the field's region away from singular configurations"
            )
        lam2, coef = 0.0, 0.0
    else:
        r = 1.0 - s2 / (eps * eps)
        lam2 = lam_max * lam_max * r * r
        coef = -4.0 * lam_max * lam_max * r / (eps * eps)
    if m == 2:
        a2, c2 = a + lam2, c + lam2
        det = a2 * c2 - b * b
        G = np.array([[c2, -b], [-b, a2]]) / det
        if coef != 0.0:
            # eigenvector of [[a, b], [b, c]] for the smaller eigenvalue s2
            v1 = np.array([b, s2 - a]) if abs(s2 - a) + abs(b) > abs(s2 - c) else np.array(
                [s2 - c, b]
            )
            nv = math.hypot(v1[0], v1[1])
            u = v1 / nv if nv > 0 else np.array([1.0, 0.0])
    elif m == 1:
        G = np.array([[1.0 / (s2 + lam2)]])
    else:
        G = (U * (1.0 / (w + lam2))) @ U.T
    return Gram(G, sigma, lam2, coef, u if coef != 0.0 else None)


def pinv(J: np.ndarray, damping: Damping = Damping()) -> np.ndarray:
    """Damped right pseudoinverse J^+ = J^T (J J^T + lambda^2 I)^-1, shape (n, m)."""
    return J.T @ damped_gram(J, damping.validated()).G

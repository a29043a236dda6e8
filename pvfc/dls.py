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


#: the default schedule: damping below sigma_min = 0.02 m, up to lambda = 0.02 m
DEFAULT_DAMPING = Damping()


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

    For m <= 3 everything is closed-form scalar math (no LAPACK call: at these sizes a
    ``numpy.linalg`` call costs more than the whole formula): m = 2 by the 2 x 2 eigenvalue
    formula and the adjugate; m = 3 by the trigonometric formula for the smallest eigenvalue of
    a symmetric 3 x 3 matrix and, when undamped, the adjugate (the damped case, rare, takes
    ``eigh`` for an accurate eigenvector). Larger m use ``eigh``.

    Args:
        J: task Jacobian, shape (m, n), m <= n.
        damping: the schedule (validated).

    Raises:
        SingularityError: damping is disabled and J is (numerically) rank deficient.
    """
    JJt = J @ J.T
    m = JJt.shape[0]
    eps, lam_max = damping
    if m == 2:
        return _gram2(JJt, eps, lam_max)
    if m == 3:
        g = _gram3_undamped(JJt, eps)
        if g is not None:
            return g
    if m == 1:
        s2 = float(JJt[0, 0])
        sigma = math.sqrt(max(s2, 0.0))
        lam2, coef = _schedule(s2, sigma, s2, eps, lam_max)
        return Gram(np.array([[1.0 / (s2 + lam2)]]), sigma, lam2, coef,
                    np.ones(1) if coef != 0.0 else None)
    w, U = np.linalg.eigh(JJt)
    s2 = max(float(w[0]), 0.0)
    sigma = math.sqrt(s2)
    lam2, coef = _schedule(s2, sigma, float(np.trace(JJt)), eps, lam_max)
    G = (U * (1.0 / (w + lam2))) @ U.T
    return Gram(G, sigma, lam2, coef, U[:, 0] if coef != 0.0 else None)


def _schedule(s2: float, sigma: float, trace: float, eps: float, lam_max: float
              ) -> tuple[float, float]:
    """(lambda^2, dlambda2_coef) for smallest squared singular value s2 [m^2] (see module)."""
    if sigma >= eps:  # includes eps == 0: undamped
        if eps == 0.0 and s2 <= SINGULAR_RTOL * max(trace, 1e-300):
            raise SingularityError(
                f"the task Jacobian is singular (smallest singular value {sigma:.3g}) and "
                "damping is disabled (controller.damping.epsilon = 0); enable damping or keep "
                "the field's region away from singular configurations"
            )
        return 0.0, 0.0
    r = 1.0 - s2 / (eps * eps)
    return lam_max * lam_max * r * r, -4.0 * lam_max * lam_max * r / (eps * eps)


def _gram2(JJt: np.ndarray, eps: float, lam_max: float) -> Gram:
    """m = 2: :func:`gram2_scalar` packed into a :class:`Gram`."""
    (a, b), (_, c) = JJt.tolist()
    g11, g12, g22, sigma, lam2, coef, u1, u2 = gram2_scalar(a, b, c, eps, lam_max)
    G = np.array((g11, g12, g12, g22)).reshape(2, 2)
    return Gram(G, sigma, lam2, coef, np.array((u1, u2)) if coef != 0.0 else None)


def gram2_scalar(
    a: float, b: float, c: float, eps: float, lam_max: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """The damped inverse Gram matrix of a 2-row Jacobian in plain floats.

    Args:
        a: entry (1, 1) of J J^T = [[a, b], [b, c]] [m^2].
        b: entry (1, 2) [m^2].
        c: entry (2, 2) [m^2].
        eps: the :class:`Damping` threshold epsilon [m].
        lam_max: the :class:`Damping` lambda_max [m].

    Returns:
        ``(g11, g12, g22, sigma_min, lambda2, dlambda2_coef, u1, u2)``: G = [[g11, g12],
        [g12, g22]] = (J J^T + lambda^2 I)^-1, and (u1, u2) the unit eigenvector of J J^T for
        sigma_min^2 when damped ((0, 0) when undamped).

    Raises:
        SingularityError: damping is disabled and J is (numerically) rank deficient.
    """
    mean = 0.5 * (a + c)
    rad = math.hypot(0.5 * (a - c), b)
    s2 = mean - rad
    if s2 < 0.0:  # max(mean - rad, 0.0) without the builtin call
        s2 = 0.0
    sigma = math.sqrt(s2)
    if sigma >= eps > 0.0:  # undamped, the common case: what _schedule returns, inlined
        lam2 = coef = 0.0
    else:
        lam2, coef = _schedule(s2, sigma, a + c, eps, lam_max)
    a2, c2 = a + lam2, c + lam2
    det = a2 * c2 - b * b
    u1 = u2 = 0.0
    if coef != 0.0:
        # eigenvector of [[a, b], [b, c]] for the smaller eigenvalue s2
        if abs(s2 - a) + abs(b) > abs(s2 - c):
            v1, v2 = b, s2 - a
        else:
            v1, v2 = s2 - c, b
        nv = math.hypot(v1, v2)
        u1, u2 = (v1 / nv, v2 / nv) if nv > 0 else (1.0, 0.0)
    return c2 / det, -b / det, a2 / det, sigma, lam2, coef, u1, u2


def _gram3_undamped(JJt: np.ndarray, eps: float) -> Gram | None:
    """m = 3 away from the damping zone: closed forms; ``None`` if damping is needed.

    The smallest eigenvalue of the symmetric J J^T by the trigonometric (Cardano) formula,
    accurate to ~1e-16 of its largest; the inverse by the adjugate.
    """
    (a, d, e), (_, b, f), (_, _, c) = JJt.tolist()
    p1 = d * d + e * e + f * f
    tr = a + b + c
    if p1 == 0.0:
        s2 = min(a, b, c)
    else:
        qm = tr / 3.0
        aq, bq, cq = a - qm, b - qm, c - qm
        p = math.sqrt((aq * aq + bq * bq + cq * cq + 2.0 * p1) / 6.0)
        detB = (aq * (bq * cq - f * f) - d * (d * cq - f * e) + e * (d * f - bq * e)) / (p * p * p)
        r = min(max(0.5 * detB, -1.0), 1.0)
        s2 = qm + 2.0 * p * math.cos(math.acos(r) / 3.0 + _TWO_PI_3)
    s2 = max(s2, 0.0)
    sigma = math.sqrt(s2)
    if sigma < eps:
        return None
    _schedule(s2, sigma, tr, eps, 0.0)  # raises if exactly singular with damping off
    c00, c01, c02 = b * c - f * f, e * f - d * c, d * f - b * e
    c11, c12, c22 = a * c - e * e, d * e - a * f, a * b - d * d
    det = a * c00 + d * c01 + e * c02
    k = 1.0 / det
    G = np.array((c00 * k, c01 * k, c02 * k, c01 * k, c11 * k, c12 * k, c02 * k, c12 * k,
                  c22 * k)).reshape(3, 3)
    return Gram(G, sigma, 0.0, 0.0, None)


_TWO_PI_3 = 2.0 * math.pi / 3.0


def pinv(J: np.ndarray, damping: Damping = DEFAULT_DAMPING) -> np.ndarray:
    """Damped right pseudoinverse J^+ = J^T (J J^T + lambda^2 I)^-1, shape (n, m)."""
    return J.T @ damped_gram(J, damping.validated()).G

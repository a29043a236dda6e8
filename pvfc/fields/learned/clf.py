r"""The stabilising correction: a quadratic control Lyapunov function and a smooth projection.

After Khansari-Zadeh & Billard, "Learning control Lyapunov function to ensure stability of
dynamical system-based robot reaching motions", Robotics and Autonomous Systems 62(6),
752-765, 2014 (CLF-DM), with their learned Lyapunov function restricted to a quadratic form
:math:`V(x) = x^T P x` (x = position relative to the target [m]; P symmetric positive
definite, scaled to a largest eigenvalue of 1, so V is in [m^2]) and their pointwise
minimum-norm correction replaced by a C^1 one, so that the field has a continuous Jacobian.

The base field :math:`b(x) = f(x) - f(0)\,\varphi(x)` is the regression f with its residual
velocity at the target removed locally, :math:`\varphi = \exp(-|x|^2 / (2\ell^2))`.
With :math:`g = \nabla V = 2 P x`, the required decrease :math:`\rho(x) = c(x) V(x)`
(:math:`c(x) \ge c > 0` [1/s], larger away from the data, see :func:`clf_eval`) and
:math:`s = g^T b + 2\rho`, the field is

.. math::

    v(x) = b(x) - r(s, 2\rho)\, \frac{g}{|g|^2}, \qquad
    r(s, \delta) = \begin{cases} 0 & s \le 0 \\
        s^2 / (2\delta) & 0 < s < \delta \\
        s - \delta / 2 & s \ge \delta \end{cases}

:math:`r` is C^1 and :math:`s - r(s, \delta) \le \delta / 2` for every s, hence

.. math::  \dot V = g^T v = s - 2\rho - r \le -\rho \le -c V \le -c \lambda_{min}(P) |x|^2 ,

so the target is globally exponentially stable by construction (V decays at least as
:math:`e^{-ct}`), whatever the regression learned. Requiring the decrease in units of V
rather than |x|^2 keeps the correction's speed below :math:`c |x|` when P is elongated.
Where b already decreases V by at least 2 rho, r = 0 and v = b exactly: the correction only
acts where the regression would leave the Lyapunov function's sublevel sets.

At x = 0, v = 0; the correction vanishes in a neighbourhood of the target when the base's
linearisation there decreases V at a rate >= 2c V (checked and reported by the fit); otherwise
v is Lipschitz with a direction-dependent limit of its Jacobian, and the base's Jacobian is
returned at x = 0 exactly.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["clf_eval", "fit_quadratic_lyapunov", "ramp"]


def ramp(s: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return r(s, delta), dr/ds and dr/ddelta elementwise (delta > 0).

    Args:
        s: the violation s [m^2/s].
        delta: the width delta = 2 rho [m^2/s], positive.
    """
    mid = (s > 0.0) & (s < delta)
    hi = s >= delta
    # ratio = s / delta in [0, 1) where it is used; elsewhere a harmless 0
    ratio = np.divide(s, delta, out=np.zeros_like(s), where=mid)
    r = np.where(mid, 0.5 * s * ratio, np.where(hi, s - 0.5 * delta, 0.0))
    rs = np.where(mid, ratio, np.where(hi, 1.0, 0.0))
    rd = np.where(mid, -0.5 * ratio * ratio, np.where(hi, -0.5, 0.0))
    return r, rs, rd


def clf_eval(
    x: np.ndarray,
    f: np.ndarray,
    jf: np.ndarray | None,
    f0: np.ndarray,
    P: np.ndarray,
    c: float,
    ell: float,
    c_far: float = 0.0,
    q: np.ndarray | None = None,
    dq: np.ndarray | None = None,
    q0: float = 4.5,
    q_ref: float = 0.0,
    c_target: float = 0.0,
    ell_target: float = 1.0,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Apply the correction to a regression evaluated at many points.

    Args:
        x: positions relative to the target, shape (n, d) [m].
        f: the regression at x, shape (n, d) [m/s].
        jf: its Jacobian, shape (n, d, d) [1/s], or None (then no Jacobian is returned).
        f0: the regression at the target, shape (d,) [m/s].
        P: the Lyapunov matrix, shape (d, d), symmetric positive definite.
        c: the decrease rate c of V' <= -c V [1/s].
        ell: the length over which f(0) is removed [m].
        c_far: extra decrease rate away from the data [1/s]: the rate is
            c + c_far u^2 / (u^2 + q0^2) with u = max(q - q_ref, 0), q the outlyingness of
            :func:`~pvfc.fields.learned.gmm.outlyingness` (so starts far from the
            demonstrations, where the regression only extrapolates, converge briskly, while
            the rate on the demonstrations, where q <= q_ref, is c). C^1 in q.
        q: the outlyingness at x, shape (n,) (needed when c_far > 0).
        dq: its gradient, shape (n, d) [1/m] (needed for the Jacobian when c_far > 0).
        q0: the outlyingness beyond q_ref at which half of c_far applies (4.5: about 3
            standard deviations beyond the data).
        q_ref: the outlyingness up to which only c applies (the fit takes the 90th
            percentile of q over the demonstration samples).
        c_target: extra rate near the target [1/s]: c_target exp(-|x|^2 / (2 ell_target^2))
            is added to the rate, so that the last millimetres are covered briskly from
            every direction (the demonstrations reach the target from one side only).
        ell_target: its length [m].

    Returns:
        v of shape (n, d) [m/s] and dv/dx of shape (n, d, d) [1/s] (None without jf).
    """
    r2 = np.einsum("ni,ni->n", x, x)
    phi = np.exp(-r2 / (2.0 * ell * ell))
    b = f - phi[:, None] * f0[None, :]
    g = 2.0 * x @ P  # P symmetric
    gg = np.einsum("ni,ni->n", g, g)
    if c_far > 0.0 and q is not None:
        qp = np.maximum(q - q_ref, 0.0)  # 0 on the data: the extra rate acts only off it
        den = qp * qp + q0 * q0
        sig = qp * qp / den
        crate = c + c_far * sig
    else:
        sig = den = None
        crate = np.full(r2.shape, c)
    if c_target > 0.0:  # the final approach: a brisk rate within ~ell_target of the target
        near = np.exp(-r2 / (2.0 * ell_target * ell_target))
        crate = crate + c_target * near
    V = 0.5 * np.einsum("ni,ni->n", x, g)  # x^T P x
    rho = crate * V
    s = np.einsum("ni,ni->n", g, b) + 2.0 * rho
    at0 = gg <= 0.0
    delta = np.where(at0, 1.0, 2.0 * rho)
    r, rs, rd = ramp(np.where(at0, 0.0, s), delta)
    inv = np.divide(1.0, gg, out=np.zeros_like(gg), where=~at0)
    w = g * inv[:, None]  # g / |g|^2
    v = b - r[:, None] * w
    if jf is None:
        return v, None
    jb = jf + np.einsum("i,nj->nij", f0, x * (phi / (ell * ell))[:, None])
    twoP = 2.0 * P
    drho = crate[:, None] * g  # d rho / dx (dV/dx = g)
    if sig is not None and dq is not None:
        dsig = 2.0 * qp * q0 * q0 / (den * den)
        drho = drho + (c_far * V * dsig)[:, None] * dq
    if c_target > 0.0:
        drho = drho - (c_target * near * V / (ell_target * ell_target))[:, None] * x
    ds = b @ twoP + np.einsum("nji,nj->ni", jb, g) + 2.0 * drho  # ds/dx
    ddelta = 2.0 * drho
    dr = rs[:, None] * ds + rd[:, None] * ddelta
    eye = np.eye(x.shape[1])
    dw = np.einsum(
        "nij,jk->nik",
        eye[None, :, :] * inv[:, None, None] - 2.0 * np.einsum("ni,nj->nij", g, g)
        * (inv * inv)[:, None, None],
        twoP,
    )
    jac = jb - np.einsum("ni,nj->nij", w, dr) - r[:, None, None] * dw
    return v, jac


def _violation(P: np.ndarray, x: np.ndarray, xd: np.ndarray) -> float:
    """CLF-DM's objective: mean squared positive part of cos(angle(grad V, xdot))."""
    g = x @ P
    cosv = np.einsum("ni,ni->n", g, xd) / (
        np.linalg.norm(g, axis=1) * np.linalg.norm(xd, axis=1)
    )
    return float(np.mean(np.maximum(cosv, 0.0) ** 2) + 1e-3 * np.mean(cosv))


def _p_from(theta: float, log_ratio: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    R = np.array([[c, -s], [s, c]])
    lam = np.array([1.0, math.exp(-abs(log_ratio))])
    return (R * lam) @ R.T


def fit_quadratic_lyapunov(x: np.ndarray, xd: np.ndarray) -> tuple[np.ndarray, float]:
    """Choose P of V = x^T P x so that the demonstrations decrease V as much as possible.

    Minimises CLF-DM's violation measure (the mean of max(0, cos angle(grad V, xdot))^2 over
    the demonstration samples, plus a 1e-3 tie-break favouring a steep decrease) over
    P = R(theta) diag(1, lambda) R(theta)^T, 0 < lambda <= 1: a deterministic grid search
    (36 angles x 21 ratios) refined by Nelder-Mead. For d != 2, P = I (no search).

    Args:
        x: demonstration positions relative to the target, shape (n, d) [m].
        xd: demonstration velocities, shape (n, d) [m/s].

    Returns:
        P (d, d) with largest eigenvalue 1, and the violation measure at P.
    """
    keep = (np.linalg.norm(x, axis=1) > 1e-9) & (np.linalg.norm(xd, axis=1) > 1e-9)
    x, xd = x[keep], xd[keep]
    d = x.shape[1]
    if d != 2:
        P = np.eye(d)
        return P, _violation(P, x, xd)
    from scipy.optimize import minimize  # lazy

    best = (math.inf, 0.0, 0.0)
    for th in np.linspace(0.0, math.pi, 36, endpoint=False):
        for lr in np.linspace(0.0, 4.0, 21):
            val = _violation(_p_from(th, lr), x, xd)
            if val < best[0]:
                best = (val, float(th), float(lr))
    res = minimize(
        lambda z: _violation(_p_from(z[0], z[1]), x, xd),
        np.array(best[1:]),
        method="Nelder-Mead",
        options={"xatol": 1e-8, "fatol": 1e-12, "maxiter": 400},
    )
    z = res.x if res.fun < best[0] else np.array(best[1:])
    P = _p_from(float(z[0]), float(min(abs(z[1]), 8.0)))
    return P, _violation(P, x, xd)

"""Joint velocity limits in the law: a C^1 scaling of omega_d (``controller.velocity_limit``)."""

from __future__ import annotations

import math

import numpy as np

from pvfc.limits.exceptions import LimitError
from pvfc.limits.limit import Limit, Scaling

#: exponent of the smooth maximum r = ||omega / omega_max||_p (p even: C^infinity off 0)
P_NORM = 16
#: below r = R_ONSET the command passes unchanged (s = 1); above, the speed ratio is squeezed
#: smoothly towards 1
R_ONSET = 0.8
#: the scaled ratio's ceiling: omega_d stays below CEILING x the limit, leaving the joint
#: velocity loop's tracking error room inside the limit
CEILING = 0.95


_UNSCALED = Scaling(1.0, None)


class VelocityLimit(Limit):
    r"""Scale omega_d so that |omega_i| < omega_max,i on every joint, keeping its direction.

    With x_i = omega_i / omega_max,i over the joints with a (finite) limit, the speed ratio is
    the smooth maximum r = ||x||_p (p = :data:`P_NORM`; max |x_i| <= r <= n^(1/p) max |x_i|).
    The scaled ratio is the smooth saturation

    .. math::

        \sigma(r) = r \;(r \le r_0), \qquad
        \sigma(r) = r_0 + (c - r_0) \tanh\frac{r - r_0}{c - r_0} \;(r > r_0),

    with r_0 = :data:`R_ONSET` and the ceiling c = :data:`CEILING`: sigma is C^1 (in fact C^2) at
    r_0, increasing, and below c, so s = sigma(r) / r is C^1 in omega_d, equal to 1 while
    r <= r_0, and the scaled command has max_i |s x_i| <= s r = sigma(r) < c: inside every limit
    with a margin of 1 - c for the velocity loop's tracking error.

    Args:
        limits: omega_max, shape (n,) [rad/s] ([m/s] for prismatic joints); +inf: no limit on
            that joint.

    Raises:
        LimitError: a limit that is not > 0.
    """

    def __init__(self, limits: np.ndarray) -> None:
        lim = np.asarray(limits, dtype=float).reshape(-1)
        if lim.size == 0 or np.any(~(lim > 0)):
            raise LimitError(
                f"controller.velocity_limit must be > 0 on every joint [rad/s] (inf: none); got "
                f"{lim.tolist()}"
            )
        self.limits = lim
        self.active = np.isfinite(lim)
        self.inv = np.where(self.active, 1.0 / np.where(self.active, lim, 1.0), 0.0)
        k = int(self.active.sum())
        #: max |x_i| below which r <= r_0 surely (no scaling): the fast paths' test
        self.pass_ratio = R_ONSET / k ** (1.0 / P_NORM) if k else math.inf
        # per-joint speeds below which s = 1 surely, as floats for the per-step test
        self._pass = (self.pass_ratio * lim).tolist()

    @property
    def binds_anywhere(self) -> bool:
        """Whether any joint has a finite limit."""
        return bool(self.active.any())

    def ratio(self, omega: np.ndarray) -> tuple[float, np.ndarray | None]:
        """r = ||omega / omega_max||_p and dr/d omega (``None`` if r = 0), shape (n,)."""
        x = omega * self.inv
        mx = float(np.max(np.abs(x)))
        if mx == 0.0:
            return 0.0, None
        xn = x / mx
        xp = xn ** (P_NORM - 1)
        r = mx * float(xp @ xn) ** (1.0 / P_NORM)
        # dr/dx_i = (x_i / r)^(p - 1)
        return r, ((mx / r) ** (P_NORM - 1)) * xp * self.inv

    def scale(self, omega: np.ndarray) -> Scaling:
        """s(omega_d) in (0, 1] and ds/d omega_d (class docstring)."""
        # the common case first, in plain floats (a control step's hot path): every joint below
        # its pass speed, so r <= r_0 and s = 1
        for w, p in zip(omega.tolist(), self._pass, strict=True):
            if w > p or w < -p:
                break
        else:
            return _UNSCALED
        r, dr = self.ratio(omega)
        if r <= R_ONSET:
            return _UNSCALED
        w = CEILING - R_ONSET
        th = math.tanh((r - R_ONSET) / w)
        sig = R_ONSET + w * th
        dsig = 1.0 - th * th
        s = sig / r
        return Scaling(s, ((dsig * r - sig) / (r * r)) * dr)

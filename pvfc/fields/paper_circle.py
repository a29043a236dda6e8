"""The paper's circle field (Section 5), implemented literally with an analytic Jacobian."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from pvfc.capabilities import KERNEL
from pvfc.exceptions import FieldDomainError
from pvfc.fields.base import EvaluatedField, Region, check_direction, check_float, check_vector
from pvfc.fields.registry import register
from pvfc.kernels.programs import PAPER_CIRCLE, Leaf

__all__ = ["PaperCircleField"]

_sqrt, _exp = math.sqrt, math.exp  # global names for the hot _eval_floats


@register("paper_circle")
class PaperCircleField(EvaluatedField):
    r"""The circle field of the paper's Section 5 (2-D, exact formula).

    With :math:`f(y) = |y - y_c|^2 - r_0^2` and :math:`\nabla f = 2 (y - y_c)`:

    .. math::

        v(y) = -k(y) f(y) \nabla f + c(y) [-\partial f/\partial y_2,\;
        \partial f/\partial y_1]^T,

        k(y) = \frac{k_0}{|f| \, \|\nabla f\| + \varepsilon}, \qquad
        c(y) = \frac{v_0 e^{-C |f|}}{\|\nabla f\|}.

    On the circle the speed is exactly v0; the normal (approach) component
    :math:`k |f| \|\nabla f\|` is always below k0. ``direction: cw`` negates the
    circulation term (the paper's field turns counter-clockwise).

    Non-smooth set: the circle itself (|f| makes the Jacobian jump across it; where f
    evaluates to exactly 0, :meth:`jacobian` returns the one-sided limit from outside,
    f -> 0+; points computed on the circle have f = +-1e-17 after rounding and get the limit
    of that side). The velocity itself is continuous there. Undefined set: the
    centre (grad f = 0); within 1e-9 * radius of it every evaluation raises
    :class:`~pvfc.exceptions.FieldDomainError`.

    Args:
        center: circle centre (y_c1, y_c2) in the task plane [m].
        radius: circle radius r0 [m].
        k0: approach speed bound k0 [m/s].
        v0: speed on the circle v0 [m/s].
        C: decay rate of the circulation with |f| [m^-2].
        eps: regularisation of k(y), epsilon [m^3].
        direction: "ccw" (counter-clockwise, the paper's) or "cw".
    """

    #: a compiled kernel (the same formulas as ``_eval_floats``, the plain-float evaluation
    #: behind ``_eval``)
    capabilities: ClassVar[frozenset[str]] = frozenset({KERNEL})
    _kernel_evaluations = ("_eval", "_eval_floats")

    def __init__(
        self,
        center: Any = (0.26, 0.0),
        radius: float = 0.085,
        k0: float = 0.65,
        v0: float = 0.65,
        C: float = 50.0,  # the paper's symbol
        eps: float = 0.00075,
        direction: str = "ccw",
    ) -> None:
        t = "paper_circle"
        c = check_vector(t, "center", center, 2, unit="m")
        self._yc1, self._yc2 = float(c[0]), float(c[1])
        self._r0 = check_float(t, "radius", radius, unit="m", positive=True)
        self._k0 = check_float(t, "k0", k0, unit="m/s", positive=True)
        self._v0 = check_float(t, "v0", v0, unit="m/s", positive=True)
        self._C = check_float(t, "C", C, unit="m^-2", nonnegative=True)
        self._eps = check_float(t, "eps", eps, unit="m^3", positive=True)
        self._sigma = check_direction(t, "direction", direction)
        # the parameters in one tuple: one attribute lookup in the hot _eval_floats
        self._consts = (
            self._yc1, self._yc2, self._r0, self._k0, self._v0, self._C, self._eps, self._sigma
        )
        super().__init__(
            dim=2,
            nominal_speed=self._v0,
            size=self._r0,
            params={
                "center": [self._yc1, self._yc2],
                "radius": self._r0,
                "k0": self._k0,
                "v0": self._v0,
                "C": self._C,
                "eps": self._eps,
                "direction": direction,
            },
        )

    # ------------------------------------------------------------------ evaluation
    def _eval(self, y: Any, want_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        y1, y2 = self._check_y(y).tolist()
        r = self._eval_floats(y1, y2, want_jac)
        if not want_jac:
            return np.array(r), None
        v1, v2, j11, j12, j21, j22 = r
        return np.array((v1, v2)), np.array(((j11, j12), (j21, j22)))

    def _eval_floats(self, y1: float, y2: float, want_jac: bool = True) -> tuple[float, ...]:
        """The evaluation of :meth:`_eval` on plain floats, unchecked (y must be finite).

        The one implementation of the evaluation (the public methods check y, then call
        this); the compiled form (:mod:`pvfc.kernels`) repeats these formulas.

        Returns:
            ``(v1, v2)`` [m/s], then, if ``want_jac``, ``j11, j12, j21, j22`` of dv/dy [1/s]
            (row-major).

        Raises:
            FieldDomainError: y within 1e-9 r0 of the centre.
        """
        yc1, yc2, r0, k0, v0, C, eps, sg = self._consts
        e1 = y1 - yc1
        e2 = y2 - yc2
        r2 = e1 * e1 + e2 * e2
        rr = _sqrt(r2)
        if rr <= 1e-9 * r0:
            raise FieldDomainError(
                f"field 'paper_circle' is undefined at the circle's centre "
                f"({yc1}, {yc2}) m, where grad f = 0; got y = ({y1}, {y2})"
            )
        g = 2.0 * rr  # ||grad f||
        gx, gy = 2.0 * e1, 2.0 * e2  # grad f
        f = r2 - r0 * r0
        s = 1.0 if f >= 0.0 else -1.0  # d|f|/df (one-sided from outside on the circle)
        af = s * f
        den = af * g + eps
        k = k0 / den
        ex = _exp(-C * af)
        c = v0 * ex / g
        # v = -k f grad f + sigma c [-df/dy2, df/dy1]
        kf = k * f
        sc = sg * c
        v1 = -kf * gx - sc * gy
        v2 = -kf * gy + sc * gx
        if not want_jac:
            return v1, v2
        # gradients of the scalar factors
        dgx, dgy = gx / rr, gy / rr  # d||grad f||/dy = 2 e / |e|
        # dk = -k0/den^2 (g s grad f + |f| dg)
        kd = -k / den
        dkx = kd * (g * s * gx + af * dgx)
        dky = kd * (g * s * gy + af * dgy)
        # dc = c (-C s grad f - dg / g)
        dcx = c * (-C * s * gx - dgx / g)
        dcy = c * (-C * s * gy - dgy / g)
        # d(-k f grad f) = -(grad f (f dk + k grad f)^T + k f 2 I)
        ax = f * dkx + k * gx
        ay = f * dky + k * gy
        # + d(sigma c J grad f) = sigma (J grad f dc^T + c J 2 I), J grad f = (-gy, gx)
        return (
            v1,
            v2,
            -(gx * ax + 2.0 * kf) + sg * (-gy * dcx),
            -(gx * ay) + sg * (-gy * dcy - 2.0 * c),
            -(gy * ax) + sg * (gx * dcx + 2.0 * c),
            -(gy * ay + 2.0 * kf) + sg * (gx * dcy),
        )

    def _kernel_leaves(self):
        """The compiled form (:mod:`pvfc.kernels`): one leaf with the parameters."""
        return [Leaf(PAPER_CIRCLE, tuple(self._consts))]

    # ------------------------------------------------------------------ geometry
    def distance(self, y: Any) -> float:
        """Exact distance | |y - y_c| - r0 | to the circle [m].

        Args:
            y: task position (y1, y2) [m].
        """
        y1, y2 = self._check_y(y).tolist()
        return abs(math.hypot(y1 - self._yc1, y2 - self._yc2) - self._r0)

    def curve_points(self, n: int = 256) -> np.ndarray:
        """``n`` points equally spaced in angle on the circle (no repeat), shape (n, 2) [m].

        Args:
            n: number of points.
        """
        th = np.linspace(0.0, 2.0 * np.pi, int(n), endpoint=False)
        return np.column_stack(
            [self._yc1 + self._r0 * np.cos(th), self._yc2 + self._r0 * np.sin(th)]
        )

    def region(self) -> Region:
        """Square of half-width 2 r0 about the centre, minus the centre and the circle."""
        return Region(
            center=np.array([self._yc1, self._yc2]),
            half_widths=np.full(2, 2.0 * self._r0),
            excluded="the centre (|y - yc| < 0.05 r0) and the circle (||y - yc| - r0| < 1e-3 r0)",
        )

    def admissible(self, y: np.ndarray) -> bool:
        """Whether y is at least 0.05 r0 from the centre and 1e-3 r0 from the circle.

        Args:
            y: task position (y1, y2) [m].
        """
        rr = math.hypot(float(y[0]) - self._yc1, float(y[1]) - self._yc2)
        return rr > 0.05 * self._r0 and abs(rr - self._r0) > 1e-3 * self._r0

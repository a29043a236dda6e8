r"""Contour fields from implicit plane curves f(y) = 0: circle, ellipse, superellipse, Cassini.

The structure is the paper's (Section 5): a convergence term along -grad f plus a circulation
along the rotated gradient. Two changes make it usable for any curve:

* **Scaling.** For a curve other than a circle |f| is not a distance (and its units depend on
  how f is written), so the field uses the first-order signed distance
  :math:`d = f / \|\nabla f\|` [m]. Gains are then uniform along the curve and the same
  parameters mean the same thing for every curve.
* **Smoothness.** The paper's |f| makes the Jacobian jump across the curve; here both
  profiles are smooth in d, so the only non-smooth / undefined set is where grad f = 0.

With :math:`n = \nabla f / \|\nabla f\|` (outward normal, f < 0 inside) and the tangent
:math:`t = \sigma [-n_2, n_1]` (sigma = +1 counter-clockwise):

.. math::

    v(y) = -A \tanh(d / W)\, n + B \exp(-(d / W_c)^2)\, t .

On the curve (d = 0) the speed is exactly B (``speed``); the normal (approach) component
never exceeds A (``approach_speed``); near the curve the distance decays at the rate A / W.

Closed curves only. A figure-eight cannot be an implicit contour of this kind: at its
crossing grad f = 0, so the normal, the tangent and the direction of travel are undefined
there. Use two loops, or a 3-D curve field.

A new curve is a subclass that implements :meth:`ImplicitContourField._local` (about 20
lines, see ``pvfc.fields.examples``), or a :class:`FunctionContourField` built from callables.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from pvfc.capabilities import KERNEL
from pvfc.exceptions import FieldDomainError, FieldParameterError
from pvfc.fields._math import golden_section_min
from pvfc.fields.base import ContourField, Region, check_float, check_vector
from pvfc.fields.registry import register
from pvfc.kernels.programs import IMPLICIT2D, Leaf

__all__ = [
    "CassiniField",
    "CircleField",
    "EllipseField",
    "FunctionContourField",
    "ImplicitContourField",
    "SuperellipseField",
]

Local = tuple[Any, Any, Any, Any, Any, Any]


class ImplicitContourField(ContourField):
    """Base of the 2-D implicit contour fields (d = f / ||grad f||, n = grad f / ||grad f||).

    A subclass sets its frame with :meth:`_set_frame` (centre and rotation angle), stores its
    shape (and ``self._shape_params``), then calls ``super().__init__(**profile)``; it
    implements :meth:`_local` (f, its gradient and Hessian in the curve's own frame) and may
    override :meth:`_local_boundary` (points on the curve by polar angle; the default finds
    them by bisection along rays from the centre, which assumes a curve star-shaped about its
    centre with f < 0 at the centre).

    Non-smooth set: none; undefined set: the critical points of f (grad f = 0), where
    evaluations raise :class:`~pvfc.exceptions.FieldDomainError` (when ||grad f|| is below
    1e-12 of its median on the curve). The profile parameters are those of
    :class:`~pvfc.fields.base.ContourField`.
    """

    n_dense: int = 1024
    """Number of curve samples kept for the nearest-point search."""

    def _prepare(self) -> tuple[int, float]:
        t = self.label
        if not hasattr(self, "_ca"):
            self._set_frame((0.0, 0.0), 0.0)
        f0 = float(self._local(0.0, 0.0)[0])
        if not f0 < 0.0:
            raise FieldParameterError(
                f"field {t!r}: the centre must lie inside the curve (f(centre) < 0), "
                f"got f(centre) = {f0}"
            )
        phi = np.linspace(0.0, 2.0 * np.pi, self.n_dense, endpoint=False)
        U, V = self._local_boundary(phi)
        self._U = np.asarray(U, dtype=float)
        self._V = np.asarray(V, dtype=float)
        self._phi = phi
        _, fu, fv, *_ = self._local(self._U, self._V)
        gcurve = np.hypot(fu, fv)
        if not np.all(np.isfinite(gcurve)) or np.min(gcurve) <= 0.0:
            raise FieldParameterError(
                f"field {t!r}: grad f vanishes on the curve (a crossing or a cusp); a contour "
                "field needs a smooth closed curve"
            )
        self._g_min = float(np.min(gcurve))
        self._g_ref = float(np.median(gcurve))
        self._g_tiny = 1e-12 * self._g_ref
        seg = np.hypot(np.diff(self._U, append=self._U[:1]), np.diff(self._V, append=self._V[:1]))
        self._spacing = float(np.max(seg))
        pts = self._to_world(self._U, self._V)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self._bbox_c = 0.5 * (lo + hi)
        self._bbox_h = 0.5 * (hi - lo)
        return 2, float(np.max(self._bbox_h))

    # ------------------------------------------------------------------ subclass interface
    def _set_frame(self, center: Any, angle: float) -> None:
        """Place the curve's own frame: origin ``center`` [m], turned by ``angle`` [rad]."""
        self._c0, self._c1 = float(center[0]), float(center[1])
        self._ca, self._sa = math.cos(angle), math.sin(angle)

    @abc.abstractmethod
    def _local(self, u: Any, v: Any) -> Local:
        """Return (f, f_u, f_v, f_uu, f_uv, f_vv) at local coordinates (u, v) [m].

        Must accept floats and numpy arrays (use arithmetic and ``abs`` only) so that the
        boundary can be sampled in one call.
        """

    def _local_boundary(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points on the curve at polar angles ``phi`` about the local origin [m].

        Default: bisection on f along each ray (curve star-shaped about its centre).
        """
        c, s = np.cos(phi), np.sin(phi)
        hi = np.full(phi.shape, 1.0)
        for _ in range(80):
            out = np.asarray(self._local(hi * c, hi * s)[0], dtype=float) <= 0.0
            if not out.any():
                break
            hi = np.where(out, 2.0 * hi, hi)
        else:
            raise FieldParameterError(f"field {self.label!r}: the curve f = 0 is not bounded")
        lo = np.zeros_like(hi)
        for _ in range(64):
            mid = 0.5 * (lo + hi)
            inside = np.asarray(self._local(mid * c, mid * s)[0], dtype=float) < 0.0
            lo = np.where(inside, mid, lo)
            hi = np.where(inside, hi, mid)
        r = 0.5 * (lo + hi)
        return r * c, r * s

    # ------------------------------------------------------------------ frames
    def _to_local(self, x: float, y: float) -> tuple[float, float]:
        dx, dy = x - self._c0, y - self._c1
        return self._ca * dx + self._sa * dy, -self._sa * dx + self._ca * dy

    def _to_world(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        ca, sa = self._ca, self._sa
        return np.column_stack([self._c0 + ca * u - sa * v, self._c1 + sa * u + ca * v])

    def implicit(self, y: Any) -> tuple[float, np.ndarray, np.ndarray]:
        """Return f(y), grad f (2,) and the Hessian (2, 2) in the world frame.

        Args:
            y: task position [m].
        """
        x0, x1 = self._check_y(y).tolist()
        f, gx, gy, hxx, hxy, hyy = self._world(x0, x1)
        return f, np.array([gx, gy]), np.array([[hxx, hxy], [hxy, hyy]])

    def _world(self, x: float, y: float) -> tuple[float, float, float, float, float, float]:
        u, v = self._to_local(x, y)
        f, fu, fv, fuu, fuv, fvv = self._local(u, v)
        c, s = self._ca, self._sa
        gx = c * fu - s * fv
        gy = s * fu + c * fv
        hxx = c * c * fuu - 2.0 * c * s * fuv + s * s * fvv
        hyy = s * s * fuu + 2.0 * c * s * fuv + c * c * fvv
        hxy = c * s * (fuu - fvv) + (c * c - s * s) * fuv
        return f, gx, gy, hxx, hxy, hyy

    # ------------------------------------------------------------------ evaluation
    def _eval(self, y: Any, want_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        x0, x1 = self._check_y(y).tolist()
        f, gx, gy, hxx, hxy, hyy = self._world(x0, x1)
        g = math.hypot(gx, gy)
        if not g > self._g_tiny:
            raise FieldDomainError(
                f"field {self.label!r} is undefined at y = ({x0}, {x1}): grad f = 0 there "
                "(a critical point of the implicit function, e.g. the curve's centre)"
            )
        nx, ny = gx / g, gy / g
        d = f / g
        a, da, b, db = self._profile(d)
        sg = self._sigma
        tx, ty = -sg * ny, sg * nx
        v = np.array([-a * nx + b * tx, -a * ny + b * ty])
        if not want_jac:
            return v, None
        # H n, grad d = n - (d / g) H n, dn = (H - n (H n)^T) / g
        hnx = hxx * nx + hxy * ny
        hny = hxy * nx + hyy * ny
        rdg = d / g
        ddx, ddy = nx - rdg * hnx, ny - rdg * hny
        n11 = (hxx - nx * hnx) / g
        n12 = (hxy - nx * hny) / g
        n21 = (hxy - ny * hnx) / g
        n22 = (hyy - ny * hny) / g
        # dt = sigma J dn, J = [[0, -1], [1, 0]]
        t11, t12 = -sg * n21, -sg * n22
        t21, t22 = sg * n11, sg * n12
        # Jv = -da n grad d^T - a dn + db t grad d^T + b dt
        cx = -da * nx + db * tx
        cy = -da * ny + db * ty
        jac = np.array(
            [
                [cx * ddx - a * n11 + b * t11, cx * ddy - a * n12 + b * t12],
                [cy * ddx - a * n21 + b * t21, cy * ddy - a * n22 + b * t22],
            ]
        )
        return v, jac


    # the compiled form (pvfc.kernels): the built-in curves declare the capability and name
    # their shape; a subclass overriding one of these takes the general path
    _kernel_evaluations = ("_eval", "_local", "_world", "_to_local", "_profile")
    _kernel_shape = 0

    def _kernel_shape_params(self) -> tuple[float, ...]:
        return ()

    def _kernel_leaves(self):
        """One IMPLICIT2D leaf: frame, profile and the curve's shape parameters."""
        if not self._kernel_shape:
            return None
        params = (self._c0, self._c1, self._ca, self._sa, self._g_tiny, self._A, self._B,
                  self._W, self._Wc, self._sigma, *self._kernel_shape_params())
        return [Leaf(IMPLICIT2D, params, sub=self._kernel_shape)]

    def signed_distance_estimate(self, y: Any) -> float:
        """Return the first-order signed distance d = f / ||grad f|| used by the field [m].

        Args:
            y: task position [m].
        """
        x0, x1 = self._check_y(y).tolist()
        f, gx, gy, *_ = self._world(x0, x1)
        return f / math.hypot(gx, gy)

    # ------------------------------------------------------------------ geometry
    def distance(self, y: Any) -> float:
        """Distance to the curve [m], accurate to ~1e-12 m.

        The nearest of ``n_dense`` curve samples starts a Newton iteration on the Lagrange
        conditions of min |x - y|^2 s.t. f(x) = 0 (quadratic convergence); should it fail
        or leave the neighbourhood of the start, a golden-section search on the curve's
        angle parameter between the two neighbouring samples is used instead.

        Args:
            y: task position [m].
        """
        x0, x1 = self._check_y(y).tolist()
        qu, qv = self._to_local(x0, x1)
        return math.sqrt(self._closest_sq(qu, qv))

    def _closest_sq(self, qu: float, qv: float) -> float:
        du = self._U - qu
        dv = self._V - qv
        i = int(np.argmin(du * du + dv * dv))
        u0, v0 = float(self._U[i]), float(self._V[i])
        gs = self._g_ref
        u, v = u0, v0
        _, fu, fv, *_ = self._local(u, v)
        lam = -((u - qu) * fu + (v - qv) * fv) / (fu * fu + fv * fv) * gs
        tol = 1e-13 * self.size
        ok = False
        for _ in range(30):
            f, fu, fv, fuu, fuv, fvv = self._local(u, v)
            f, fu, fv, fuu, fuv, fvv = f / gs, fu / gs, fv / gs, fuu / gs, fuv / gs, fvv / gs
            r1 = u - qu + lam * fu
            r2 = v - qv + lam * fv
            r3 = f
            a11, a12, a22 = 1.0 + lam * fuu, lam * fuv, 1.0 + lam * fvv
            # solve [[a11, a12, fu], [a12, a22, fv], [fu, fv, 0]] (su, sv, sl) = -r by
            # Cramer's rule (the matrix is symmetric; det = 0 only at a degenerate point)
            det = -a11 * fv * fv + 2.0 * a12 * fu * fv - a22 * fu * fu
            if det == 0.0 or not math.isfinite(det):
                break
            b1, b2, b3 = -r1, -r2, -r3
            su = (-b1 * fv * fv + a12 * fv * b3 + fu * (b2 * fv - a22 * b3)) / det
            sv = (-a11 * fv * b3 + b1 * fv * fu + fu * a12 * b3 - fu * fu * b2) / det
            sl = (
                a11 * (a22 * b3 - b2 * fv) - a12 * (a12 * b3 - b2 * fu) + b1 * (a12 * fv - a22 * fu)
            ) / det
            u += su
            v += sv
            lam += sl
            if abs(su) + abs(sv) < tol:
                ok = True
                break
        if ok and math.hypot(u - u0, v - v0) <= 2.0 * self._spacing:
            return (u - qu) ** 2 + (v - qv) ** 2
        return self._golden_sq(qu, qv, i)

    def _golden_sq(self, qu: float, qv: float, i: int) -> float:
        dphi = self._phi[1] - self._phi[0]
        lo, hi = self._phi[i] - dphi, self._phi[i] + dphi

        def dist2(p: float) -> float:
            bu, bv = self._local_boundary(np.array([p]))
            return float((bu[0] - qu) ** 2 + (bv[0] - qv) ** 2)

        return golden_section_min(dist2, lo, hi, 90)[1]

    def curve_points(self, n: int = 256) -> np.ndarray:
        """``n`` points on the curve, equally spaced in polar angle about the centre [m].

        Args:
            n: number of points (the first is not repeated at the end).
        """
        phi = np.linspace(0.0, 2.0 * np.pi, int(n), endpoint=False)
        u, v = self._local_boundary(phi)
        return self._to_world(np.asarray(u, float), np.asarray(v, float))

    def region(self) -> Region:
        """Return the curve's bounding box grown by ``size`` on every side, minus grad f ~ 0."""
        return Region(
            center=self._bbox_c.copy(),
            half_widths=self._bbox_h + self.size,
            excluded="points where ||grad f|| < 0.05 of its minimum on the curve "
            "(neighbourhoods of the critical points of f)",
        )

    def admissible(self, y: np.ndarray) -> bool:
        """Whether ||grad f(y)|| is at least 0.05 of its minimum on the curve.

        Args:
            y: task position [m].
        """
        _, gx, gy, *_ = self._world(float(y[0]), float(y[1]))
        return math.hypot(gx, gy) >= 0.05 * self._g_min


def _frame_args(t: str, center: Any, angle: Any) -> tuple[np.ndarray, float]:
    return (
        check_vector(t, "center", center, 2, unit="m"),
        check_float(t, "angle", angle, unit="rad"),
    )


@register("circle")
class CircleField(ImplicitContourField):
    """Circle contour field (f = |y - c|^2 - r^2, the general family's smooth profile).

    Unlike ``paper_circle`` it uses d = f / ||grad f|| and smooth profiles, so its Jacobian
    is continuous across the circle. Undefined at the centre.

    Args:
        center: circle centre [m].
        radius: circle radius [m].
        **profile: speed, approach_speed, width, circulation_width, direction (see
            :class:`~pvfc.fields.base.ContourField`).
    """

    capabilities = frozenset({KERNEL})
    _kernel_shape = 1  # programs.SHAPE_CIRCLE

    def _kernel_shape_params(self) -> tuple[float, ...]:
        return (self._r,)

    def __init__(self, center: Any = (0.26, 0.0), radius: float = 0.085, **profile: Any) -> None:
        c = check_vector("circle", "center", center, 2, unit="m")
        self._r = check_float("circle", "radius", radius, unit="m", positive=True)
        self._set_frame(c, 0.0)
        self._shape_params = {"center": c.tolist(), "radius": self._r}
        super().__init__(**profile)

    def _local(self, u: Any, v: Any) -> Local:
        return u * u + v * v - self._r * self._r, 2.0 * u, 2.0 * v, 2.0, 0.0, 2.0

    def _local_boundary(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._r * np.cos(phi), self._r * np.sin(phi)

    def distance(self, y: Any) -> float:
        """Exact distance | |y - c| - r | [m].

        Args:
            y: task position [m].
        """
        x0, x1 = self._check_y(y).tolist()
        return abs(math.hypot(x0 - self._c0, x1 - self._c1) - self._r)


@register("ellipse")
class EllipseField(ImplicitContourField):
    """Ellipse contour field: f = (u/a)^2 + (v/b)^2 - 1 in the ellipse's frame.

    (u, v) are the coordinates along the semi-axes, turned by ``angle`` from the task axes.
    Undefined at the centre.

    Args:
        center: ellipse centre [m].
        semi_axes: semi-axes (a, b) along the ellipse's own u and v axes [m].
        angle: rotation of the u axis from the task's first axis (counter-clockwise) [rad].
        **profile: speed, approach_speed, width, circulation_width, direction (see
            :class:`~pvfc.fields.base.ContourField`).
    """

    capabilities = frozenset({KERNEL})
    _kernel_shape = 2  # programs.SHAPE_ELLIPSE

    def _kernel_shape_params(self) -> tuple[float, ...]:
        return (self._a, self._b)

    def __init__(
        self,
        center: Any = (0.26, 0.0),
        semi_axes: Any = (0.1, 0.06),
        angle: float = 0.0,
        **profile: Any,
    ) -> None:
        c, ang = _frame_args("ellipse", center, angle)
        ab = check_vector("ellipse", "semi_axes", semi_axes, 2, unit="m")
        if np.any(ab <= 0.0):
            raise FieldParameterError(
                f"field 'ellipse', parameter 'semi_axes' must be > 0 [m], got {ab.tolist()}"
            )
        self._a, self._b = float(ab[0]), float(ab[1])
        self._set_frame(c, ang)
        self._shape_params = {"center": c.tolist(), "semi_axes": ab.tolist(), "angle": ang}
        super().__init__(**profile)

    def _local(self, u: Any, v: Any) -> Local:
        ia2, ib2 = 1.0 / (self._a * self._a), 1.0 / (self._b * self._b)
        return (
            u * u * ia2 + v * v * ib2 - 1.0,
            2.0 * u * ia2,
            2.0 * v * ib2,
            2.0 * ia2,
            0.0,
            (2.0 * ib2),
        )

    def _local_boundary(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = np.cos(phi), np.sin(phi)
        r = 1.0 / np.sqrt((c / self._a) ** 2 + (s / self._b) ** 2)
        return r * c, r * s


@register("superellipse")
class SuperellipseField(ImplicitContourField):
    """Rounded-rectangle contour field: f = |u/a|^p + |v/b|^p - 1 (superellipse).

    p = 2 is an ellipse; larger p gives squarer corners. f is C^infinity for an even integer
    p and twice continuously differentiable for any p >= 2 (what the analytic Jacobian
    needs). Undefined at the centre; for large p, grad f is small in a wide core around the
    centre (excluded from :meth:`sample`).

    Args:
        center: centre [m].
        half_widths: half-widths (a, b) along the shape's own u and v axes [m].
        exponent: exponent p >= 2 (even integers recommended).
        angle: rotation of the u axis from the task's first axis [rad].
        **profile: speed, approach_speed, width, circulation_width, direction (see
            :class:`~pvfc.fields.base.ContourField`).
    """

    capabilities = frozenset({KERNEL})
    _kernel_shape = 3  # programs.SHAPE_SUPERELLIPSE

    def _kernel_shape_params(self) -> tuple[float, ...]:
        return (self._p, self._a, self._b)

    def __init__(
        self,
        center: Any = (0.26, 0.0),
        half_widths: Any = (0.09, 0.06),
        exponent: float = 4.0,
        angle: float = 0.0,
        **profile: Any,
    ) -> None:
        t = "superellipse"
        c, ang = _frame_args(t, center, angle)
        ab = check_vector(t, "half_widths", half_widths, 2, unit="m")
        if np.any(ab <= 0.0):
            raise FieldParameterError(
                f"field {t!r}, parameter 'half_widths' must be > 0 [m], got {ab.tolist()}"
            )
        self._p = check_float(t, "exponent", exponent, minimum=2.0)
        self._a, self._b = float(ab[0]), float(ab[1])
        self._set_frame(c, ang)
        self._shape_params = {
            "center": c.tolist(),
            "half_widths": ab.tolist(),
            "exponent": self._p,
            "angle": ang,
        }
        super().__init__(**profile)

    def _local(self, u: Any, v: Any) -> Local:
        p, a, b = self._p, self._a, self._b
        su, sv = u / a, v / b
        pu, pv = abs(su) ** (p - 2.0), abs(sv) ** (p - 2.0)  # |s|^(p-2)
        f = pu * su * su + pv * sv * sv - 1.0
        return (
            f,
            p / a * su * pu,
            p / b * sv * pv,
            p * (p - 1.0) / (a * a) * pu,
            0.0,
            p * (p - 1.0) / (b * b) * pv,
        )

    def _local_boundary(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = np.cos(phi), np.sin(phi)
        r = (np.abs(c / self._a) ** self._p + np.abs(s / self._b) ** self._p) ** (-1.0 / self._p)
        return r * c, r * s


@register("cassini")
class CassiniField(ImplicitContourField):
    """Cassini-oval contour field: a smooth non-convex (peanut) loop for a < b < a sqrt(2).

    f = (u^2 + v^2)^2 - 2 a^2 (u^2 - v^2) + a^4 - b^4 in the oval's frame (foci at u = +-a).
    b <= a gives two loops or a lemniscate (rejected); b >= a sqrt(2) gives a convex oval.
    Undefined at the centre and at the two foci (grad f = 0 there, all inside the loop).

    Args:
        center: centre [m].
        a: half the distance between the foci (sets the scale) [m].
        b: the oval's constant b, a < b [m] (peanut for b < a sqrt(2)).
        angle: rotation of the focal axis from the task's first axis [rad].
        **profile: speed, approach_speed, width, circulation_width, direction (see
            :class:`~pvfc.fields.base.ContourField`).
    """

    capabilities = frozenset({KERNEL})
    _kernel_shape = 4  # programs.SHAPE_CASSINI

    def _kernel_shape_params(self) -> tuple[float, ...]:
        return (self._a, self._b**4)

    def __init__(
        self,
        center: Any = (0.26, 0.0),
        a: float = 0.07,
        b: float = 0.08,
        angle: float = 0.0,
        **profile: Any,
    ) -> None:
        t = "cassini"
        c, ang = _frame_args(t, center, angle)
        self._a = check_float(t, "a", a, unit="m", positive=True)
        self._b = check_float(t, "b", b, unit="m", positive=True)
        if not self._b > self._a * (1.0 + 1e-9):
            raise FieldParameterError(
                f"field {t!r}: parameter 'b' must exceed 'a' for a single loop "
                f"(a < b, peanut-shaped for b < a*sqrt(2) = {self._a * math.sqrt(2.0):.6g} m); "
                f"got a = {self._a} m, b = {self._b} m"
            )
        self._set_frame(c, ang)
        self._shape_params = {"center": c.tolist(), "a": self._a, "b": self._b, "angle": ang}
        super().__init__(**profile)

    def _local(self, u: Any, v: Any) -> Local:
        a2 = self._a * self._a
        q = u * u + v * v
        f = q * q - 2.0 * a2 * (u * u - v * v) + a2 * a2 - self._b**4
        return (
            f,
            4.0 * u * (q - a2),
            4.0 * v * (q + a2),
            12.0 * u * u + 4.0 * v * v - 4.0 * a2,
            8.0 * u * v,
            4.0 * u * u + 12.0 * v * v + 4.0 * a2,
        )

    def _local_boundary(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a2, b4 = self._a**2, self._b**4
        c2 = np.cos(2.0 * phi)
        r = np.sqrt(a2 * c2 + np.sqrt(a2 * a2 * c2 * c2 + b4 - a2 * a2))
        return r * np.cos(phi), r * np.sin(phi)


class FunctionContourField(ImplicitContourField):
    """A contour field from user-supplied callables f, grad f and Hessian (Python API).

    The curve f = 0 must be closed, smooth, star-shaped about ``center`` with
    f(center) < 0. The callables take a world-frame point of shape (2,) [m]. Not a YAML
    type (YAML users write ``type: python`` or a subclass registered with ``@register``).

    Args:
        f: y -> f(y) (float).
        grad: y -> grad f(y), shape (2,).
        hessian: y -> Hessian of f, shape (2, 2).
        center: a point inside the curve about which it is star-shaped [m].
        **profile: speed, approach_speed, width, circulation_width, direction (see
            :class:`~pvfc.fields.base.ContourField`).
    """

    n_dense = 512

    def __init__(
        self,
        f: Callable[[np.ndarray], float],
        grad: Callable[[np.ndarray], np.ndarray],
        hessian: Callable[[np.ndarray], np.ndarray],
        center: Any = (0.0, 0.0),
        **profile: Any,
    ) -> None:
        c = check_vector(self.label, "center", center, 2, unit="m")
        self._f, self._grad, self._hess = f, grad, hessian
        self._set_frame(c, 0.0)
        self._shape_params = {"center": c.tolist()}
        super().__init__(**profile)

    def _local(self, u: Any, v: Any) -> Local:
        if np.ndim(u) == 0 and np.ndim(v) == 0:
            p = np.array([float(u) + self._c0, float(v) + self._c1])
            g = np.asarray(self._grad(p), dtype=float)
            h = np.asarray(self._hess(p), dtype=float)
            return float(self._f(p)), g[0], g[1], h[0, 0], h[0, 1], h[1, 1]
        uu, vv = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        rows = [self._local(a, b) for a, b in zip(uu.ravel(), vv.ravel(), strict=True)]
        cols = np.array(rows, dtype=float).T.reshape((6, *uu.shape))
        return tuple(cols)  # type: ignore[return-value]

r"""3-D curve-following fields: a curve as the intersection of two implicit surfaces.

The curve is :math:`\{f_1 = 0\} \cap \{f_2 = 0\}`. With the first-order distances
:math:`d_i = f_i / \|\nabla f_i\|`, unit normals :math:`n_i = \nabla f_i / \|\nabla f_i\|`,
the error vector :math:`w = d_1 n_1 + d_2 n_2` (for orthogonal surfaces, the vector from the
curve to y to first order) and the tangent
:math:`t = \sigma\, \nabla f_1 \times \nabla f_2 / \|\nabla f_1 \times \nabla f_2\|`:

.. math::

    v(y) = -A \frac{\tanh(|w| / W)}{|w|}\, w + B \exp(-|w|^2 / W_c^2)\, t .

The convergence term points along -w with magnitude A tanh(|w|/W) < A (smooth at w = 0, where
it is -(A/W) w); the tangent is orthogonal to both normals; on the curve the speed is exactly
B. Built-ins: ``circle3d`` and ``ellipse3d`` (a plane and an elliptic cylinder about the
plane's normal through the centre; sigma = +1 turns counter-clockwise about the normal).
"""

from __future__ import annotations

import abc
import math
from typing import Any

import numpy as np

from pvfc.capabilities import KERNEL
from pvfc.exceptions import FieldDomainError, FieldParameterError
from pvfc.fields._math import plane_basis, polyline_distance, skew, tanh_ratio
from pvfc.fields.base import (
    ContourField,
    Region,
    check_float,
    check_unit_vector,
    check_vector,
)
from pvfc.fields.contour2d import EllipseField
from pvfc.fields.registry import register
from pvfc.kernels.programs import CONIC3D, Leaf

__all__ = ["Circle3DField", "Ellipse3DField", "ImplicitCurve3DField"]

Surfaces = tuple[float, np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]


class ImplicitCurve3DField(ContourField):
    """Base of the 3-D curve fields (curve = intersection of two implicit surfaces).

    A subclass stores its geometry and ``self._shape_params``, calls
    ``super().__init__(**profile)``, and implements :meth:`_surfaces` (f1, grad f1, Hessian
    f1, f2, grad f2, Hessian f2 at a world point) and :meth:`_curve` (points on the curve for
    a parameter in [0, 2 pi)).

    Undefined set: where grad f1 x grad f2 = 0 (the surfaces touch, or a gradient vanishes),
    where evaluations raise :class:`~pvfc.exceptions.FieldDomainError`. Non-smooth set:
    none. The profile parameters are those of :class:`~pvfc.fields.base.ContourField`.
    """

    n_dense: int = 1024

    @abc.abstractmethod
    def _surfaces(self, y: np.ndarray) -> Surfaces:
        """Return f1, grad f1 (3,), Hessian f1 (3, 3), f2, grad f2, Hessian f2 at y [m]."""

    @abc.abstractmethod
    def _curve(self, theta: np.ndarray) -> np.ndarray:
        """Return points on the curve for parameters theta in [0, 2 pi), shape (k, 3) [m]."""

    def _prepare(self) -> tuple[int, float]:
        th = np.linspace(0.0, 2.0 * np.pi, self.n_dense, endpoint=False)
        self._dense = self._curve(th)
        gus, g1s, g2s = [], [], []
        for p in self._dense:
            _, G1, _, _, G2, _ = self._surfaces(p)
            gus.append(np.linalg.norm(np.cross(G1, G2)))
            g1s.append(np.linalg.norm(G1))
            g2s.append(np.linalg.norm(G2))
        gus_a = np.array(gus)
        if np.min(gus_a) <= 0.0:
            raise FieldParameterError(
                f"field {self.label!r}: the two surfaces are tangent somewhere on the curve "
                "(grad f1 x grad f2 = 0); the curve's direction is undefined there"
            )
        self._gu_min = float(np.min(gus_a))
        self._gu_tiny = 1e-12 * float(np.median(gus_a))
        self._g1_ref = float(np.median(g1s))
        self._g2_ref = float(np.median(g2s))
        self._spacing = float(np.max(np.linalg.norm(np.diff(self._dense, axis=0), axis=1)))
        lo, hi = self._dense.min(axis=0), self._dense.max(axis=0)
        self._bbox_c = 0.5 * (lo + hi)
        self._bbox_h = 0.5 * (hi - lo)
        return 3, float(np.max(self._bbox_h))

    # ------------------------------------------------------------------ evaluation
    def _eval(self, y: Any, want_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        y = self._check_y(y)
        f1, G1, H1, f2, G2, H2 = self._surfaces(y)
        u = np.cross(G1, G2)
        gu = math.sqrt(float(u @ u))
        if not gu > self._gu_tiny:
            raise FieldDomainError(
                f"field {self.label!r} is undefined at y = {y.tolist()}: grad f1 x grad f2 = 0 "
                "there (e.g. on the axis of a circle3d/ellipse3d)"
            )
        g1 = math.sqrt(float(G1 @ G1))
        g2 = math.sqrt(float(G2 @ G2))
        n1, n2 = G1 / g1, G2 / g2
        d1, d2 = f1 / g1, f2 / g2
        w = d1 * n1 + d2 * n2
        r = math.sqrt(float(w @ w))
        s, s_r = tanh_ratio(r, self._A, self._W)
        q = r / self._Wc
        b = self._B * math.exp(-q * q)
        that = u / gu
        t = self._sigma * that
        v = -s * w + b * t
        if not want_jac:
            return v, None
        hn1, hn2 = H1 @ n1, H2 @ n2
        gd1 = n1 - (d1 / g1) * hn1
        gd2 = n2 - (d2 / g2) * hn2
        dn1 = (H1 - np.outer(n1, hn1)) / g1
        dn2 = (H2 - np.outer(n2, hn2)) / g2
        dw = np.outer(n1, gd1) + d1 * dn1 + np.outer(n2, gd2) + d2 * dn2
        wdw = w @ dw
        du = skew(G1) @ H2 - skew(G2) @ H1
        dt = self._sigma * (du - np.outer(that, that @ du)) / gu
        db = (-2.0 * b / (self._Wc * self._Wc)) * wdw
        jac = -(s * dw + s_r * np.outer(w, wdw)) + np.outer(t, db) + b * dt
        return v, jac


    # ------------------------------------------------------------------ geometry
    def distance(self, y: Any) -> float:
        """Distance to the curve [m].

        Generic method: Newton on the Lagrange conditions of min |x - y|^2 s.t.
        f1(x) = f2(x) = 0 from the nearest of ``n_dense`` curve samples (quadratic
        convergence, ~1e-12 m); if it fails, the distance to the dense polyline (error below
        the chord sagitta). Built-ins override this with exact formulas.

        Args:
            y: task position [m].
        """
        y = self._check_y(y)
        i = int(np.argmin(np.sum((self._dense - y) ** 2, axis=1)))
        x = self._dense[i].copy()
        s1, s2 = self._g1_ref, self._g2_ref
        _, G1, _, _, G2, _ = self._surfaces(x)
        lam = np.linalg.lstsq(np.column_stack([G1 / s1, G2 / s2]), y - x, rcond=None)[0]
        for _ in range(30):
            f1, G1, H1, f2, G2, H2 = self._surfaces(x)
            G1, H1, G2, H2 = G1 / s1, H1 / s1, G2 / s2, H2 / s2
            res = np.concatenate([x - y + lam[0] * G1 + lam[1] * G2, [f1 / s1, f2 / s2]])
            m = np.zeros((5, 5))
            m[:3, :3] = np.eye(3) + lam[0] * H1 + lam[1] * H2
            m[:3, 3], m[:3, 4] = G1, G2
            m[3, :3], m[4, :3] = G1, G2
            try:
                step = np.linalg.solve(m, -res)
            except np.linalg.LinAlgError:
                break
            x += step[:3]
            lam += step[3:]
            if np.max(np.abs(step[:3])) < 1e-13 * self.size:
                if np.linalg.norm(x - self._dense[i]) <= 2.0 * self._spacing:
                    return float(np.linalg.norm(x - y))
                break
        return polyline_distance(self._dense, y)

    def curve_points(self, n: int = 256) -> np.ndarray:
        """``n`` points on the curve, shape (n, 3) [m] (the first is not repeated).

        Args:
            n: number of points.
        """
        return self._curve(np.linspace(0.0, 2.0 * np.pi, int(n), endpoint=False))

    def region(self) -> Region:
        """Return the curve's bounding box grown by ``size`` on every side (minus the axis)."""
        return Region(
            center=self._bbox_c.copy(),
            half_widths=self._bbox_h + self.size,
            excluded="points where ||grad f1 x grad f2|| < 0.05 of its minimum on the curve "
            "(around the curve's axis)",
        )

    def admissible(self, y: np.ndarray) -> bool:
        """Whether ||grad f1 x grad f2|| at y is at least 0.05 of its minimum on the curve.

        Args:
            y: task position [m].
        """
        _, G1, _, _, G2, _ = self._surfaces(np.asarray(y, dtype=float))
        return float(np.linalg.norm(np.cross(G1, G2))) >= 0.05 * self._gu_min


class _PlanarConic3D(ImplicitCurve3DField):
    """An ellipse in a plane: f1 = n . (y - c), f2 = (e1 . p / a)^2 + (e2 . p / b)^2 - 1."""

    def _set_plane(
        self, center: np.ndarray, normal: np.ndarray, e1: np.ndarray, a: float, b: float
    ) -> None:
        self._c = center
        self._n = normal
        self._e1 = e1
        self._e2 = np.cross(normal, e1)
        self._a, self._b = a, b
        self._H2 = 2.0 * (np.outer(self._e1, self._e1) / a**2 + np.outer(self._e2, self._e2) / b**2)
        self._H1 = np.zeros((3, 3))
        self._q = np.column_stack([self._e1, self._e2, normal])  # local -> world
        self._ia2, self._ib2 = 1.0 / a**2, 1.0 / b**2

    def _eval(self, y: Any, want_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Plain-float version of the base class's evaluation in the (e1, e2, n) frame.

        Here grad f1 = n, H1 = 0 and f2 depends on the in-plane coordinates only, so the
        3-D expressions reduce to a 2x2 in-plane block plus the height; the result is
        rotated back to the world frame (same numbers as the generic path, ~5x faster).
        """
        y = self._check_y(y)
        u, v, h = self._q.T @ (y - self._c)  # local coordinates (e1, e2, n)
        u, v, h = float(u), float(v), float(h)
        ia2, ib2 = self._ia2, self._ib2
        f2 = u * u * ia2 + v * v * ib2 - 1.0
        gu_, gv_ = 2.0 * u * ia2, 2.0 * v * ib2
        g2 = math.hypot(gu_, gv_)
        if not g2 > self._gu_tiny:
            raise FieldDomainError(
                f"field {self.label!r} is undefined at y = {y.tolist()}: it lies on the "
                "curve's axis (the line through the centre along the normal)"
            )
        nu, nv = gu_ / g2, gv_ / g2
        d2 = f2 / g2
        wu, wv, wh = d2 * nu, d2 * nv, h
        r = math.sqrt(wu * wu + wv * wv + wh * wh)
        s, s_r = tanh_ratio(r, self._A, self._W)
        q = r / self._Wc
        b = self._B * math.exp(-q * q)
        sg = self._sigma
        thu, thv = -nv, nu  # (grad f1 x grad f2) / |.|, in-plane
        tu, tv = sg * thu, sg * thv
        vl = np.array([-s * wu + b * tu, -s * wv + b * tv, -s * wh])
        if not want_jac:
            return self._q @ vl, None
        hnu, hnv = 2.0 * ia2 * nu, 2.0 * ib2 * nv
        k = d2 / g2
        gdu, gdv = nu - k * hnu, nv - k * hnv
        # dw (in-plane block) = n2 grad d2^T + d2 dn2, dn2 = (H2 - n2 (H2 n2)^T) / g2
        D00 = nu * gdu + d2 * (2.0 * ia2 - nu * hnu) / g2
        D01 = nu * gdv - d2 * nu * hnv / g2
        D10 = nv * gdu - d2 * nv * hnu / g2
        D11 = nv * gdv + d2 * (2.0 * ib2 - nv * hnv) / g2
        wd0 = wu * D00 + wv * D10
        wd1 = wu * D01 + wv * D11
        wd2 = wh
        # d(that) = (du - that (that^T du)) / g2, du = [[0, -2 ib2], [2 ia2, 0]]
        du01, du10 = -2.0 * ib2, 2.0 * ia2
        p0 = thv * du10
        p1 = thu * du01
        T00 = sg * (0.0 - thu * p0) / g2
        T01 = sg * (du01 - thu * p1) / g2
        T10 = sg * (du10 - thv * p0) / g2
        T11 = sg * (0.0 - thv * p1) / g2
        cb = -2.0 * b / (self._Wc * self._Wc)
        db0, db1, db2 = cb * wd0, cb * wd1, cb * wd2
        jl = np.array(
            [
                [
                    -(s * D00 + s_r * wu * wd0) + tu * db0 + b * T00,
                    -(s * D01 + s_r * wu * wd1) + tu * db1 + b * T01,
                    -(s_r * wu * wd2) + tu * db2,
                ],
                [
                    -(s * D10 + s_r * wv * wd0) + tv * db0 + b * T10,
                    -(s * D11 + s_r * wv * wd1) + tv * db1 + b * T11,
                    -(s_r * wv * wd2) + tv * db2,
                ],
                [-(s_r * wh * wd0), -(s_r * wh * wd1), -(s + s_r * wh * wd2)],
            ]
        )
        return self._q @ vl, self._q @ jl @ self._q.T

    _kernel_evaluations = ("_eval",)

    def _kernel_leaves(self):
        """The compiled form (:mod:`pvfc.kernels`): one CONIC3D leaf."""
        params = (*self._c.tolist(), *self._q.ravel().tolist(), self._ia2, self._ib2,
                  self._gu_tiny, self._A, self._W, self._B, self._Wc, self._sigma)
        return [Leaf(CONIC3D, params)]

    def _surfaces(self, y: np.ndarray) -> Surfaces:
        p = y - self._c
        u, v = float(self._e1 @ p), float(self._e2 @ p)
        ia2, ib2 = 1.0 / self._a**2, 1.0 / self._b**2
        f2 = u * u * ia2 + v * v * ib2 - 1.0
        G2 = (2.0 * u * ia2) * self._e1 + (2.0 * v * ib2) * self._e2
        return float(self._n @ p), self._n, self._H1, f2, G2, self._H2

    def _curve(self, theta: np.ndarray) -> np.ndarray:
        return (
            self._c
            + (self._a * np.cos(theta))[:, None] * self._e1
            + (self._b * np.sin(theta))[:, None] * self._e2
        )

    def _plane_coords(self, y: np.ndarray) -> tuple[float, float, float]:
        p = y - self._c
        return float(self._e1 @ p), float(self._e2 @ p), float(self._n @ p)


@register("circle3d")
class Circle3DField(_PlanarConic3D):
    """Circle in an arbitrarily tilted plane (3-D): f1 = plane, f2 = cylinder about the normal.

    Travel is counter-clockwise about ``normal`` for ``direction: ccw`` (right-hand rule).
    Undefined on the axis (the line through the centre along the normal).

    Args:
        center: circle centre (world frame) [m].
        normal: normal of the circle's plane (normalised; world frame).
        radius: circle radius [m].
        **profile: speed, approach_speed, width, circulation_width, direction (see
            :class:`~pvfc.fields.base.ContourField`).
    """

    capabilities = frozenset({KERNEL})

    def __init__(
        self,
        center: Any = (0.4, 0.0, 0.4),
        normal: Any = (0.0, 0.0, 1.0),
        radius: float = 0.1,
        **profile: Any,
    ) -> None:
        t = "circle3d"
        c = check_vector(t, "center", center, 3, unit="m")
        n = check_unit_vector(t, "normal", normal)
        r = check_float(t, "radius", radius, unit="m", positive=True)
        e1, _ = plane_basis(n)
        self._set_plane(c, n, e1, r, r)
        # the normal as given: normalising it again on rebuild could move it by 1 ulp
        self._shape_params = {"center": c.tolist(),
                              "normal": check_vector(t, "normal", normal, 3).tolist(),
                              "radius": r}
        super().__init__(**profile)

    def distance(self, y: Any) -> float:
        """Exact distance sqrt(h^2 + (rho - r)^2) to the circle [m].

        Args:
            y: task position [m].
        """
        u, v, h = self._plane_coords(self._check_y(y))
        return math.hypot(h, math.hypot(u, v) - self._a)


@register("ellipse3d")
class Ellipse3DField(_PlanarConic3D):
    """Ellipse in an arbitrarily tilted plane (3-D): plane and elliptic cylinder.

    The in-plane axes: e1 along ``axis`` projected onto the plane (if ``axis`` is null, the
    world x axis projected, or y if x is nearly normal), turned by ``angle`` about the normal;
    e2 = normal x e1. Undefined on the line through the centre along the normal.

    Args:
        center: ellipse centre (world frame) [m].
        normal: normal of the plane (normalised; world frame).
        semi_axes: semi-axes (a, b) along e1 and e2 [m].
        axis: direction of the first semi-axis (world frame), or null.
        angle: rotation of e1 about the normal (right-hand rule) [rad].
        **profile: speed, approach_speed, width, circulation_width, direction (see
            :class:`~pvfc.fields.base.ContourField`).
    """

    capabilities = frozenset({KERNEL})

    def __init__(
        self,
        center: Any = (0.4, 0.0, 0.4),
        normal: Any = (0.0, 0.0, 1.0),
        semi_axes: Any = (0.12, 0.08),
        axis: Any = None,
        angle: float = 0.0,
        **profile: Any,
    ) -> None:
        t = "ellipse3d"
        c = check_vector(t, "center", center, 3, unit="m")
        n = check_unit_vector(t, "normal", normal)
        ab = check_vector(t, "semi_axes", semi_axes, 2, unit="m")
        if np.any(ab <= 0.0):
            raise FieldParameterError(
                f"field {t!r}, parameter 'semi_axes' must be > 0 [m], got {ab.tolist()}"
            )
        ang = check_float(t, "angle", angle, unit="rad")
        if axis is None:
            e1, _ = plane_basis(n, ang)
        else:
            ax = check_unit_vector(t, "axis", axis)
            e1 = ax - (ax @ n) * n
            if math.hypot(*e1.tolist()) < 1e-6:
                raise FieldParameterError(
                    f"field {t!r}, parameter 'axis' {ax.tolist()} is parallel to 'normal' "
                    f"{n.tolist()}; it must have a component in the plane"
                )
            e1 /= math.hypot(*e1.tolist())
            e2 = np.cross(n, e1)
            e1 = math.cos(ang) * e1 + math.sin(ang) * e2
        self._set_plane(c, n, e1, float(ab[0]), float(ab[1]))
        self._shape_params = {
            "center": c.tolist(),
            "normal": check_vector(t, "normal", normal, 3).tolist(),  # as given (see base)
            "semi_axes": ab.tolist(),
            "axis": None if axis is None else np.asarray(axis, float).tolist(),
            "angle": ang,
        }
        self._flat = EllipseField(center=(0.0, 0.0), semi_axes=ab.tolist(), angle=0.0)
        super().__init__(**profile)

    def distance(self, y: Any) -> float:
        """Exact distance: sqrt(h^2 + d_plane^2), d_plane the in-plane ellipse distance [m].

        Args:
            y: task position [m].
        """
        u, v, h = self._plane_coords(self._check_y(y))
        return math.hypot(h, self._flat.distance(np.array([u, v])))

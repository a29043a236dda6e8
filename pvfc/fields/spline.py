"""A contour field through given points: a periodic cubic spline (``type: spline``)."""

from __future__ import annotations

import bisect
import math
from pathlib import Path
from typing import Any

import numpy as np

from pvfc.capabilities import KERNEL
from pvfc.exceptions import FieldDomainError, FieldError, FieldParameterError
from pvfc.fields._math import golden_section_min, polyline_self_intersects
from pvfc.fields.base import ContourField, Region, check_float
from pvfc.fields.learned.demos import _read_table
from pvfc.fields.registry import register
from pvfc.kernels.programs import SPLINE, Leaf

__all__ = ["SplineField"]


def _read_contour_file(path: str) -> np.ndarray:
    """Read a traced contour: a CSV / NPY table of two columns y1, y2 [m] (size-capped)."""
    p = Path(path)
    if not p.is_file():
        raise FieldParameterError(f"field 'spline', parameter 'points': file {p} not found")
    arr = _read_table(p)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise FieldParameterError(
            f"field 'spline', parameter 'points': {p} must hold two columns y1, y2 [m], got "
            f"shape {arr.shape}"
        )
    return arr


def _smooth_resample(pts: np.ndarray, smoothing: float, n: int, scale: float) -> np.ndarray:
    """Periodic smoothing spline through noisy loop points, resampled at n points by arc length."""
    from scipy.interpolate import splev, splprep  # lazy

    keep = np.ones(len(pts), dtype=bool)  # drop repeated samples (a tracer at rest)
    keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9 * max(scale, 1e-300)
    pts = pts[keep]
    if len(pts) < 4:
        raise FieldParameterError(
            "field 'spline', parameter 'points': smoothing needs at least 4 distinct points"
        )
    loop = np.vstack([pts, pts[:1]])
    try:
        tck, _ = splprep([loop[:, 0], loop[:, 1]], s=len(pts) * smoothing**2, per=1, k=3,
                         quiet=2)
    except (ValueError, TypeError) as exc:
        raise FieldParameterError(
            f"field 'spline': the smoothing spline through 'points' failed ({exc})"
        ) from None
    u = np.linspace(0.0, 1.0, 8192, endpoint=False)
    dense = np.column_stack(splev(u, tck))
    seg = np.linalg.norm(np.diff(np.vstack([dense, dense[:1]]), axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    want = np.linspace(0.0, arc[-1], n, endpoint=False)
    uu = np.interp(want, arc, np.append(u, 1.0))
    return np.column_stack(splev(uu, tck))


@register("spline")
class SplineField(ContourField):
    """Contour field along a closed periodic cubic spline through given points (2-D).

    The points are joined by a periodic cubic spline (``scipy.interpolate.CubicSpline``,
    ``bc_type="periodic"``) in the chord-length parameter s. The field is the contour
    profile of :class:`~pvfc.fields.base.ContourField` with the *exact* signed distance
    d = (y - c(s*)) . n(s*) to the nearest curve point c(s*) (positive outside), the outward
    normal n and the tangent at s*. The nearest point is found by dense sampling (32 samples
    per spline segment, at least 1024) and Newton's method on s (golden-section search as a
    fallback), to ~1e-13 of the curve length.

    Jacobian: analytic, through the derivative of the closest point,
    ds*/dy = c'(s*)^T / (|c'|^2 - (y - c) . c''), and grad d = n. The spline is C^2, so the
    field is C^1 in the tube: its Jacobian is continuous, its second derivatives jump across
    the normals through the knots.

    Non-smooth set: the medial axis (points with two nearest curve points, e.g. the middle
    of the interior); at a centre of curvature (|c'|^2 = (y - c) . c'') the Jacobian is
    undefined and raises :class:`~pvfc.exceptions.FieldDomainError`. The region of use is
    the tube of points within ``tube`` = 0.5 * (smallest radius of curvature) of the curve
    (capped at half the size), where the nearest point is unique.

    A demonstrated (traced, noisy) loop becomes a contour with ``smoothing`` > 0: the points
    (or a CSV / NPY file of them, two columns y1, y2 [m], size-capped, no pickles) are fitted
    by a periodic cubic smoothing spline (``scipy.interpolate.splprep``, ``per=1``, with the
    residual bound s = N smoothing^2, so the RMS distance from the points is about
    ``smoothing``), which is then resampled at ``resample`` points equally spaced in arc length;
    those points define the contour as above (and are what :meth:`spec` records).

    Args:
        points: the contour's points [[y1, y2], ...] in order, at least 3 (a repeated first
            point at the end is dropped), or the path of a CSV / NPY file of them [m].
        closed: must be true: the contour is a closed loop.
        smoothing: RMS deviation allowed from noisy points (0: interpolate them) [m].
        resample: number of points after smoothing (null: 48 when smoothing, else the
            points as given).
        **profile: speed, approach_speed, width, circulation_width, direction (see
            :class:`~pvfc.fields.base.ContourField`).
    """

    capabilities = frozenset({KERNEL})
    _kernel_evaluations = ("_eval", "_closest", "_eval_s", "_golden", "_profile")

    def __init__(
        self,
        points: Any,
        closed: bool = True,
        smoothing: float = 0.0,
        resample: int | None = None,
        **profile: Any,
    ) -> None:
        t = "spline"
        if closed is not True:
            raise FieldParameterError(
                f"field {t!r}, parameter 'closed' must be true (only closed contours are "
                f"supported), got {closed!r}"
            )
        smoothing = check_float(t, "smoothing", smoothing, unit="m", nonnegative=True)
        if resample is not None and (
            isinstance(resample, bool) or not isinstance(resample, int) or not 3 <= resample
            <= 4096
        ):
            raise FieldParameterError(
                f"field {t!r}, parameter 'resample' must be null or an integer in [3, 4096], "
                f"got {resample!r}"
            )
        if isinstance(points, str):
            points = _read_contour_file(points)
        try:
            pts = np.asarray(points, dtype=float)
        except (TypeError, ValueError):
            raise FieldParameterError(
                f"field {t!r}, parameter 'points' must be a list of [y1, y2] pairs [m], got "
                f"{points!r}"
            ) from None
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise FieldParameterError(
                f"field {t!r}, parameter 'points' must be a list of [y1, y2] pairs [m], got "
                f"shape {pts.shape}"
            )
        if not np.isfinite(pts).all():
            raise FieldParameterError(f"field {t!r}, parameter 'points' must be finite")
        scale = float(np.max(np.ptp(pts, axis=0))) if len(pts) else 0.0
        if len(pts) > 1 and np.linalg.norm(pts[-1] - pts[0]) <= 1e-12 * max(scale, 1e-300):
            pts = pts[:-1]
        if len(pts) < 3:
            raise FieldParameterError(
                f"field {t!r}, parameter 'points' needs at least 3 distinct points, got {len(pts)}"
            )
        if smoothing > 0.0 or resample is not None:
            pts = _smooth_resample(pts, smoothing, 48 if resample is None else resample, scale)
        chords = np.linalg.norm(np.diff(pts, axis=0, append=pts[:1]), axis=1)
        if np.any(chords <= 1e-9 * scale):
            i = int(np.argmin(chords))
            raise FieldParameterError(
                f"field {t!r}, parameter 'points': consecutive points {i} and "
                f"{(i + 1) % len(pts)} coincide ({pts[i].tolist()})"
            )
        self._pts = pts
        self._chords = chords
        self._shape_params = {"points": pts.tolist(), "closed": True}
        super().__init__(**profile)

    # ------------------------------------------------------------------ geometry setup
    def _prepare(self) -> tuple[int, float]:
        from scipy.interpolate import CubicSpline  # lazy: scipy is heavy to import

        pts, chords = self._pts, self._chords
        knots = np.concatenate([[0.0], np.cumsum(chords)])
        self._L = float(knots[-1])
        cs = CubicSpline(knots, np.vstack([pts, pts[:1]]), bc_type="periodic")
        self._knots = knots[:-1].tolist()
        c = cs.c  # (4, nseg, 2): c[0] t^3 + c[1] t^2 + c[2] t + c[3]
        self._knots_a = knots[:-1].copy()
        self._coef_a = np.array(c)  # (4, nseg, 2), for vectorised evaluation
        self._coef = [
            tuple(float(c[k, i, j]) for j in range(2) for k in range(4)) for i in range(len(pts))
        ]
        area = 0.5 * float(
            np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
        )
        self._orient = 1.0 if area > 0.0 else -1.0  # +1: the points run counter-clockwise
        m = max(1024, 32 * len(pts))
        self._S = np.linspace(0.0, self._L, m, endpoint=False)
        self._ds = self._L / m
        dense, d1, d2 = self._eval_many(self._S)
        self._dense = dense
        speed = np.linalg.norm(d1, axis=1)
        curv = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3
        coarse = dense[:: -(-m // 256)]  # <= 256 vertices: an O(k^2) test
        if polyline_self_intersects(coarse):
            raise FieldParameterError(
                "field 'spline': the spline through 'points' crosses itself; a contour must "
                "be a simple closed curve (reorder the points or add more of them)"
            )
        lo, hi = dense.min(axis=0), dense.max(axis=0)
        self._bbox_c = 0.5 * (lo + hi)
        self._bbox_h = 0.5 * (hi - lo)
        size = float(np.max(self._bbox_h))
        self._rmin = float(1.0 / np.max(curv)) if np.max(curv) > 0 else math.inf
        self._tube = min(0.5 * self._rmin, 0.5 * size)
        return 2, size

    def _eval_many(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.mod(np.asarray(s, dtype=float), self._L)
        i = np.clip(np.searchsorted(self._knots_a, s, side="right") - 1, 0, len(self._coef) - 1)
        t = (s - self._knots_a[i])[:, None]
        c0, c1, c2, c3 = (self._coef_a[k][i] for k in range(4))  # each (k, 2)
        return (
            ((c0 * t + c1) * t + c2) * t + c3,
            (3.0 * c0 * t + 2.0 * c1) * t + c2,
            6.0 * c0 * t + 2.0 * c1,
        )

    def _eval_s(self, s: float) -> tuple[float, float, float, float, float, float]:
        """c(s), c'(s), c''(s) as six floats (s wraps around the loop)."""
        s = s % self._L
        i = bisect.bisect_right(self._knots, s) - 1
        i = min(max(i, 0), len(self._coef) - 1)
        t = s - self._knots[i]
        a0, a1, a2, a3, b0, b1, b2, b3 = self._coef[i]
        return (
            ((a0 * t + a1) * t + a2) * t + a3,
            ((b0 * t + b1) * t + b2) * t + b3,
            (3.0 * a0 * t + 2.0 * a1) * t + a2,
            (3.0 * b0 * t + 2.0 * b1) * t + b2,
            6.0 * a0 * t + 2.0 * a1,
            6.0 * b0 * t + 2.0 * b1,
        )

    def closest_parameter(self, y: Any) -> float:
        """Return the spline parameter s* in [0, L] of the nearest curve point [m] (public API).

        s is the spline's chord-length parameter (L = the length of the closed polygon of
        ``points``, not the arc length), starting at the first of ``points`` and periodic
        (s = L is s = 0); ``curve_points(n)[k]`` lies at s = k L / n. s* locates the curve
        point nearest to y (the foot of the signed distance), e.g. to follow a run's progress
        along the contour. Accurate to ~1e-13 L inside the tube (see the class docstring).

        Args:
            y: task position [m].
        """
        y0, y1 = self._check_y(y).tolist()
        return self._closest(y0, y1)

    def _closest(self, y0: float, y1: float) -> float:
        d = self._dense
        i = int(np.argmin((d[:, 0] - y0) ** 2 + (d[:, 1] - y1) ** 2))
        s0 = float(self._S[i])
        s = s0
        tol = 1e-13 * self._L
        for _ in range(30):
            px, py, p1x, p1y, p2x, p2y = self._eval_s(s)
            ex, ey = px - y0, py - y1
            g = ex * p1x + ey * p1y
            h = p1x * p1x + p1y * p1y + ex * p2x + ey * p2y
            if not h > 0.0:
                break
            step = -g / h
            step = max(-self._ds, min(self._ds, step))
            s += step
            if abs(step) < tol:
                if abs(s - s0) <= 2.0 * self._ds:
                    return s % self._L
                break
        return self._golden(y0, y1, s0)

    def _golden(self, y0: float, y1: float, s0: float) -> float:
        def dist2(s: float) -> float:
            px, py, *_ = self._eval_s(s)
            return (px - y0) ** 2 + (py - y1) ** 2

        s, _ = golden_section_min(dist2, s0 - self._ds, s0 + self._ds, 80)
        return s % self._L

    # ------------------------------------------------------------------ evaluation
    def _eval(self, y: Any, want_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        y0, y1 = self._check_y(y).tolist()
        s = self._closest(y0, y1)
        px, py, p1x, p1y, p2x, p2y = self._eval_s(s)
        m = math.hypot(p1x, p1y)
        tx, ty = p1x / m, p1y / m
        o = self._orient
        nx, ny = o * ty, -o * tx  # outward normal
        ex, ey = y0 - px, y1 - py
        d = ex * nx + ey * ny
        a, da, b, db = self._profile(d)
        so = self._sigma * o
        taux, tauy = so * tx, so * ty  # direction of travel
        v = np.array([-a * nx + b * taux, -a * ny + b * tauy])
        if not want_jac:
            return v, None
        den = m * m - (ex * p2x + ey * p2y)
        if not den > 1e-9 * m * m:
            raise FieldDomainError(
                f"field 'spline': the Jacobian is undefined at y = ({y0}, {y1}), a centre "
                "of curvature of the contour (the nearest point moves infinitely fast there)"
            )
        sx, sy = p1x / den, p1y / den  # ds*/dy
        tp = tx * p2x + ty * p2y
        dtx, dty = (p2x - tx * tp) / m, (p2y - ty * tp) / m  # dT/ds
        dnx, dny = o * dty, -o * dtx  # dN/ds
        cx = -da * nx + db * taux
        cy = -da * ny + db * tauy
        gx = -a * dnx + b * so * dtx
        gy = -a * dny + b * so * dty
        jac = np.array(
            [[cx * nx + gx * sx, cx * ny + gx * sy], [cy * nx + gy * sx, cy * ny + gy * sy]]
        )
        return v, jac


    def _kernel_leaves(self):
        """The compiled form (:mod:`pvfc.kernels`): the spline's data in one SPLINE leaf."""
        nseg, m = len(self._coef), len(self._S)
        params = (self._L, float(nseg), float(m), self._ds, self._orient, self._A, self._B,
                  self._W, self._Wc, self._sigma, *self._knots,
                  *(c for seg in self._coef for c in seg), *self._S.tolist(),
                  *self._dense.ravel().tolist())
        return [Leaf(SPLINE, params)]

    def signed_distance(self, y: Any) -> float:
        """Signed distance to the contour, positive outside [m].

        Args:
            y: task position [m].
        """
        y0, y1 = self._check_y(y).tolist()
        s = self._closest(y0, y1)
        px, py, p1x, p1y, *_ = self._eval_s(s)
        m = math.hypot(p1x, p1y)
        return self._orient * ((y0 - px) * p1y - (y1 - py) * p1x) / m

    def distance(self, y: Any) -> float:
        """Distance to the nearest spline point [m] (Newton-refined, ~1e-13 L).

        Args:
            y: task position [m].
        """
        y0, y1 = self._check_y(y).tolist()
        px, py, *_ = self._eval_s(self._closest(y0, y1))
        return math.hypot(y0 - px, y1 - py)

    def curve_points(self, n: int = 256) -> np.ndarray:
        """``n`` points on the spline, equally spaced in arc parameter, shape (n, 2) [m].

        Args:
            n: number of points (the first is not repeated).
        """
        s = np.linspace(0.0, self._L, int(n), endpoint=False)
        return self._eval_many(s)[0]

    def region(self) -> Region:
        """Return the curve's bounding box grown by the tube half-width (samples: the tube)."""
        return Region(
            center=self._bbox_c.copy(),
            half_widths=self._bbox_h + self._tube,
            excluded=f"points farther than the tube half-width {self._tube:.4g} m from the "
            "contour (where the nearest point may jump: medial axis, centres of curvature)",
        )

    def admissible(self, y: np.ndarray) -> bool:
        """Whether y lies in the tube (|d| <= tube) with a well-defined nearest point.

        Args:
            y: task position [m].
        """
        y0, y1 = float(y[0]), float(y[1])
        s = self._closest(y0, y1)
        px, py, p1x, p1y, p2x, p2y = self._eval_s(s)
        ex, ey = y0 - px, y1 - py
        m2 = p1x * p1x + p1y * p1y
        return math.hypot(ex, ey) <= self._tube and (m2 - (ex * p2x + ey * p2y)) > 0.5 * m2

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """Random points in the tube about the contour, shape (k, 2) [m].

        Draws s uniformly along the curve and an offset uniformly in (-tube, tube) along the
        normal, keeping the points whose nearest curve point is the one they were drawn
        from (so the medial axis is avoided).

        Args:
            rng: the random generator.
            k: number of points.
        """
        out: list[np.ndarray] = []
        for _ in range(100 * int(k) + 100):
            if len(out) == k:
                break
            s = float(rng.uniform(0.0, self._L))
            off = float(rng.uniform(-self._tube, self._tube))
            px, py, p1x, p1y, *_ = self._eval_s(s)
            m = math.hypot(p1x, p1y)
            nx, ny = self._orient * p1y / m, -self._orient * p1x / m
            y = np.array([px + off * nx, py + off * ny])
            back = self._closest(float(y[0]), float(y[1]))
            gap = abs((back - s + 0.5 * self._L) % self._L - 0.5 * self._L)
            if gap < 1e-6 * self._L and self.admissible(y):
                out.append(y)
        if len(out) < k:
            raise FieldError(
                f"field 'spline': could not draw {k} points in the tube (got {len(out)})"
            )
        return np.array(out)

"""Every built-in field's analytic Jacobian against central finite differences.

Tolerance reasoning (shared by all cases): the step is h = 1e-6 * size. A central difference
has a truncation error ~ h^2 |v'''| / 6 ~ (h / L)^2 |J| with L the shortest length over which
the field changes in the sampled region; every sample keeps at least ~1e-3 * size from the
non-smooth / undefined sets, so (h / L)^2 <= 1e-6. The rounding error is ~ eps |v| / h
~ 1e-10 |J|. A tolerance of 1e-6 * (1 + max |J|) therefore holds with margin, while a wrong or
missing term (an O(1) relative error) fails.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_fields import BUILTIN_SPECS

from pvfc.fields import make
from pvfc.fields._math import so3_exp

N_POINTS = 100


def fd_jacobian(f, y, h):
    """Central differences of f.velocity along the coordinate axes of y, (dim, dim)."""
    cols = []
    for j in range(f.dim):
        e = np.zeros(f.ny)
        e[j] = h
        cols.append((f.velocity(y + e) - f.velocity(y - e)) / (2.0 * h))
    return np.column_stack(cols)


def fd_pose_jacobian(f, y, h, ha):
    """Central differences of a pose field along (pdot, omega): p + s pdot, exp(s [w]) R."""
    r = y[3:].reshape(3, 3)
    cols = []
    for j in range(6):

        def moved(s, j=j):
            z = y.copy()
            if j < 3:
                z[j] += s * h
            else:
                w = np.zeros(3)
                w[j - 3] = s * ha
                z[3:] = (so3_exp(w) @ r).ravel()
            return f.velocity(z)

        cols.append((moved(1.0) - moved(-1.0)) / (2.0 * (h if j < 3 else ha)))
    return np.column_stack(cols)


def check(f, points):
    h = 1e-6 * f.size
    for y in points:
        v, jac = f.velocity_and_jacobian(y)
        if f.kind == "pose":
            # angular step 1e-6 rad: the same (h / L)^2 argument with L ~ 1 rad
            num = fd_pose_jacobian(f, y, h, 1e-6)
        else:
            num = fd_jacobian(f, y, h)
        np.testing.assert_allclose(jac, num, rtol=0, atol=1e-6 * (1.0 + np.max(np.abs(jac))))


EXTRA_SPECS = {
    "paper_circle_cw_custom": {
        "type": "paper_circle",
        "direction": "cw",
        "center": [0.1, 0.2],
        "radius": 0.15,
        "C": 20.0,
        "eps": 0.002,
    },
    "superellipse_p2.5": {"type": "superellipse", "exponent": 2.5, "angle": -0.7},
    "superellipse_p8": {"type": "superellipse", "exponent": 8.0},
    "cassini_convex_cw": {"type": "cassini", "a": 0.05, "b": 0.08, "direction": "cw"},
    "ellipse_cw": {"type": "ellipse", "semi_axes": [0.05, 0.12], "direction": "cw"},
    "ellipse3d_axis": {
        "type": "ellipse3d",
        "normal": [1, 1, 0],
        "axis": [0, 0, 1],
        "angle": 0.2,
        "direction": "cw",
    },
    "attractor_3d": {"type": "attractor", "target": [0.1, 0.2, 0.3], "gain": 3.0},
    "pose_ellipse3d_quat": {
        "type": "pose",
        "position": {"type": "ellipse3d"},
        "quaternion": [0.2, -0.3, 0.5, 0.8],
        "k_R": 4.0,
    },
}


@pytest.mark.parametrize("name", sorted({**BUILTIN_SPECS, **EXTRA_SPECS}))
def test_analytic_jacobian_matches_finite_differences(name):
    spec = {**BUILTIN_SPECS, **EXTRA_SPECS}[name]
    f = make(spec)
    check(f, f.sample(np.random.default_rng(10), N_POINTS))


def test_paper_circle_jacobian_near_both_sides_of_the_circle():
    """The Jacobian jumps across the circle (|f|): check it right next to it, both sides."""
    f = make({"type": "paper_circle"})
    rng = np.random.default_rng(11)
    th = rng.uniform(0, 2 * np.pi, N_POINTS)
    # 1e-4 r0 from the circle: the kink is 100 steps away, so the differences stay one-sided
    r = 0.085 * (1 + 1e-4 * np.where(rng.uniform(size=N_POINTS) < 0.5, -1, 1))
    check(f, np.column_stack([0.26 + r * np.cos(th), r * np.sin(th)]))


def test_attractor_jacobian_at_and_near_the_target():
    f = make({"type": "attractor", "target": [0.0, 0.0], "gain": 5.0, "max_speed": 0.2})
    np.testing.assert_allclose(f.jacobian([0.0, 0.0]), -5.0 * np.eye(2), atol=1e-15)
    # the series branch (|e| < 1e-2 v_max / k) and the closed form meet smoothly
    pts = np.array([[1e-9, 0.0], [3e-4, 1e-4], [4e-4, 0.0], [4.1e-4, 0.0], [1e-2, -2e-3]])
    check(f, pts)


def test_planar_3d_fast_path_equals_the_generic_path():
    from pvfc.fields.curve3d import ImplicitCurve3DField

    for name in ("circle3d", "ellipse3d"):
        f = make(BUILTIN_SPECS[name])
        for y in f.sample(np.random.default_rng(12), 50):
            v1, j1 = f.velocity_and_jacobian(y)
            v2, j2 = ImplicitCurve3DField._eval(f, y, True)
            np.testing.assert_allclose(v1, v2, atol=1e-14)  # same formula, rounding only
            np.testing.assert_allclose(j1, j2, atol=1e-12)


def test_function_contour_and_example_subclass():
    from pvfc.fields.contour2d import EllipseField, FunctionContourField
    from pvfc.fields.examples import QuarticOvalField

    a, b, c = 0.1, 0.06, np.array([0.26, 0.0])

    def f(p):
        return ((p[0] - c[0]) / a) ** 2 + ((p[1] - c[1]) / b) ** 2 - 1.0

    def grad(p):
        return np.array([2 * (p[0] - c[0]) / a**2, 2 * (p[1] - c[1]) / b**2])

    def hess(p):
        return np.diag([2 / a**2, 2 / b**2])

    fc = FunctionContourField(f, grad, hess, center=c)
    ref = EllipseField(center=c, semi_axes=[a, b])
    pts = ref.sample(np.random.default_rng(13), 30)
    for y in pts:
        np.testing.assert_allclose(fc.velocity(y), ref.velocity(y), atol=1e-14)
        assert abs(fc.distance(y) - ref.distance(y)) < 1e-12
    check(fc, pts)
    q = QuarticOvalField()
    check(q, q.sample(np.random.default_rng(14), N_POINTS))


def test_implicit_function_derivatives_and_signed_distances():
    f = make({"type": "cassini", "angle": 0.7, "center": [0.1, -0.2]})
    for y in f.sample(np.random.default_rng(15), 30):
        val, grad, hess = f.implicit(y)
        h = 1e-6 * f.size
        num_g = [(f.implicit(y + h * e)[0] - f.implicit(y - h * e)[0]) / (2 * h) for e in np.eye(2)]
        num_h = np.column_stack(
            [(f.implicit(y + h * e)[1] - f.implicit(y - h * e)[1]) / (2 * h) for e in np.eye(2)]
        )
        # same (h / L)^2 + eps / h argument as above, relative to the largest entry
        np.testing.assert_allclose(grad, num_g, atol=1e-6 * np.max(np.abs(grad)))
        np.testing.assert_allclose(hess, num_h, atol=1e-6 * np.max(np.abs(hess)))
        # d = f / |grad f| has the sign of f and vanishes with it
        assert np.sign(f.signed_distance_estimate(y)) == np.sign(val)
    s = make(BUILTIN_SPECS["spline"])
    c = s.region().center
    for y in s.curve_points(8):
        out, inside = c + 1.05 * (y - c), c + 0.95 * (y - c)
        assert s.signed_distance(out) > 0 > s.signed_distance(inside)
        assert abs(s.signed_distance(out)) == pytest.approx(s.distance(out), abs=1e-15)

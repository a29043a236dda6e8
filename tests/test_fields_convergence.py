"""The flows of the contour fields converge to their curves (and the pose field's orientation
to its target): ydot = v(y) integrated with scipy's DOP853 at tight tolerances."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_fields import BUILTIN_SPECS

from pvfc.fields import make
from pvfc.fields._math import skew

CONTOURS = {
    name: BUILTIN_SPECS[name]
    for name in (
        "paper_circle",
        "circle",
        "ellipse",
        "superellipse",
        "cassini",
        "spline",
        "circle3d",
        "ellipse3d",
    )
}
CONTOURS["cassini_cw"] = {"type": "cassini", "a": 0.06, "b": 0.066, "direction": "cw"}
CONTOURS["superellipse_p6"] = {"type": "superellipse", "exponent": 6.0, "angle": 1.0}


def settle_time(f):
    """Time to reach the curve from anywhere in the region, with margin [s].

    Saturated approach over the region's extent, then exponential decay at rate A / W from
    W to 1e-5 size (a factor ~e^8), then a few periods of margin.
    """
    p = f.params
    if f.type_name == "paper_circle":
        approach, rate = p["k0"], p["k0"] * 4 * p["radius"] ** 2 / p["eps"]  # ~25 /s
    else:
        approach, rate = p["approach_speed"], p["approach_speed"] / p["width"]
    extent = float(np.max(f.region().half_widths)) * 1.5
    return extent / approach + 10.0 / rate + 1.0


@pytest.mark.parametrize("name", sorted(CONTOURS))
def test_flow_converges_to_the_curve(name):
    f = make(CONTOURS[name])
    rng = np.random.default_rng(20)
    starts = f.sample(rng, 5)
    t_end = settle_time(f)
    for y0 in starts:
        sol = solve_ivp(
            lambda t, y: f.velocity(y),
            (0.0, t_end),
            y0,
            method="DOP853",
            rtol=1e-9,
            atol=1e-12 * f.size,
        )
        assert sol.success, sol.message
        y_end = sol.y[:, -1]
        # on the curve to 1e-4 of its size, moving at the nominal speed along it
        assert f.distance(y_end) < 1e-4 * f.size, (y0, f.distance(y_end))
        assert abs(np.linalg.norm(f.velocity(y_end)) - f.nominal_speed) < 1e-3 * f.nominal_speed
        # the distance never grew on the way, up to the integration error: rtol 1e-9 of
        # |y| ~ 0.5 m per step, more where the field is only C^1 (the spline's third
        # derivative jumps at its knots, which DOP853's error estimate does not see)
        d = np.array([f.distance(y) for y in sol.y.T])
        assert np.all(np.diff(d) <= 1e-7 * f.size)


def test_direction_of_travel():
    """ccw: the angle about the centre increases; cw: it decreases (2-D and about the normal)."""
    for spec, sign in (
        ({"type": "ellipse"}, 1),
        ({"type": "ellipse", "direction": "cw"}, -1),
        ({"type": "spline", "points": BUILTIN_SPECS["spline"]["points"]}, 1),
        (
            {"type": "spline", "points": BUILTIN_SPECS["spline"]["points"][::-1]},
            1,
        ),  # the points' own order does not matter
        ({"type": "paper_circle", "direction": "cw"}, -1),
    ):
        f = make(spec)
        c = f.region().center
        for y in f.curve_points(16):
            e = y - c
            v = f.velocity(y)
            assert sign * (e[0] * v[1] - e[1] * v[0]) > 0, spec
    f = make({"type": "circle3d", "normal": [0.0, 1.0, 1.0]})
    n = np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)
    for y in f.curve_points(16):
        assert np.cross(y - np.array([0.4, 0.0, 0.4]), f.velocity(y)) @ n > 0


def test_pose_flow_converges_in_position_and_orientation():
    f = make(
        {
            "type": "pose",
            "position": {"type": "circle3d", "normal": [0.2, -0.1, 1.0]},
            "rpy": [0.4, -0.3, 1.2],
            "k_R": 4.0,
        }
    )

    def rhs(t, y):
        v = f.velocity(y)
        r = y[3:].reshape(3, 3)
        return np.concatenate([v[:3], (skew(v[3:]) @ r).ravel()])  # R' = [omega]x R

    for y0 in f.sample(np.random.default_rng(21), 2):
        ang0 = f.angle_error(y0)
        sol = solve_ivp(rhs, (0.0, 6.0), y0, method="DOP853", rtol=1e-10, atol=1e-12)
        y_end = sol.y[:, -1]
        # the angle decays as exp(-k_R t): ang0 * e^-24 ~ 1e-10 rad; allow for integration
        # drift of R off SO(3) (~1e-9)
        assert f.angle_error(y_end) < 1e-7
        angles = np.array([f.angle_error(y) for y in sol.y.T])
        np.testing.assert_allclose(angles, ang0 * np.exp(-4.0 * sol.t), atol=1e-7)
        assert f.distance(y_end) < 1e-4 * f.size

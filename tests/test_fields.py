"""Velocity fields: the paper's circle (Section 5), the registry, typed errors, user fields,
composition and the bounds (13)-(14). Derivatives: test_fields_derivatives.py; convergence of
the flows: test_fields_convergence.py."""

from __future__ import annotations

import json
import math
import pickle
import sys
import textwrap

import numpy as np
import pytest

from pvfc import fields
from pvfc.exceptions import (
    FieldDomainError,
    FieldError,
    FieldParameterError,
    NonFiniteInputError,
    ShapeError,
    UnknownFieldTypeError,
    UserFieldError,
)
from pvfc.fields import estimate_bounds, field_types, make
from pvfc.fields._math import so3_exp
from pvfc.fields.bounds import region_bounds

SPLINE_POINTS = [
    [
        0.26 + 0.1 * math.cos(t) * (1 + 0.2 * math.cos(3 * t)),
        0.08 * math.sin(t) * (1 + 0.2 * math.cos(3 * t)),
    ]
    for t in np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)
]

# one spec per built-in type (the pose and composition types wrap others)
BUILTIN_SPECS = {
    "paper_circle": {"type": "paper_circle"},
    "circle": {"type": "circle"},
    "ellipse": {"type": "ellipse", "angle": 0.3},
    "superellipse": {"type": "superellipse", "angle": 0.2},
    "cassini": {"type": "cassini", "angle": 0.5},
    "spline": {"type": "spline", "points": SPLINE_POINTS},
    "circle3d": {"type": "circle3d", "normal": [0.3, 0.2, 1.0]},
    "ellipse3d": {"type": "ellipse3d", "normal": [0.3, -0.5, 1.0], "angle": 0.4},
    "attractor": {"type": "attractor"},
    "pose": {"type": "pose", "position": {"type": "circle3d"}, "rpy": [0.1, 0.2, 0.3]},
    "sum": {
        "type": "sum",
        "fields": [{"type": "circle"}, {"type": "attractor", "max_speed": 0.05}],
    },
    "scale": {"type": "scale", "field": {"type": "ellipse"}, "factor": 2.0},
    "python": {
        "type": "python",
        "target": "pvfc.fields.examples:vortex",
        "params": {"center": [0.26, 0.0]},
        "center": [0.26, 0.0],
    },
}


# ------------------------------------------------------------------------------ Section 5
def paper_field_literal(y, yc=(0.26, 0.0), r0=0.085, k0=0.65, v0=0.65, C=50.0, eps=0.00075):
    """Section 5's v(y), typed in from the paper as printed (independent of the library)."""
    y1, y2 = y
    yc1, yc2 = yc
    f = (y1 - yc1) ** 2 + (y2 - yc2) ** 2 - r0**2
    grad_f = np.array([2 * (y1 - yc1), 2 * (y2 - yc2)])
    k = k0 / (abs(f) * np.linalg.norm(grad_f) + eps)
    c = v0 * math.exp(-C * abs(f)) / np.linalg.norm(grad_f)
    return -k * f * np.array([2 * (y1 - yc1), 2 * (y2 - yc2)]) + c * np.array(
        [-2 * (y2 - yc2), 2 * (y1 - yc1)]
    )


def test_paper_circle_defaults_are_section_5():
    f = make({"type": "paper_circle"})
    assert f.params == {
        "center": [0.26, 0.0],
        "radius": 0.085,
        "k0": 0.65,
        "v0": 0.65,
        "C": 50.0,
        "eps": 0.00075,
        "direction": "ccw",
    }
    assert (f.dim, f.ny, f.kind, f.nominal_speed, f.size) == (2, 2, "position", 0.65, 0.085)


@pytest.mark.parametrize(
    "params",
    [{}, {"center": [0.1, -0.3], "radius": 0.2, "k0": 0.3, "v0": 1.1, "C": 7.0, "eps": 0.01}],
)
def test_paper_circle_matches_the_printed_formula(params):
    f = make({"type": "paper_circle", **params})
    lit = {("yc" if k == "center" else "r0" if k == "radius" else k): v for k, v in params.items()}
    rng = np.random.default_rng(0)
    c, r0 = np.array(f.params["center"]), f.params["radius"]
    pts = c + rng.uniform(-3 * r0, 3 * r0, size=(500, 2))
    for y in pts:
        # both sides are O(1) m/s; the only difference is rounding order (~1e-16 relative)
        np.testing.assert_allclose(f.velocity(y), paper_field_literal(y, **lit), rtol=0, atol=1e-12)


def test_paper_circle_speed_on_the_circle_is_v0():
    f = make({"type": "paper_circle"})
    for y in f.curve_points(360):
        assert abs(np.linalg.norm(f.velocity(y)) - 0.65) < 1e-12  # f = 0 up to ~1e-17 there


def test_paper_circle_approach_speed_never_exceeds_k0():
    f = make({"type": "paper_circle", "k0": 0.4})  # k0 != v0 so the check is about k0
    rng = np.random.default_rng(1)
    yc = np.array([0.26, 0.0])
    # radii from 1e-3 r0 to 1e3 m, log-uniform: near, on the circle's band and very far
    r = 10 ** rng.uniform(math.log10(0.085e-3), 3.0, size=5000)
    th = rng.uniform(0, 2 * np.pi, size=5000)
    for ri, ti in zip(r, th, strict=True):
        n = np.array([math.cos(ti), math.sin(ti)])
        v = f.velocity(yc + ri * n)
        assert abs(v @ n) < 0.4  # the normal component k |f| |grad f| < k0 (strictly)
        if ri > 1.0:  # far away the circulation has died out: the speed is below k0 too
            assert np.linalg.norm(v) < 0.4


def test_paper_circle_direction_cw_reverses_the_circulation_only():
    ccw, cw = make({"type": "paper_circle"}), make({"type": "paper_circle", "direction": "cw"})
    y = np.array([0.3, 0.05])
    e = y - np.array([0.26, 0.0])
    n = e / np.linalg.norm(e)
    t = np.array([-n[1], n[0]])
    assert ccw.velocity(y) @ t > 0 and cw.velocity(y) @ t < 0  # counter-clockwise: +t
    np.testing.assert_allclose(ccw.velocity(y) @ n, cw.velocity(y) @ n, atol=1e-15)
    np.testing.assert_allclose(ccw.velocity(y) @ t, -(cw.velocity(y) @ t), atol=1e-15)


def test_paper_circle_is_undefined_at_the_centre():
    f = make({"type": "paper_circle"})
    for y in ([0.26, 0.0], [0.26 + 1e-12, 0.0]):
        with pytest.raises(FieldDomainError, match="centre"):
            f.velocity(y)
        with pytest.raises(FieldDomainError):
            f.velocity_and_jacobian(y)
    assert np.all(np.isfinite(f.velocity([0.26 + 1e-6, 0.0])))  # just outside the tiny ball


# ------------------------------------------------------------------------------ contract
@pytest.mark.parametrize("name", sorted(BUILTIN_SPECS))
def test_contract_of_every_type(name):
    f = make(BUILTIN_SPECS[name])
    assert f.type_name == name
    rng = np.random.default_rng(2)
    pts = f.sample(rng, 20)
    assert pts.shape == (20, f.ny)
    v, jac = f.velocity_and_jacobian(pts[0])
    assert v.shape == (f.dim,) and jac.shape == (f.dim, f.dim)
    np.testing.assert_array_equal(v, f.velocity(pts[0]))
    np.testing.assert_array_equal(jac, f.jacobian(pts[0]))
    assert isinstance(f.distance(pts[0]), float)
    reg = f.region()
    npos = 3 if f.kind == "pose" else f.dim
    assert reg.center.shape == reg.half_widths.shape == (npos,)
    assert np.all(np.abs(pts[:, :npos] - reg.center) <= reg.half_widths + 1e-12)
    json.dumps(f.describe())  # JSON-ready
    # spec() rebuilds an equal field; fields pickle (for parallel sweeps)
    g = make(json.loads(json.dumps(f.spec())))
    np.testing.assert_array_equal(g.velocity(pts[1]), f.velocity(pts[1]))
    h = pickle.loads(pickle.dumps(f))
    np.testing.assert_array_equal(h.velocity(pts[1]), f.velocity(pts[1]))


def _given_in(given, stored, where="spec"):
    """Every key the user gave is in the stored spec with the same value (nested fields too)."""
    if isinstance(given, dict):
        assert isinstance(stored, dict), where
        for key, value in given.items():
            assert key in stored, f"{where}.{key} missing"
            _given_in(value, stored[key], f"{where}.{key}")
    elif isinstance(given, list) and given and isinstance(given[0], dict):
        assert len(given) == len(stored), where
        for i, (a, b) in enumerate(zip(given, stored, strict=True)):
            _given_in(a, b, f"{where}[{i}]")
    else:  # numbers as given: e.g. an un-normalised normal is not stored normalised
        assert np.array_equal(np.asarray(given, dtype=object), np.asarray(stored, dtype=object)
                              ), f"{where}: gave {given!r}, spec() holds {stored!r}"


ROUND_TRIP_SPECS = {
    **BUILTIN_SPECS,
    # un-normalised vectors and a matrix that is a rotation only to 1e-9: each would be
    # normalised (or re-orthonormalised) again on every rebuild if spec() stored the result
    "ellipse3d_axis": {"type": "ellipse3d", "normal": [0.3, -0.5, 1.0], "axis": [2.0, 1.0, 0.1],
                       "angle": 0.4},
    "circle3d_tilted": {"type": "circle3d", "normal": [1.0, 1.0, 1.0]},
    "pose_quaternion": {"type": "pose", "position": {"type": "ellipse3d", "normal": [0, 1, 1]},
                        "quaternion": [0.1, 0.2, 0.3, 0.9]},
    "pose_matrix": {"type": "pose", "position": {"type": "circle3d"},
                    "matrix": [[1.0, 1e-9, 0.0], [-1e-9, 1.0, 0.0], [0.0, 0.0, 1.0]]},
}


@pytest.mark.parametrize("name", sorted(ROUND_TRIP_SPECS))
def test_spec_stores_what_was_given_and_rebuilds_to_the_last_bit(name):
    """Issue 24: spec() stored the normal after normalising it; the rebuilt field normalised it
    again and its velocities differed by 1 ulp, depending on the CPU's summation order.

    Equal by construction now: spec() holds the given values, so ``make(spec)`` repeats the
    same operations on the same inputs (in one process, on one CPU) and the fields agree to the
    last bit; the spec is a fixed point of the round trip."""
    given = ROUND_TRIP_SPECS[name]
    f = make(given)
    spec = json.loads(json.dumps(f.spec()))
    _given_in(given, spec)
    g = make(spec)
    assert json.loads(json.dumps(g.spec())) == spec
    for y in f.sample(np.random.default_rng(5), 10):
        v, jac = f.velocity_and_jacobian(y)
        w, jw = g.velocity_and_jacobian(y)
        np.testing.assert_array_equal(w, v)
        np.testing.assert_array_equal(jw, jac)


@pytest.mark.parametrize("name", sorted(set(BUILTIN_SPECS) - {"python", "attractor"}))
def test_curve_points_lie_on_the_curve_and_carry_the_nominal_speed(name):
    f = make(BUILTIN_SPECS[name])
    pts = f.curve_points(50)
    npos = 3 if f.kind == "pose" else f.dim
    assert pts.shape == (50, npos)
    for p in pts:
        y = np.concatenate([p, np.eye(3).ravel()]) if f.kind == "pose" else p
        assert f.distance(y) < 1e-9 * f.size  # curve samples are exact up to rounding
        if name != "sum":  # the sum's attractor term adds to the speed on the curve
            assert abs(np.linalg.norm(f.velocity(y)[:npos]) - f.nominal_speed) < 1e-9


def test_attractor_curve_is_its_target():
    f = make({"type": "attractor", "target": [0.1, 0.2, 0.3]})
    np.testing.assert_array_equal(f.curve_points(), [[0.1, 0.2, 0.3]])
    assert f.distance([0.1, 0.2, 0.3]) == 0.0
    np.testing.assert_array_equal(f.velocity([0.1, 0.2, 0.3]), np.zeros(3))


def _brute_distance(f, y, n=200_000):
    return float(np.min(np.linalg.norm(f.curve_points(n) - y, axis=1)))


@pytest.mark.parametrize("name", ["ellipse", "superellipse", "cassini", "spline", "ellipse3d"])
def test_distance_matches_brute_force(name):
    f = make(BUILTIN_SPECS[name])
    rng = np.random.default_rng(3)
    reg = f.region()
    pts = reg.center + rng.uniform(-1, 1, size=(15, f.dim)) * reg.half_widths * 3  # incl. far
    for y in pts:
        # 2e5 curve samples: the brute-force value is high by at most the half-spacing squared
        # times the curvature, ~1e-10 m here; the library's value must not be above it
        d, ref = f.distance(y), _brute_distance(f, y)
        assert ref - 1e-9 <= d <= ref + 1e-12 * f.size


def test_generic_3d_distance_agrees_with_the_exact_one():
    from pvfc.fields.curve3d import ImplicitCurve3DField

    f = make(BUILTIN_SPECS["circle3d"])
    for y in f.sample(np.random.default_rng(4), 50):
        # the Lagrange-Newton path converges quadratically: agreement to rounding level
        assert abs(ImplicitCurve3DField.distance(f, y) - f.distance(y)) < 1e-12


# ------------------------------------------------------------------------------ registry
def test_field_types_lists_every_type_with_documented_parameters():
    info = field_types()
    assert set(BUILTIN_SPECS) <= set(info)
    json.dumps(info)
    for name, t in info.items():
        assert t["description"], name
        for pname, p in t["params"].items():
            assert p["description"], (name, pname)
    assert info["paper_circle"]["params"]["radius"] == {
        "default": 0.085,
        "required": False,
        "unit": "m",
        "description": "circle radius r0",
    }
    assert info["paper_circle"]["params"]["eps"]["unit"] == "m^3"
    assert info["spline"]["params"]["points"]["required"] is True


def test_unknown_type_lists_the_known_ones():
    with pytest.raises(UnknownFieldTypeError) as exc:
        make({"type": "circel"})
    msg = str(exc.value)
    assert "'circel'" in msg and "did you mean 'circle'" in msg
    for name in BUILTIN_SPECS:
        assert name in msg
    with pytest.raises(UnknownFieldTypeError, match="no 'type'.*known types: attractor"):
        make({"radius": 0.1})


def test_unknown_parameter_is_named_with_close_match_and_valid_ones():
    with pytest.raises(FieldParameterError) as exc:
        make({"type": "paper_circle", "radus": 0.1})
    msg = str(exc.value)
    assert "'radus'" in msg and "did you mean 'radius'" in msg
    assert "valid parameters: center, radius, k0, v0, C, eps, direction" in msg


def test_missing_required_parameter():
    with pytest.raises(FieldParameterError, match="needs parameter 'points'"):
        make({"type": "spline"})


def test_spec_must_be_a_mapping():
    with pytest.raises(FieldParameterError, match="mapping"):
        make("paper_circle")  # type: ignore[arg-type]


def test_register_makes_a_new_family_available():
    from pvfc.fields.examples import QuarticOvalField
    from pvfc.fields.registry import _REGISTRY, register

    try:
        register("quartic_oval_test")(QuarticOvalField)
        f = make({"type": "quartic_oval_test", "a": 0.12})
        assert f.params["a"] == 0.12 and "quartic_oval_test" in field_types()
        assert field_types()["quartic_oval_test"]["params"]["b"]["unit"] == "m"
    finally:
        _REGISTRY.pop("quartic_oval_test", None)
        QuarticOvalField.type_name = ""


def test_undocumented_constructor_parameter_is_refused_at_registration():
    from pvfc.fields.registry import register

    class Bad(fields.Field):
        """No Args section."""

        def __init__(self, radius: float = 1.0) -> None:
            super().__init__(dim=2, nominal_speed=1.0, size=1.0, params={})

    with pytest.raises(TypeError, match="'radius' is not documented"):
        register("bad_test")(Bad)


# ------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "spec, match",
    [
        ({"type": "paper_circle", "radius": 0.0}, r"'radius' must be > 0 \[m\], got 0.0"),
        ({"type": "paper_circle", "radius": -0.1}, r"'radius' must be > 0"),
        ({"type": "circle", "radius": -1}, r"'radius' must be > 0"),
        ({"type": "circle3d", "radius": 0}, r"'radius' must be > 0"),
        ({"type": "paper_circle", "center": [0.1, 0.2, 0.3]}, r"'center' must be a list of 2"),
        ({"type": "circle3d", "center": [0.1, 0.2]}, r"'center' must be a list of 3"),
        ({"type": "paper_circle", "radius": "big"}, r"'radius' must be a number"),
        ({"type": "paper_circle", "radius": True}, r"'radius' must be a number"),
        ({"type": "paper_circle", "radius": float("nan")}, r"'radius' must be finite"),
        ({"type": "paper_circle", "direction": "left"}, r"'ccw' or 'cw'"),
        ({"type": "ellipse", "semi_axes": [0.1, -0.1]}, r"'semi_axes' must be > 0"),
        ({"type": "superellipse", "exponent": 1.5}, r"'exponent' must be >= 2"),
        ({"type": "cassini", "a": 0.1, "b": 0.09}, r"'b' must exceed 'a'"),
        ({"type": "circle3d", "normal": [0, 0, 0]}, r"'normal' must be a non-zero"),
        ({"type": "ellipse3d", "axis": [0, 0, 2]}, r"'axis' .* is parallel to 'normal'"),
        ({"type": "spline", "points": [[0, 0], [1, 0]]}, r"at least 3 distinct points"),
        ({"type": "spline", "points": [[0, 0], [1, 0], [1, 0], [0, 1]]}, r"coincide"),
        ({"type": "spline", "points": [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}, r"\[y1, y2\] pairs"),
        ({"type": "spline", "points": SPLINE_POINTS, "closed": False}, r"'closed' must be true"),
        ({"type": "spline", "points": [[0, 0], [1, 1], [1, 0], [0, 1]]}, r"crosses itself"),
        ({"type": "attractor", "max_speed": 0}, r"'max_speed' must be > 0"),
        ({"type": "scale", "field": {"type": "circle"}, "factor": 0}, r"'factor' must be > 0"),
        ({"type": "scale", "field": "circle"}, r"'field' must be a field mapping"),
        ({"type": "sum", "fields": []}, r"non-empty list"),
        (
            {"type": "sum", "fields": [{"type": "circle"}, {"type": "circle3d"}]},
            r"fields\[1\] .* does not match fields\[0\]",
        ),
        ({"type": "pose", "position": {"type": "circle"}}, r"must be a 3-D position field"),
        ({"type": "pose", "rpy": [0, 0, 0], "quaternion": [0, 0, 0, 1]}, r"give the target"),
        ({"type": "pose", "quaternion": [0, 0, 0, 0]}, r"must be non-zero"),
        ({"type": "pose", "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}, r"not a rotation"),
        ({"type": "pose", "matrix": [[1, 0], [0, 1]]}, r"3x3 rotation matrix"),
    ],
)
def test_bad_parameters_raise_typed_errors_with_clear_messages(spec, match):
    with pytest.raises(FieldParameterError, match=match):
        make(spec)


@pytest.mark.parametrize("name", sorted(BUILTIN_SPECS))
def test_wrong_shape_and_non_finite_y_are_typed_errors(name):
    f = make(BUILTIN_SPECS[name])
    good = f.sample(np.random.default_rng(5), 1)[0]
    for bad in (good[:-1], np.concatenate([good, [0.0]]), good[None, :], "abc"):
        with pytest.raises(fields.FieldInputShapeError, match=rf"shape \({f.ny},\)"):
            f.velocity(bad)
        with pytest.raises(ShapeError):  # also a ShapeError for the controller's handlers
            f.velocity_and_jacobian(bad)
    for val in (np.nan, np.inf):
        y = good.copy()
        y[0] = val
        for method in (f.velocity, f.jacobian, f.velocity_and_jacobian, f.distance):
            with pytest.raises(fields.NonFiniteFieldInputError, match="finite"):
                method(y)
        with pytest.raises(NonFiniteInputError):
            f.velocity(y)


@pytest.mark.parametrize(
    "spec, points",
    [
        ({"type": "circle"}, [[0.26, 0.0]]),
        ({"type": "ellipse", "angle": 0.3}, [[0.26, 0.0]]),
        ({"type": "superellipse"}, [[0.26, 0.0]]),
        ({"type": "cassini"}, [[0.26, 0.0], [0.33, 0.0], [0.19, 0.0]]),  # centre and foci
        (
            {"type": "circle3d", "normal": [0, 1, 1]},
            [[0.4, 0.0, 0.4], [0.4, 0.3, 0.7], [0.4, -1.0, -0.6]],
        ),  # on the axis
        ({"type": "ellipse3d"}, [[0.4, 0.0, 0.4], [0.4, 0.0, 0.9]]),
    ],
)
def test_undefined_points_raise_domain_errors(spec, points):
    f = make(spec)
    for y in points:
        for method in (f.velocity, f.jacobian, f.velocity_and_jacobian):
            with pytest.raises(FieldDomainError, match="undefined"):
                method(y)


@pytest.mark.parametrize("name", sorted(BUILTIN_SPECS))
def test_never_nan_silently(name):
    """Over a big box (including the undefined points), each call returns finite values
    or raises a typed FieldError."""
    f = make(BUILTIN_SPECS[name])
    rng = np.random.default_rng(6)
    reg = f.region()
    npos = len(reg.center)
    pts = reg.center + rng.uniform(-3, 3, size=(300, npos)) * reg.half_widths
    # add the box centre: the centre of every curve here, an undefined point for most
    pts = np.vstack([reg.center, pts])
    for p in pts:
        y = np.concatenate([p, so3_exp(rng.normal(size=3)).ravel()]) if f.kind == "pose" else p
        try:
            v, jac = f.velocity_and_jacobian(y)
        except FieldError:
            continue
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(jac))
        assert math.isfinite(f.distance(y)) or name == "python"


# ------------------------------------------------------------------------------ user fields
@pytest.fixture()
def user_module(tmp_path, monkeypatch):
    (tmp_path / "pvfc_user_fields_test.py").write_text(
        textwrap.dedent("""
        import numpy as np

        def good(y, gain=1.0):
            return -gain * np.asarray(y)

        def good_jac(y, gain=1.0):
            return -gain * np.eye(len(y))

        def three(y):
            return np.zeros(3)

        def nan(y):
            return np.array([np.nan, 0.0])

        def nan_far(y):
            return np.array([np.nan, 0.0]) if y[0] > 1.0 else np.zeros(2)

        def boom(y):
            raise ZeroDivisionError("user bug")

        def text(y):
            return "fast"

        def bad_jac(y):
            return np.zeros((3, 3))

        NOT_CALLABLE = 3.0
    """)
    )
    (tmp_path / "pvfc_user_broken_test.py").write_text("raise RuntimeError('broken module')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "pvfc_user_fields_test"
    sys.modules.pop("pvfc_user_fields_test", None)
    sys.modules.pop("pvfc_user_broken_test", None)


def test_python_field_with_params_and_analytic_jacobian(user_module):
    f = make(
        {
            "type": "python",
            "target": f"{user_module}:good",
            "params": {"gain": 3.0},
            "jacobian": f"{user_module}:good_jac",
        }
    )
    np.testing.assert_allclose(f.velocity([0.1, 0.2]), [-0.3, -0.6], rtol=1e-15)
    np.testing.assert_array_equal(f.jacobian([0.1, 0.2]), -3.0 * np.eye(2))


def test_python_field_finite_difference_step_and_accuracy(user_module):
    f = make({"type": "python", "target": "pvfc.fields.examples:vortex", "size": 0.08})
    assert f._h == pytest.approx(np.finfo(float).eps ** (1 / 3) * 0.08)  # h = cbrt(eps) size
    from pvfc.fields.examples import vortex_jacobian

    for y in f.sample(np.random.default_rng(7), 100):
        # central differences with h = cbrt(eps) size on a cubic polynomial field: the
        # truncation error h^2 |v'''| / 6 ~ 1e-11 and the rounding eps |v| / h ~ 1e-11 [1/s]
        np.testing.assert_allclose(f.jacobian(y), vortex_jacobian(y), atol=1e-8)


def test_python_field_distance_from_curve_or_callable():
    base = {"type": "python", "target": "pvfc.fields.examples:vortex"}
    none = make(base)
    assert math.isnan(none.distance([0.3, 0.0]))  # documented: no curve known
    assert none.curve_points().shape == (0, 2)
    exact = make({**base, "distance": "pvfc.fields.examples:vortex_distance"})
    poly = make({**base, "curve": "pvfc.fields.examples:vortex_curve"})
    y = np.array([0.4, 0.1])
    assert exact.distance(y) == pytest.approx(math.hypot(0.14, 0.1) - 0.08, abs=1e-15)
    # polyline of 4096 chords on r = 0.08: sagitta r (1 - cos(pi/4096)) ~ 2.4e-8 m
    assert abs(poly.distance(y) - exact.distance(y)) < 3e-8
    assert poly.curve_points(10).shape == (10, 2)


@pytest.mark.parametrize(
    "target, match",
    [
        ("pvfc.fields.examples.vortex", r"must be a string 'module:callable'"),
        ("a:b:c", r"must be a string 'module:callable'"),
        (":vortex", r"must be a string 'module:callable'"),
        (42, r"must be a string 'module:callable'"),
        ("no_such_module_pvfc_xyz:f", r"cannot import module 'no_such_module_pvfc_xyz'"),
        ("pvfc_user_broken_test:f", r"importing module .* raised RuntimeError: broken module"),
        ("pvfc.fields.examples:vortx", r"has no attribute 'vortx'.*did you mean 'vortex'"),
        ("{mod}:NOT_CALLABLE", r"is a float, not a callable"),
        ("{mod}:three", r"must return shape \(2,\), got \(3,\)"),
        ("{mod}:nan", r"non-finite values"),
        ("{mod}:boom", r"raised ZeroDivisionError: user bug"),
        ("{mod}:text", r"not an array of numbers"),
    ],
)
def test_bad_user_callable_is_a_user_field_error(user_module, target, match):
    if isinstance(target, str):
        target = target.format(mod=user_module)
    with pytest.raises(UserFieldError, match=match):
        make({"type": "python", "target": target})


def test_user_field_errors_at_call_time_and_in_the_jacobian(user_module):
    f = make({"type": "python", "target": f"{user_module}:nan_far"})
    with pytest.raises(UserFieldError, match="non-finite"):
        f.velocity([2.0, 0.0])
    with pytest.raises(UserFieldError, match=r"must return shape \(2, 2\)"):
        make(
            {
                "type": "python",
                "target": f"{user_module}:good",
                "jacobian": f"{user_module}:bad_jac",
            }
        )
    with pytest.raises(UserFieldError, match="integer >= 1"):
        make({"type": "python", "target": f"{user_module}:good", "dim": 0})


# ------------------------------------------------------------------------------ composition
def test_sum_and_scale_add_and_scale_velocity_and_jacobian():
    a, b = {"type": "circle"}, {"type": "attractor", "target": [0.3, 0.0], "max_speed": 0.05}
    s = make({"type": "sum", "fields": [a, b]})
    fa, fb = make(a), make(b)
    k = make({"type": "scale", "field": a, "factor": 2.5})
    for y in s.sample(np.random.default_rng(8), 20):
        np.testing.assert_allclose(s.velocity(y), fa.velocity(y) + fb.velocity(y), atol=1e-15)
        np.testing.assert_allclose(s.jacobian(y), fa.jacobian(y) + fb.jacobian(y), atol=1e-13)
        np.testing.assert_allclose(k.velocity(y), 2.5 * fa.velocity(y), atol=1e-15)
        np.testing.assert_allclose(k.jacobian(y), 2.5 * fa.jacobian(y), atol=1e-13)
        assert s.distance(y) == fa.distance(y) == k.distance(y)
    assert k.nominal_speed == 2.5 * fa.nominal_speed


def test_pose_sum_keeps_the_pose_kind():
    p = {"type": "pose", "position": {"type": "circle3d"}}
    s = make({"type": "sum", "fields": [p, p]})
    assert (s.kind, s.dim, s.ny) == ("pose", 6, 12)


# ------------------------------------------------------------------------------ pose sign
def test_pose_angular_velocity_sign_and_frame():
    rt = so3_exp(np.array([0.3, -0.5, 0.8]))
    f = make({"type": "pose", "matrix": rt.tolist(), "k_R": 3.0})
    p = f.curve_points(1)[0]
    z = np.array([0.0, 0.0, 1.0])
    # rotated by 0.2 rad about world z from the target: omega = -3 * 0.2 z (world frame)
    y = np.concatenate([p, (so3_exp(0.2 * z) @ rt).ravel()])
    np.testing.assert_allclose(f.velocity(y)[3:], -0.6 * z, atol=1e-12)
    # rotated about the target's own z axis: the world-frame omega is along R_t z
    y = np.concatenate([p, (rt @ so3_exp(0.2 * z)).ravel()])
    np.testing.assert_allclose(f.velocity(y)[3:], -0.6 * (rt @ z), atol=1e-12)
    assert f.angle_error(y) == pytest.approx(0.2, abs=1e-12)


def test_so3_log_near_and_at_pi():
    from pvfc.fields._math import so3_log

    a = np.array([0.48, -0.6, 0.64])  # unit axis
    for th in (np.pi - 1e-3, np.pi - 1e-5, np.pi - 1e-8):
        # the near-pi branch recovers axis and angle; sin(th) ~ 1e-8 limits it to ~1e-8
        np.testing.assert_allclose(so3_log(so3_exp(th * a)), th * a, atol=1e-7)
    # at exactly pi (R = 2 a a^T - I, symmetric: no sign information) the documented choice
    # is the axis with a non-negative largest component (here a_z, so +a, for a and -a)
    r_pi = 2.0 * np.outer(a, a) - np.eye(3)
    np.testing.assert_allclose(so3_log(r_pi), np.pi * a, atol=1e-12)
    np.testing.assert_allclose(so3_log(2.0 * np.outer(-a, -a) - np.eye(3)), np.pi * a, atol=1e-12)
    f = make({"type": "pose"})
    y = np.concatenate([f.curve_points(1)[0], r_pi.ravel()])
    v, jac = f.velocity_and_jacobian(y)  # documented value, finite
    np.testing.assert_allclose(v[3:], -2.0 * np.pi * a, atol=1e-6)
    assert np.all(np.isfinite(jac))


def test_paper_circle_jacobian_on_the_circle_is_a_one_sided_limit():
    # centre 0, r0 = 0.5: f(0.5, 0) = 0.25 - 0.25 is exactly 0, where the outer limit is used
    f = make({"type": "paper_circle", "center": [0.0, 0.0], "radius": 0.5})
    on = np.array([0.5, 0.0])
    outer, inner = f.jacobian(on * (1 + 1e-9)), f.jacobian(on * (1 - 1e-9))
    # 5e-10 m away the Jacobian differs from its one-sided limit by ~1e-6 relative (it
    # varies over eps / |grad f|^2 = 7.5e-4 m here)
    np.testing.assert_allclose(f.jacobian(on), outer, rtol=0, atol=1e-5 * np.max(np.abs(outer)))
    assert np.max(np.abs(outer - inner)) > 1.0  # the jump across the circle is O(1/s)
    # elsewhere on the circle f = +-1e-17 after rounding: one of the two limits, never NaN
    g = make({"type": "paper_circle"})
    for y in g.curve_points(16):
        e = (y - [0.26, 0.0]) * 1e-9
        jac = g.jacobian(y)
        assert min(
            np.max(np.abs(jac - g.jacobian(y + e))), np.max(np.abs(jac - g.jacobian(y - e)))
        ) < 1e-6 * np.max(np.abs(jac))


def test_pose_target_forms_agree():
    rpy = [0.1, -0.4, 2.0]
    a = make({"type": "pose", "rpy": rpy}).target_rotation
    cr, sr, cp, sp, cy, sy = (f(x) for x in rpy for f in (math.cos, math.sin))
    # Rz(yaw) Ry(pitch) Rx(roll), written out independently
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    np.testing.assert_allclose(a, rz @ ry @ rx, atol=1e-15)
    # the same rotation as a quaternion (x, y, z, w), from the axis-angle form
    from pvfc.fields._math import so3_log

    phi = so3_log(a)
    ang = np.linalg.norm(phi)
    q = np.concatenate([math.sin(ang / 2) * phi / ang, [math.cos(ang / 2)]])
    b = make({"type": "pose", "quaternion": (3.0 * q).tolist()}).target_rotation  # unnormalised
    c = make({"type": "pose", "matrix": a.tolist()}).target_rotation
    np.testing.assert_allclose(b, a, atol=1e-14)
    np.testing.assert_allclose(c, a, atol=1e-14)


# ------------------------------------------------------------------------------ bounds
def test_bounds_of_a_linear_user_field_are_exact(user_module):
    f = make(
        {
            "type": "python",
            "target": f"{user_module}:good",
            "params": {"gain": 2.0},
            "jacobian": f"{user_module}:good_jac",
        }
    )
    pts = np.array([[0.1, 0.0], [0.0, -0.3], [0.2, 0.2]])
    b = estimate_bounds(f, pts)
    assert b == (pytest.approx(0.6, abs=1e-15), pytest.approx(2.0, abs=1e-15))
    assert b.v_M1 == b[0] and b.v_M2 == b[1]


def test_bounds_of_the_attractor():
    f = make({"type": "attractor", "target": [0.0, 0.0], "gain": 4.0, "max_speed": 0.3})
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [0.01, 0.02]])
    b = estimate_bounds(f, pts)
    # sup |v| approaches v_max from below far away (tanh(4 * 10 / 0.3) = 1 in doubles);
    # sup |dv/dy| is the linear rate at the target: J = -gain I there
    assert b.v_M1 == pytest.approx(0.3, abs=1e-15) and b.v_M1 <= 0.3
    assert b.v_M2 == pytest.approx(4.0, abs=1e-12)


def test_bounds_of_the_paper_circle_over_its_region():
    f = make({"type": "paper_circle"})
    b = region_bounds(f, k=500)
    # |v|^2 = (normal)^2 + (tangential)^2 <= k0^2 + v0^2; the speed peaks at v0 on the circle
    # itself, which the region's samples avoid, so add points of the circle
    on = estimate_bounds(
        f, np.vstack([f.sample(np.random.default_rng(0), 500), f.curve_points(64)])
    )
    assert b.v_M1 < 0.65 and on.v_M1 == pytest.approx(0.65, abs=1e-12)
    assert on.v_M1 <= math.hypot(0.65, 0.65)
    # near the circle the normal slope is k0 |grad f|^2 / eps = 0.65 * 0.17^2 / 0.00075 ~ 25/s
    assert b.v_M2 > 20.0
    with pytest.raises(FieldParameterError, match=r"shape \(k, 2\)"):
        estimate_bounds(f, np.zeros((4, 3)))

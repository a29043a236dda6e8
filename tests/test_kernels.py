"""The compiled kernels (pvfc.kernels) against the NumPy reference they replace.

Equivalence: the compiled step and the NumPy step on random states of every catalog arm (and
the pose task), every estimator, every option the compiled path covers; every built-in field's
compiled program against its ``velocity_and_jacobian``. Norm-wise relative agreement 1e-12
where sigma_min(J) > epsilon: both sides do the same arithmetic in another order (rounding
~1e-16 relative), amplified by cond(J J^T) <= (sigma_max / epsilon)^2 ~ 1e3 for these arms.

Path selection by declared capability: subclasses overriding an evaluation without declaring
``kernel`` (fields and estimators) and user fields run their Python methods, inside the
compiled step. The switch (PVFC_NO_JIT) and the cache's location.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import CATALOG_ARMS, LinearField, robot

from pvfc import estimators, fields, kernels
from pvfc.controller import VelocityFieldController
from pvfc.dls import Damping
from pvfc.estimators import (
    BackwardDifference,
    DirtyDerivative,
    MeasuredVelocity,
    PositionFilter,
)
from pvfc.exceptions import FieldDomainError, NonFiniteInputError, SingularityError
from pvfc.kernels.programs import estimator_program, field_program

pytestmark = pytest.mark.skipif(not kernels.jit_enabled(), reason="PVFC_NO_JIT is set")

ROOT = Path(__file__).resolve().parents[1]
RTOL = 1e-12

FIELD_SPECS = {
    "paper_circle": {"type": "paper_circle"},
    "circle": {"type": "circle", "center": [0.2, 0.1], "radius": 0.07, "direction": "cw"},
    "ellipse": {"type": "ellipse", "angle": 0.3},
    "superellipse": {"type": "superellipse", "angle": -0.2, "exponent": 6.0},
    "cassini": {"type": "cassini", "angle": 0.5},
    "spline": {"type": "spline",
               "points": [[0.3, 0.0], [0.26, 0.05], [0.2, 0.02], [0.22, -0.05], [0.28, -0.04]]},
    "circle3d": {"type": "circle3d", "normal": [0.2, 0.3, 1.0]},
    "ellipse3d": {"type": "ellipse3d", "normal": [0.1, -0.3, 1.0], "angle": 0.4},
    "pose": {"type": "pose", "rpy": [0.1, 0.2, 0.3],
             "position": {"type": "ellipse3d", "semi_axes": [0.1, 0.05]}},
    "attractor": {"type": "attractor"},
    "attractor3d": {"type": "attractor", "target": [0.3, 0.1, 0.2]},
    "sum": {"type": "sum", "fields": [{"type": "circle"}, {"type": "attractor", "gain": 1.0}]},
    "scale": {"type": "scale", "field": {"type": "cassini"}, "factor": 2.5},
    "pose-sum": {"type": "pose", "k_R": 3.0, "position": {
        "type": "sum", "fields": [{"type": "circle3d"},
                                  {"type": "scale", "factor": 0.5,
                                   "field": {"type": "attractor", "target": [0.4, 0.0, 0.4]}}]}},
}


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


@pytest.mark.parametrize("name", sorted(FIELD_SPECS))
def test_compiled_field_equals_numpy_field(name):
    field = fields.make(FIELD_SPECS[name])
    evaluate = kernels.field_kernel(field)
    assert evaluate is not None, "every built-in field has a kernel"
    rng = np.random.default_rng(7)
    ys = field.sample(rng, 150)
    for y in ys:
        v, jac = field.velocity_and_jacobian(y)
        kv, kj = evaluate(y)
        # the spline's closest point: the same Newton iteration from the same start on both
        # sides (solver tolerance 1e-13 L), so rounding-level agreement as the others
        assert rel(kv, v) <= RTOL and rel(kj, jac) <= RTOL, (name, y)
    if field.kind == "pose":
        # rotations within 1e-4 rad of pi from the target (log3's third branch): the log is
        # ill-conditioned there (axis from differences ~ pi - angle), rounding grows by
        # 1 / (pi - angle) ~ 2e4
        for k, axis in enumerate(np.eye(3)):
            y = ys[k].copy()
            y[3:] = (fields.pose.so3_exp(axis * (np.pi - 5e-5)) @ field.target_rotation).ravel()
            v, jac = field.velocity_and_jacobian(y)
            kv, kj = evaluate(y)
            assert rel(kv, v) <= 1e-9 and rel(kj, jac) <= 1e-9, (name, y)


def test_compiled_field_raises_the_reference_error_where_undefined():
    field = fields.make({"type": "circle", "center": [0.2, 0.1]})
    evaluate = kernels.field_kernel(field)
    with pytest.raises(FieldDomainError):
        evaluate(np.array([0.2, 0.1]))


def _arm_case(name: str, task: str | None = None):
    r = robot(name, task)
    q0 = np.asarray(r.q_ref, float)
    if r.task.kind == "pose":
        p0 = r.ee_position(q0)
        circle = {"type": "circle3d", "center": (p0 + [0.0, 0.06, 0.0]).tolist(), "radius": 0.05}
        f = fields.make({"type": "pose", "position": circle,
                         "matrix": r.ee_rotation(q0).tolist()})
    elif r.m == 2:
        y0 = r.h(q0)
        f = fields.make({"type": "circle", "center": (y0 + [0.0, 0.06]).tolist(),
                         "radius": 0.05})
    else:
        p0 = r.ee_position(q0)
        f = fields.make({"type": "circle3d", "center": (p0 + [0.0, 0.06, 0.0]).tolist(),
                         "radius": 0.05})
    return r, f, q0


def _estimator(kind: str, n: int):
    return {
        "filter": lambda: PositionFilter(n, 1000.0),
        "euler": lambda: PositionFilter(n, 500.0, discretization="euler"),
        "difference": lambda: BackwardDifference(n),
        "dirty": lambda: DirtyDerivative(n, 300.0),
        "velocity": lambda: MeasuredVelocity(n),
    }[kind]() if kind in _KERNEL_ESTIMATORS else estimators.make({"type": kind}, n)


#: estimators with a compiled update; the others (issue 13's baselines) run their Python
#: update inside the compiled step
_KERNEL_ESTIMATORS = ("filter", "euler", "difference", "dirty", "velocity")
_PYTHON_ESTIMATORS = ("kalman", "levant", "least_squares", "high_gain", "adaptive_window")


def _pair(r, f, est_kind, **kw):
    def make():
        return VelocityFieldController(r, f, _estimator(est_kind, r.n), 5.0, **kw)

    return make(), make()


def _compare_runs(fast, ref, q0, rng, steps=40, scale=2e-3, check_sigma=True):
    fast.reset(q0)
    ref.reset(q0)
    ref._compiled = None  # the NumPy reference
    assert fast._compiled is not None
    eps = fast.damping.epsilon
    q = q0.copy()
    compared = 0
    for _ in range(steps):
        q = q + rng.normal(size=q.size) * scale
        qd = rng.normal(size=q.size)
        a, b = fast.step(q, 1e-3, qd), ref.step(q, 1e-3, qd)
        if check_sigma and not b.sigma_min > eps:
            continue
        compared += 1
        terms = _limit_terms(ref, q) if b.velocity_scale < 1.0 else None
        for name in a._fields:
            x, y = getattr(a, name), getattr(b, name)
            if name == "omega_d_dot" and terms is not None:
                # the velocity limit's s^2 a + s (grad s . a) omega_d: its two terms cancel
                # in part (the limit holds the speed ratio), so the rounding of a (~1e-15
                # relative) is relative to the terms' size, not to the (smaller) sum
                assert np.linalg.norm(x - y) <= RTOL * max(terms, np.linalg.norm(y)), (x, y)
            elif isinstance(y, np.ndarray):
                assert rel(x, y) <= RTOL, (name, x, y)
            else:
                assert x == pytest.approx(y, rel=RTOL, abs=1e-300), name
    return compared


def _limit_terms(ctrl, q):
    """||s^2 a|| + ||s (grad s . a) omega_d|| of the velocity limit's omega_s*' at q (NumPy)."""
    k = ctrl.resolve(q)
    free = k._replace(omega_d=k.omega_free, scale=1.0, omega_free=None, scaling=None)
    a = ctrl.desired_acceleration(q, free)
    s = k.scale
    return float(np.linalg.norm(s * s * a)
                 + abs(s * float(k.scaling.grad @ a)) * np.linalg.norm(k.omega_free))


@pytest.mark.parametrize("name", [*CATALOG_ARMS, "ur5-pose"])
def test_compiled_step_equals_numpy_step_on_every_catalog_arm(name):
    arm, _, task = name.partition("-")
    r, f, q0 = _arm_case(arm, task or None)
    fast, ref = _pair(r, f, "filter")
    assert _compare_runs(fast, ref, q0, np.random.default_rng(1)) >= 20


@pytest.mark.parametrize("est", [*_KERNEL_ESTIMATORS, *_PYTHON_ESTIMATORS])
@pytest.mark.parametrize("name", ["paper_2link", "panda"])
def test_compiled_step_equals_numpy_step_for_every_estimator(name, est):
    r, f, q0 = _arm_case(name)
    fast, ref = _pair(r, f, est)
    assert _compare_runs(fast, ref, q0, np.random.default_rng(2)) >= 20
    want = est in _KERNEL_ESTIMATORS and est != "velocity"
    assert (fast._compiled.estimator_code != 0) == want


@pytest.mark.parametrize(
    "kw",
    [{"torque_limit": 0.5}, {"torque_path": "explicit"}, {"friction": 0.0},
     {"nullspace_gain": 2.0}, {"nullspace_gain": 2.0, "damping": Damping(10.0, 0.05)},
     {"damping": Damping(10.0, 0.05)}],
    ids=["saturated", "explicit", "no-friction", "posture", "posture-damped", "damped"],
)
def test_compiled_step_options_equal_numpy_step(kw):
    r, f, q0 = _arm_case("panda")
    fast, ref = _pair(r, f, "filter", **kw)
    damped = "damping" in kw
    # damped everywhere (epsilon = 10 m): the eigen-solvers differ (Jacobi here, LAPACK there),
    # the formulas are the same; agreement is still at rounding level
    n = _compare_runs(fast, ref, q0, np.random.default_rng(3), check_sigma=not damped)
    assert n >= 20


@pytest.mark.parametrize("name", ["paper_2link", "ur5-pose"])
def test_compiled_step_damped_zone_equals_numpy(name):
    arm, _, task = name.partition("-")
    r, f, q0 = _arm_case(arm, task or None)
    fast, ref = _pair(r, f, "filter", damping=Damping(10.0, 0.05))
    assert _compare_runs(fast, ref, q0, np.random.default_rng(4), check_sigma=False) >= 20
    assert ref.step(q0, 1e-3).lambda2 > 0


def test_python_field_runs_inside_the_compiled_step():
    r = robot("panda")
    f = LinearField(3, 3, seed=1, p0=r.ee_position(r.q_ref) + 0.05)
    assert field_program(f) is None
    fast, ref = _pair(r, f, "filter")
    assert _compare_runs(fast, ref, np.asarray(r.q_ref, float), np.random.default_rng(5)) >= 20


def test_user_python_field_takes_the_general_path(tmp_path, monkeypatch):
    mod = tmp_path / "my_kernel_field.py"
    mod.write_text("import numpy as np\n"
                   "def v(y):\n    return -(np.asarray(y) - [0.3, 0.1])\n"
                   "def jac(y):\n    return -np.eye(2)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    f = fields.make({"type": "python", "target": "my_kernel_field:v",
                     "jacobian": "my_kernel_field:jac", "dim": 2})
    assert field_program(f) is None
    r = robot("paper_2link")
    fast, ref = _pair(r, f, "filter")
    assert _compare_runs(fast, ref, np.array([0.5, 1.2]), np.random.default_rng(6)) >= 20


class _DoubledCircle(fields.contour2d.CircleField):
    """Overrides an evaluation without declaring the kernel: must take the general path."""

    def _local(self, u, v):
        f, fu, fv, fuu, fuv, fvv = super()._local(u, v)
        return 2 * f, 2 * fu, 2 * fv, 2 * fuu, 2 * fuv, 2 * fvv


class _FastCircleVelocity(fields.contour2d.CircleField):
    def velocity_and_jacobian(self, y):
        v, jac = super().velocity_and_jacobian(y)
        return 2.0 * v, 2.0 * jac


class _DeclaredCircle(fields.contour2d.CircleField):
    capabilities = frozenset({"kernel"})  # declares again: keeps the kernel (its duty)


class _FilterOverride(PositionFilter):
    def _update(self, q, omega_d, dt, qdot):
        return 0.5 * super()._update(q, omega_d, dt, qdot)


def test_declared_capability_selects_the_path_for_fields():
    base = {"center": [0.26, 0.0], "radius": 0.085}
    assert field_program(fields.contour2d.CircleField(**base)) is not None
    assert field_program(_DoubledCircle(**base)) is None
    assert field_program(_FastCircleVelocity(**base)) is None
    assert field_program(_DeclaredCircle(**base)) is not None
    # a composite with a term that has no kernel runs every term in Python
    s = fields.compose.SumField([fields.make({"type": "circle"}), _DoubledCircle(**base)])
    assert field_program(s) is None
    # the example family (a user subclass of the implicit base, without a declaration)
    from pvfc.fields.examples import QuarticOvalField

    assert field_program(QuarticOvalField()) is None


def test_overriding_field_subclass_is_honoured_by_the_compiled_step():
    r = robot("paper_2link")
    f = _FastCircleVelocity(center=[0.26, 0.0], radius=0.085)
    fast, ref = _pair(r, f, "filter")
    assert _compare_runs(fast, ref, np.array([0.5, 1.2]), np.random.default_rng(8)) >= 20
    out = fast.step(np.array([0.5, 1.2]), 1e-3)
    y = r.h(np.array([0.5, 1.2]))
    np.testing.assert_allclose(out.v, 2.0 * fields.contour2d.CircleField(
        center=[0.26, 0.0], radius=0.085).velocity(y), rtol=1e-14)


def test_declared_capability_selects_the_path_for_estimators():
    def started(est):
        est.reset(np.zeros(3), np.zeros(3))
        return est

    for cls in (PositionFilter, BackwardDifference, DirtyDerivative):
        assert estimator_program(started(cls(3))) is not None, cls
    assert estimator_program(started(MeasuredVelocity(3))) is None
    assert estimator_program(started(_FilterOverride(3))) is None
    r, f, q0 = _arm_case("panda")
    ctrl = VelocityFieldController(r, f, _FilterOverride(r.n, 1000.0), 5.0)
    ref = VelocityFieldController(r, f, _FilterOverride(r.n, 1000.0), 5.0)
    assert _compare_runs(ctrl, ref, q0, np.random.default_rng(9)) >= 20
    assert ctrl._compiled.estimator_code == 0


def test_estimator_state_hand_over_between_kernel_and_python():
    """Compiled steps, a direct Python update, compiled steps again: same as all-Python."""
    r, f, q0 = _arm_case("panda")
    fast, ref = _pair(r, f, "filter")
    fast.reset(q0)
    ref.reset(q0)
    ref._compiled = None
    rng = np.random.default_rng(10)
    q = q0.copy()
    for k in range(30):
        q = q + rng.normal(size=q.size) * 1e-3
        a, b = fast.step(q, 1e-3), ref.step(q, 1e-3)
        if k == 15:  # the Python object takes the state back, then hands it over again
            np.testing.assert_allclose(fast.estimator.state, ref.estimator.state, rtol=1e-13)
            wd = a.omega_d
            xa = fast.estimator.update(q, wd, 0.0)
            xb = ref.estimator.update(q, wd, 0.0)
            np.testing.assert_allclose(xa, xb, rtol=1e-13)
        assert rel(a.tau, b.tau) <= RTOL


def test_compiled_step_raises_the_reference_errors():
    r = robot("paper_2link")
    f = fields.make({"type": "paper_circle"})
    ctrl = VelocityFieldController(r, f, PositionFilter(2), 5.0, damping=Damping(0.0, 0.0))
    ctrl.reset(np.array([0.5, 1.2]))
    assert ctrl._compiled is not None
    with pytest.raises(NonFiniteInputError):
        ctrl.step(np.array([0.5, np.nan]), 1e-3)
    with pytest.raises(NonFiniteInputError):
        ctrl.step(np.array([0.5, 1.2]), -1.0)
    with pytest.raises(SingularityError):
        ctrl.step(np.array([0.5, 0.0]), 1e-3)  # stretched arm: J singular, damping off
    # the field's centre: the reference raises its FieldDomainError
    q1 = np.array([0.6, 1.1])
    circ = fields.make({"type": "circle", "center": r.h(q1).tolist()})
    c2 = VelocityFieldController(r, circ, PositionFilter(2), 5.0)
    c2.reset(np.array([0.5, 1.2]))
    with pytest.raises(FieldDomainError):
        c2.step(q1, 1e-3)


def test_no_jit_switch_selects_the_numpy_path(monkeypatch):
    monkeypatch.setenv("PVFC_NO_JIT", "1")
    assert not kernels.jit_enabled()
    r = robot("paper_2link")
    ctrl = VelocityFieldController(r, fields.make({"type": "paper_circle"}), PositionFilter(2), 5.0)
    ctrl.reset(np.array([0.5, 1.2]))
    assert ctrl._compiled is None
    assert kernels.field_kernel(fields.make({"type": "circle"})) is None


def test_no_jit_process_never_imports_numba():
    code = ("import sys, numpy as np\n"
            "from pvfc.robot import load_robot\nfrom pvfc import fields\n"
            "from pvfc.controller import VelocityFieldController\n"
            "from pvfc.estimators import PositionFilter\n"
            "r = load_robot('paper_2link')\n"
            "c = VelocityFieldController(r, fields.make({'type': 'paper_circle'}), "
            "PositionFilter(2), 5.0)\n"
            "c.reset(np.array([0.5, 1.2])); c.step(np.array([0.5, 1.21]), 1e-3)\n"
            "assert 'numba' not in sys.modules, 'numba imported'\n")
    env = {**os.environ, "PVFC_NO_JIT": "1", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_numba_cache_is_under_the_venv_or_the_user_cache_never_beside_the_sources():
    numba = kernels.numba_module()
    where = Path(numba.config.CACHE_DIR).resolve()
    assert where == kernels.kernel_cache_dir().resolve()
    assert where.parent == kernels.cache_dir().resolve()
    if os.environ.get("NUMBA_CACHE_DIR"):
        assert where.parent == Path(os.environ["NUMBA_CACHE_DIR"]).resolve()
    else:
        venv = Path(sys.prefix).resolve()
        user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache").resolve()
        assert venv in where.parents or user in where.parents, where
    # numba's default (an __pycache__ beside the kernels' sources) is never used
    assert (ROOT / "pvfc") not in where.parents
    assert not list((ROOT / "pvfc" / "kernels").glob("__pycache__/*.nbi"))


def test_cache_dir_choice(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "c"))
    assert kernels.cache_dir() == tmp_path / "c"
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setattr(sys, "prefix", sys.base_prefix)  # not in a virtual environment
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert kernels.cache_dir() == tmp_path / "xdg" / "pvfc" / "numba"


def test_the_cache_is_kept_per_version_of_every_kernel_source(tmp_path, monkeypatch):
    """numba checks a cached kernel against its own file only, so a kernel calling one from
    another module (the fused period's hand-off calls the torque kernel) would keep a stale
    callee: the cache folder carries a digest of all the kernel sources."""
    from pvfc.kernels import _numba

    digest = _numba.sources_digest()
    assert kernels.kernel_cache_dir().name == f"src-{digest}"
    fake = tmp_path / "kernels"
    fake.mkdir()
    for src in Path(_numba.__file__).parent.glob("*.py"):
        (fake / src.name).write_bytes(src.read_bytes())
    monkeypatch.setattr(_numba, "__file__", str(fake / "_numba.py"))
    assert _numba.sources_digest() == digest
    lawk = fake / "_lawk.py"
    lawk.write_text(lawk.read_text() + "\n# changed\n")
    assert _numba.sources_digest() != digest


def test_controller_with_an_unknown_option_or_override_takes_the_numpy_path():
    r, f, q0 = _arm_case("panda")

    class Custom(VelocityFieldController):
        def desired_acceleration(self, q, k):
            return super().desired_acceleration(q, k)

    c = Custom(r, f, PositionFilter(r.n), 5.0)
    c.reset(q0)
    assert c._compiled is None
    c2 = VelocityFieldController(r, f, PositionFilter(r.n), 5.0)
    c2.some_future_stage = object()  # e.g. a law stage the kernels do not implement yet
    c2.reset(q0)
    assert c2._compiled is None
    c2.some_future_stage = None  # switched off: the compiled path is exact again
    c2.reset(q0)
    assert c2._compiled is not None


def _binding_limit(r, f, q0, frac=0.7, free_joint=True):
    """Per-joint speed limits at ``frac`` of the largest |omega_d(q0)|: the limit binds."""
    free = VelocityFieldController(r, f, PositionFilter(r.n), 5.0, velocity_limit=None)
    lim = np.full(r.n, frac * float(np.abs(free.desired_velocity(q0)).max()))
    if free_joint:
        lim[0] = np.inf  # a joint without a limit (1 / omega_max = 0 in the kernel)
    return lim


def _compare_scaled(fast, ref, q0, rng, **kw):
    """_compare_runs, and the count of steps where the limit scaled omega_d (s < 1)."""
    scaled = []
    orig = ref.step

    def step(q, dt, qd=None):
        out = orig(q, dt, qd)
        scaled.append(out.velocity_scale < 1.0)
        return out

    ref.step = step
    compared = _compare_runs(fast, ref, q0, rng, **kw)
    return compared, sum(scaled)


@pytest.mark.parametrize("name", [*CATALOG_ARMS, "ur5-pose"])
def test_compiled_step_with_the_velocity_limit_binding_equals_numpy(name):
    """The joint velocity limit (issue 12) in the kernels: s(q) < 1 at most samples."""
    arm, _, task = name.partition("-")
    r, f, q0 = _arm_case(arm, task or None)
    fast, ref = _pair(r, f, "filter", velocity_limit=_binding_limit(r, f, q0))
    compared, scaled = _compare_scaled(fast, ref, q0, np.random.default_rng(12))
    assert compared >= 20 and scaled >= 20, (compared, scaled)


@pytest.mark.parametrize(
    "kw",
    [{"nullspace_gain": 2.0}, {"nullspace_gain": 2.0, "joint_limit_gain": 1.0},
     {"joint_limit_gain": 1.5}, {"damping": Damping(10.0, 0.05)},
     {"torque_path": "explicit", "torque_limit": 0.5}],
    ids=["posture", "posture-joint-limits", "joint-limits", "damped", "explicit-saturated"],
)
@pytest.mark.parametrize("est", ["filter", "dirty"])
def test_compiled_step_velocity_limit_with_options_equals_numpy(kw, est):
    r, f, q0 = _arm_case("panda")
    fast, ref = _pair(r, f, est, velocity_limit=_binding_limit(r, f, q0, 0.5), **kw)
    damped = "damping" in kw
    compared, scaled = _compare_scaled(fast, ref, q0, np.random.default_rng(13),
                                       check_sigma=not damped)
    assert compared >= 20 and scaled >= 20, (compared, scaled)


def test_compiled_step_joint_limit_avoidance_equals_numpy():
    """joint_limit_gain without a binding velocity limit (the null-space term alone)."""
    r, f, q0 = _arm_case("xarm7")
    fast, ref = _pair(r, f, "filter", joint_limit_gain=2.0)
    assert fast._z_gain is not None
    assert _compare_runs(fast, ref, q0, np.random.default_rng(14)) >= 20


@pytest.mark.parametrize("name", ["paper_2link", "panda", "xarm7", "ur5-pose"])
def test_default_controller_takes_the_compiled_path(name):
    """Default options (velocity limit from the robot's file on): the compiled step."""
    arm, _, task = name.partition("-")
    r, f, q0 = _arm_case(arm, task or None)
    ctrl = VelocityFieldController(r, f, PositionFilter(r.n), 5.0)
    ctrl.reset(q0)
    assert ctrl._compiled is not None
    assert (ctrl.velocity_limit is not None) == bool(np.isfinite(r.velocity_limit).any())


@pytest.mark.parametrize("est", ["filter", "dirty", "difference"])
def test_wrapping_joints_take_the_python_estimator_update(est):
    """Continuous joints (increments on the circle, issue 13): no kernel, Python update."""
    r, f, q0 = _arm_case("panda")
    fast, ref = _pair(r, f, est)
    mask = np.zeros(r.n, dtype=bool)
    mask[[0, 6]] = True
    for c in (fast, ref):
        c.estimator.set_continuous_joints(mask)
    assert estimator_program(fast.estimator) is None
    assert _compare_runs(fast, ref, q0, np.random.default_rng(15)) >= 20
    assert fast._compiled.estimator_code == 0


def test_compiled_step_reads_any_float_array_of_q_and_keeps_no_reference_to_it():
    """The usual-case step reads the caller's q in place when it is C-contiguous: a strided
    view, a read-only array and a list give the same outputs as a plain copy, and changing the
    caller's array afterwards changes nothing the controller holds (the workspace's q)."""
    r, f, q0 = _arm_case("panda")
    fast, ref = _pair(r, f, "filter")
    fast.reset(q0)
    ref.reset(q0)
    rng = np.random.default_rng(5)
    for k in range(6):
        q = q0 + rng.normal(size=q0.size) * 1e-3
        wide = np.zeros(2 * q.size)
        wide[::2] = q
        ro = q.copy()
        ro.flags.writeable = False
        given = (wide[::2], ro, q.tolist(), q.copy())[k % 4]
        # both compiled (equal by construction: one kernel, the same values in other layouts)
        a, b = fast.step(given, 1e-3), ref.step(q.copy(), 1e-3)
        for name in a._fields:
            x, y = getattr(a, name), getattr(b, name)
            if isinstance(y, np.ndarray):
                np.testing.assert_array_equal(x, y, err_msg=name)
            else:
                assert x == y, name
        if isinstance(given, np.ndarray) and given.flags.writeable:
            held = fast._ws.q_config.copy()
            given[:] = 99.0  # the caller reuses its buffer
            np.testing.assert_array_equal(fast._ws.q_config, held)

"""Declared capabilities (pvfc/capabilities.py): continuous-time estimators and the kernels.

An estimator without a continuous-time form is refused in ``simulation.mode: continuous`` at
validation (exit 2, one line); a plug-in's compiled kernel (``kernel``, :mod:`pvfc.kernels`) is
taken only when the class declares it and no subclass overrides what the kernel stands for: the
entries checked here are the ones the compiled step consults (``field_program``,
``estimator_program``), and the run is compared with the general NumPy path. (The ``floats2``
entries these tests used to check were read by no product code; issue 29 deprecated them.)
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import robot

from pvfc import cli, estimators, fields
from pvfc.capabilities import CONTINUOUS, KERNEL, supports
from pvfc.controller import VelocityFieldController
from pvfc.estimators import BackwardDifference, PositionFilter
from pvfc.exceptions import ConfigError
from pvfc.fields.paper_circle import PaperCircleField


@pytest.mark.parametrize("command", ["validate", "run"])
def test_continuous_mode_refuses_an_estimator_without_continuous_form(command, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [command, "fields/paper_circle.yaml", "--set", "estimator.type=difference",
            "--set", "simulation.mode=continuous", "--set", "simulation.duration=0.01"]
    if command == "run":
        argv += ["--out", str(out), "--quiet"]
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1, err
    assert "estimator.type 'difference'" in err and "simulation.mode" in err
    assert "valid in continuous mode: filter, velocity, dirty_derivative, high_gain" in err
    assert not out.exists()


def test_continuous_capability_is_declared_by_the_estimators_that_implement_it():
    for name, cls in estimators.ESTIMATORS.items():
        est = estimators.make({"type": name}, 2)
        has = supports(cls, CONTINUOUS)
        discrete_only = ("difference", "kalman", "levant", "least_squares", "adaptive_window")
        assert has == (name not in discrete_only), name
        if has:  # the declared form really exists: xi at t = 0 from the initial state
            q, wd = np.array([0.5, 1.2]), np.array([0.3, -0.2])
            s = est.initial_state(q, wd)
            xi = est.xi(s, q, wd, np.zeros(2))
            np.testing.assert_allclose(xi, wd, rtol=0, atol=1e-12)  # vartheta(0) = 0
            assert est.derivative(s, q, wd, xi).shape == s.shape
    # the simulation loop refuses it too (API callers that bypass the runner)
    from pvfc.sim import Plant, SimulationConfig, simulate

    r = robot("paper_2link")
    ctrl = VelocityFieldController(r, fields.make({"type": "paper_circle"}),
                                   BackwardDifference(2), 5.0)
    with pytest.raises(ConfigError, match="continuous-time form"):
        simulate(ctrl, Plant(r), np.array([0.5, 1.2]), None,
                 SimulationConfig(mode="continuous", duration=0.01))


class _ScaledCircle(PaperCircleField):
    """Overrides the field's evaluation without declaring kernel: must take the general path."""

    def _eval(self, y, want_jac):
        v, jac = super()._eval(y, want_jac)
        return 0.5 * v, (None if jac is None else 0.5 * jac)


class _TiltedCircle(PaperCircleField):
    """Overrides the public velocity_and_jacobian (a rotated field), without declaring."""

    def velocity_and_jacobian(self, y):
        v, jac = super().velocity_and_jacobian(y)
        R = np.array([[0.8, -0.6], [0.6, 0.8]])
        return R @ v, R @ jac


class _OffsetUpdate(PositionFilter):
    """Overrides the public update, without declaring."""

    def update(self, q, omega_d, dt, qdot=None):
        return super().update(q, omega_d, dt, qdot) - 0.02


class _LaggingFilter(PositionFilter):
    """Overrides update (adds a constant to xi) without declaring kernel."""

    def _update(self, q, omega_d, dt, qdot):
        return super()._update(q, omega_d, dt, qdot) + 0.01


def _run(field, est, steps=50):
    ctrl = VelocityFieldController(robot("paper_2link"), field, est, 5.0)
    q = np.array([0.5, 1.2])
    outs = [ctrl.reset(q)]
    for k in range(steps):
        q = q + 1e-3 * np.array([np.sin(k), np.cos(k)])
        outs.append(ctrl.step(q, 1e-3))
    return ctrl, outs


def _entries(ctrl):
    """The field's and the estimator's compiled programs (None: the compiled step runs their
    Python methods), as the compiled step (pvfc.kernels.programs) takes them."""
    from pvfc.kernels.programs import estimator_program, field_program

    return field_program(ctrl.field), estimator_program(ctrl.estimator)


def _general(field, est, steps=50):
    ctrl = VelocityFieldController(robot("paper_2link"), field, est, 5.0)
    q = np.array([0.5, 1.2])
    outs = [ctrl.reset(q)]
    ctrl._compiled = None  # the general NumPy path, the reference
    for k in range(steps):
        q = q + 1e-3 * np.array([np.sin(k), np.cos(k)])
        outs.append(ctrl.step(q, 1e-3))
    return outs


CASES = {  # case: (field class, estimator class)
    "field-override": (_ScaledCircle, PositionFilter),
    "field-public-override": (_TiltedCircle, PositionFilter),
    "estimator-override": (PaperCircleField, _LaggingFilter),
    "estimator-public-override": (PaperCircleField, _OffsetUpdate),
}


@pytest.mark.parametrize("case", list(CASES))
def test_an_overriding_subclass_takes_the_general_path(case):
    field, est_cls = CASES[case]
    ctrl, fast = _run(field(), est_cls(2, 1000.0))
    field_entry, est_entry = _entries(ctrl)
    if case.startswith("field-"):
        assert field_entry is None and est_entry is not None
    else:
        assert field_entry is not None and est_entry is None
    ref = _general(field(), est_cls(2, 1000.0))
    for a, b in zip(fast, ref, strict=True):
        # the same formulas in another order (tests/test_fast_paths.py): rounding only
        np.testing.assert_allclose(a.tau, b.tau, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(a.v, b.v, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(a.xi, b.xi, rtol=1e-12, atol=1e-12)
    # and the override really changed the run (the test can fail): half the field, lagged xi
    plain = _general(PaperCircleField(), PositionFilter(2, 1000.0))
    assert not np.allclose(fast[-1].tau, plain[-1].tau, rtol=1e-6)


def test_the_plain_classes_keep_their_kernels():
    """The paper field and both estimators declare ``kernel``, and the compiled step takes it."""
    for est in (PositionFilter(2, 1000.0), BackwardDifference(2)):
        assert supports(est, KERNEL) and supports(PaperCircleField, KERNEL)
        ctrl, _ = _run(PaperCircleField(), est, steps=1)
        f_entry, e_entry = _entries(ctrl)
        assert f_entry is not None and e_entry is not None

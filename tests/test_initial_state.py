"""The estimators' initial state with a moving start (robot.qdot0 != 0).

One position sample carries no velocity, so every position-only estimator starts from a zero
velocity estimate, vartheta(0) = 0, i.e. xi(0) = omega_d(q0); only the ideal ``velocity``
reference reads the plant's true qdot(0), xi(0) = omega_d(q0) - qdot(0) (docs/CONTRACTS.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from pvfc.config import load_scenario
from pvfc.runner import build, simulate_setup
from pvfc.tuning import initial_condition

QDOT0 = [0.8, -0.5]


@pytest.mark.parametrize("mode, estimator", [
    ("sampled", "filter"), ("sampled", "difference"), ("sampled", "dirty_derivative"),
    ("sampled", "velocity"), ("continuous", "filter"), ("continuous", "dirty_derivative"),
    ("continuous", "velocity"),
])
def test_position_only_estimators_start_from_zero_velocity(mode, estimator):
    scn = load_scenario(None, [f"simulation.mode={mode}", f"estimator.type={estimator}",
                               f"robot.qdot0={QDOT0}", "simulation.duration=0.002",
                               "output.plots=false", "output.animation=false"])
    setup = build(scn)
    res = simulate_setup(setup)
    assert res.t[0] == 0.0
    np.testing.assert_array_equal(res.qd[0], QDOT0)  # the plant does start moving
    wd0 = setup.controller.desired_velocity(setup.q0)
    # vartheta(0) = 0 for the position-only estimators, the true qdot(0) for the reference
    want = wd0 - np.asarray(QDOT0) if estimator == "velocity" else wd0
    # omega_d(q0) is recomputed here by the same code: equal to rounding
    np.testing.assert_allclose(res.xi[0], want, rtol=1e-12, atol=1e-12)


def test_tune_reports_xi0_with_the_zero_start_estimate():
    setup = build(load_scenario(None, [f"robot.qdot0={QDOT0}", "simulation.duration=0.01"]))
    c36 = initial_condition(setup, 1.0)
    wd0 = setup.controller.desired_velocity(setup.q0)
    assert c36["lhs"] == pytest.approx(float(np.linalg.norm(wd0)), rel=1e-12)

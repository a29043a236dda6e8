"""Acceptance of the generality claim: the same controller on many arms and many tasks.

The generality set is every bundled scenario (``fields/*.yaml``) on a robot other than the
paper's arm. Each one, run in the test suite shortened to 2-3 s (sampled at T = 1 ms, as
written in its file), must

* converge: the RMS of the field error ||v(y) - ydot|| over the last half of the run below
  5 % of the field's nominal speed, with a convergence time;
* stay in the region its file claims: sigma_min(J(q)) along the whole visited path at least
  twice ``controller.damping.epsilon`` (so J^+ is the exact, undamped pseudoinverse, with a
  margin), and no joint outside its position limits;
* and, for the redundant Panda, keep its self-motion bounded with the null-space posture
  term, where without it the posture drifts lap after lap.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from pvfc.config import bundled_scenarios, load_scenario, read_yaml
from pvfc.runner import RunOutcome, Setup, build, run

#: what the issue asks the generality set to cover
REQUIRED_ROBOTS = {"panda", "ur5", "xarm7", "z1", "so101", "double_pendulum"}
GENERALITY = [p for p in bundled_scenarios() if read_yaml(p)["robot"].get("name") != "paper_2link"]
IDS = [p.stem for p in GENERALITY]
PANDA_FREE, PANDA_POSTURE = "panda_circle3d", "panda_circle3d_posture"

#: one lap of the Panda's circle, 2 pi r / B = 2 pi 0.06 / 0.15 [s]
LAP = 2.0 * np.pi * 0.06 / 0.15
#: shortened durations [s]: every scenario converges within 0.35 s; the Panda pair runs one
#: lap after its convergence so that the posture drift of a lap shows
DURATION = {PANDA_FREE: 3.5, PANDA_POSTURE: 3.5}
DEFAULT_DURATION = 2.0
#: acceptance threshold of the steady-state field error, as a fraction of the nominal speed
#: (the issue's; the same fraction defines the convergence time)
FIELD_ERROR_FRACTION = 0.05
#: sigma_min along the path must stay above this multiple of the damping threshold epsilon
SIGMA_MARGIN = 2.0


def by_name(stem: str) -> Path:
    """The bundled scenario file ``fields/<stem>.yaml``."""
    return next(p for p in GENERALITY if p.stem == stem)


@functools.cache
def outcome(stem: str) -> tuple[RunOutcome, Setup]:
    """Run a generality scenario once per test process (shortened, no files written)."""
    duration = DURATION.get(stem, DEFAULT_DURATION)
    scn = load_scenario(by_name(stem), [f"simulation.duration={duration}"])
    return run(scn), build(scn)


def sigma_min_along(setup: Setup, q: np.ndarray) -> np.ndarray:
    """Smallest singular value of the task Jacobian at every row of q, shape (N,) [m]."""
    return np.array([np.linalg.svd(setup.robot.jacobian(qi), compute_uv=False)[-1] for qi in q])


def posture_error(setup: Setup, q: np.ndarray, posture: np.ndarray) -> np.ndarray:
    """Null-space part of the posture error, ||(I - J^+ J)(q - posture)|| per row [rad].

    The part of the posture error that the task does not fix: what the self-motion moves.
    """
    out = np.empty(len(q))
    eye = np.eye(setup.robot.n)
    for i, qi in enumerate(q):
        J = setup.robot.jacobian(qi)
        out[i] = np.linalg.norm((eye - np.linalg.pinv(J) @ J) @ (qi - posture))
    return out


def test_the_generality_set_covers_the_required_arms_and_tasks():
    robots = {read_yaml(p)["robot"]["name"] for p in GENERALITY}
    assert REQUIRED_ROBOTS <= robots, f"missing: {sorted(REQUIRED_ROBOTS - robots)}"
    ur5 = read_yaml(by_name("ur5_pose"))
    assert ur5["robot"]["task"] == "pose" and ur5["field"]["type"] == "pose"
    # the Panda pair differs only in the posture term (and its name and comments)
    free, post = read_yaml(by_name(PANDA_FREE)), read_yaml(by_name(PANDA_POSTURE))
    assert "nullspace_gain" not in free["controller"]
    assert post["controller"]["nullspace_gain"] > 0
    post["controller"].pop("nullspace_gain")
    post["controller"].pop("posture", None)
    for key in ("robot", "field", "controller", "estimator", "simulation"):
        assert free.get(key) == post.get(key), key


@pytest.mark.parametrize("path", GENERALITY, ids=IDS)
def test_written_as_a_realistic_controller_with_a_stated_start_near_the_curve(path: Path):
    data = read_yaml(path)
    scn = load_scenario(path)
    sim = scn.simulation
    assert (sim.mode, sim.control_period) == ("sampled", 0.001)
    assert 2.0 <= sim.duration <= 10.0, "durations of a few seconds"
    assert data["robot"].get("q0") is not None, "state the initial configuration"
    setup = build(scn)
    # the start is near the task: within 0.12 m of the curve (the big arms start 1-6 cm off)
    y0 = setup.robot.h(setup.q0)
    assert setup.field.distance(y0) < 0.12


@pytest.mark.parametrize("path", GENERALITY, ids=IDS)
def test_converges(path: Path):
    out, setup = outcome(path.stem)
    m = out.result.metrics
    nominal = out.summary["field"]["nominal_speed"]
    assert nominal == pytest.approx(setup.field.nominal_speed)
    assert not m.diverged, out.result.message
    assert m.field_error_rms < FIELD_ERROR_FRACTION * nominal, (
        f"steady-state field error {m.field_error_rms:.3g} m/s >= 5 % of {nominal} m/s"
    )
    assert m.convergence_time is not None
    # the run started away from the flow: the error fell by more than an order of magnitude
    assert m.field_error_rms < 0.1 * m.field_error_initial
    assert len(m.joint_drift) == setup.robot.n and np.all(np.isfinite(m.joint_drift))


@pytest.mark.parametrize("path", GENERALITY, ids=IDS)
def test_stays_in_the_singularity_free_region_and_within_joint_limits(path: Path):
    out, setup = outcome(path.stem)
    eps = setup.scenario.controller.damping.epsilon
    sigma = sigma_min_along(setup, out.result.q)
    assert sigma.min() >= SIGMA_MARGIN * eps, (
        f"sigma_min(J) fell to {sigma.min():.4g} along the path (epsilon = {eps}): move the "
        "field's region away from singular configurations"
    )
    assert out.result.metrics.joint_limits_violated == []
    lo, hi = setup.robot.position_lower, setup.robot.position_upper
    assert np.all(out.result.q >= lo) and np.all(out.result.q <= hi)


def test_panda_posture_term_bounds_the_self_motion():
    """Without the posture term the Panda's posture drifts every lap; with it, it stays put.

    The path is periodic (a circle of radius 0.06 m at 0.15 m/s: one lap in 2 pi r / B =
    2.513 s, exactly, once on the curve), so after convergence the task alone would bring the
    arm back to the same configuration every lap: whatever changes from one lap to the next is
    self-motion. Measured from t = 0.9 s (converged, posture transient of rate k_N = 5 1/s
    over) to one lap later.
    """
    free, setup_f = outcome(PANDA_FREE)
    post, setup_p = outcome(PANDA_POSTURE)
    posture = setup_p.controller.posture
    np.testing.assert_allclose(posture, setup_f.robot.q_ref)  # the posture is q_ref = q0
    spec = setup_f.scenario.field
    assert LAP == pytest.approx(2.0 * np.pi * spec["radius"] / spec["speed"])

    def lap_drift(out: RunOutcome) -> float:
        t, q = out.result.t, out.result.q
        i0, i1 = np.searchsorted(t, [0.9, 0.9 + LAP])
        assert i1 < len(t)
        return float(np.linalg.norm(q[i1] - q[i0]))

    d_free, d_post = lap_drift(free), lap_drift(post)
    # measured: ~0.037 rad per lap free, ~0.002 rad with the posture term (the thresholds
    # leave a factor ~2 either way)
    assert d_free > 0.02
    assert d_post < 0.008
    assert d_post < 0.25 * d_free
    # with the posture term the null-space part of the posture error stays bounded (measured
    # at most 0.012 rad); without it, it grows (0.02 at 0.5 s, 0.03 at 3.5 s, 0.1 at 8 s)
    e_post = posture_error(setup_p, post.result.q[::10], posture)
    assert e_post.max() < 0.02
    e_free = posture_error(setup_f, free.result.q[-1:], posture)
    assert e_free[0] > e_post.max()
    # the reported joint drift max |q - q0| of the joints the circle moves least (1 and 5: the
    # base and the forearm roll) is smaller with the posture term
    j_free, j_post = free.result.metrics.joint_drift, post.result.metrics.joint_drift
    assert j_post[0] < j_free[0] and j_post[4] < j_free[4]
    # and the task does not pay for it
    assert post.result.metrics.field_error_rms < FIELD_ERROR_FRACTION * 0.15

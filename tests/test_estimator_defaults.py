"""Issue 26, item 7: every estimator's defaults derived from T and the sensor by one documented
rule (pvfc.estimators.defaults), wired into the runner and recorded as chosen."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pvfc import auto, estimators
from pvfc.config import load_scenario
from pvfc.estimators import defaults as D
from pvfc.runner import build

QUIET = ["output.plots=false", "output.animation=false", "simulation.mode=sampled"]
DELTA_4096 = 2 * math.pi / 4096


def test_bandwidth_closed_forms():
    assert D.bandwidth(1e-3) == pytest.approx(300.0)  # ideal: 0.3 / T
    assert D.bandwidth(1e-3, DELTA_4096) == pytest.approx(0.25 * 4096 / (2 * math.pi))
    # the noise is not in the rule (module docstring: the study's evidence)
    assert D.bandwidth(1e-3, DELTA_4096, DELTA_4096) == D.bandwidth(1e-3, DELTA_4096)
    assert D.bandwidth(1e-4, 2 * math.pi / 2**18) == pytest.approx(3000.0)  # T-limited
    # per-joint arrays: the coarsest joint counts
    assert D.effective_resolution(np.array([1e-3, 2e-3]), np.array([0.0, 1e-4])) == 2e-3


@pytest.mark.parametrize("T, counts, noise", [(1e-3, 4096, 0), (5e-4, 16384, 1),
                                              (2e-3, 2048, 2), (1.25e-4, 2**18, 0)])
def test_each_estimator_follows_the_rule(T, counts, noise):
    delta = 2 * math.pi / counts
    sigma = noise * delta
    w = min(0.3 / T, 0.25 / delta)
    de = delta
    got = {k: D.derived_params(k, T, delta, sigma) for k in estimators.ESTIMATORS}
    assert got["filter"] == got["dirty_derivative"] == {"A": pytest.approx(w)}
    assert got["high_gain"] == got["levant"] == {}  # their tuned class defaults
    assert got["least_squares"] == {"window": pytest.approx(max(2 / w, 4 * T))}
    assert got["adaptive_window"] == {"max_window": pytest.approx(min(max(1 / w, 2 * T),
                                                                      32 * T))}
    # the white-jerk Kalman filter's bandwidth (q / (var T))^(1/6) is 2.5 omega
    q = got["kalman"]["jerk_psd"]
    assert (q / (de**2 / 12 * T)) ** (1 / 6) == pytest.approx(D.KALMAN_FACTOR * w, rel=1e-12)
    assert got["difference"] == got["velocity"] == {}
    # every derived value is a valid parameter of its estimator
    for kind, params in got.items():
        estimators.check_params(kind, params)


def test_an_ideal_sensor_keeps_the_class_defaults_where_the_rule_needs_noise():
    assert D.derived_params("kalman", 1e-3) == {}
    assert D.derived_params("filter", 1e-3) == {"A": pytest.approx(300.0)}


def test_auto_A_is_the_rule_s_bandwidth():
    """The automatic A (the filter's default in a scenario) is the same bandwidth."""
    from pvfc.robot import load_robot

    r = load_robot("paper_2link")
    q0 = np.array([0.5, 1.2])
    for T, counts in ((5e-4, 2**14), (1e-3, 2**11), (2e-3, None)):
        delta = None if counts is None else 2 * math.pi / counts
        _, A = auto.auto_gains(r, q0, "sampled", T, counts)
        assert A == pytest.approx(D.bandwidth(T, delta))
    _, A = auto.auto_gains(r, q0, "sampled", 5e-4, 2**14)
    assert A == pytest.approx(600.0)


def test_the_runner_derives_missing_parameters_and_keeps_given_ones():
    T, counts = 4e-4, 8192
    delta = 2 * math.pi / counts
    sets = [*QUIET, f"simulation.control_period={T}", f"sensor.encoder_counts={counts}",
            f"sensor.noise_std={delta}", "simulation.duration=0.4"]
    s = build(load_scenario(None, [*sets, "estimator.type=kalman"]))
    want = D.derived_params("kalman", T, delta, delta)["jerk_psd"]
    assert np.allclose(s.controller.estimator.jerk_psd, want)
    assert s.chosen["estimator"] == {"value": {"jerk_psd": pytest.approx(want)},
                                     "source": "auto"}
    s = build(load_scenario(None, [*sets, "estimator.type=kalman",
                                   "estimator.params={jerk_psd: 1000.0}"]))
    assert np.allclose(s.controller.estimator.jerk_psd, 1000.0)
    assert "estimator" not in s.chosen
    s = build(load_scenario(None, [*sets, "estimator.type=least_squares",
                                   "estimator.params={order: 1}"]))
    assert s.controller.estimator.window == pytest.approx(
        D.derived_params("least_squares", T, delta)["window"])
    assert s.controller.estimator.order == 1
    # the filter's A: controller.A when given, else the automatic one (the same rule)
    s = build(load_scenario(None, [*sets, "estimator.type=filter", "controller.A=null"]))
    assert np.allclose(s.controller.estimator.A, D.bandwidth(T, delta))


def test_pvfc_estimators_prints_the_rule(capsys):
    from pvfc.cli import main

    assert main(["estimators"]) == 0
    out = capsys.readouterr().out
    assert "bandwidth omega = min(0.3 / T, 0.25 rad/s / Delta)" in out


def _study():
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks/results/estimator_defaults.json"
    return json.loads(path.read_text())


def test_the_recommendation_is_the_study_s(capsys):
    # The generated module pvfc.estimators._recommended is the widened study's table
    # (benchmarks/results/estimator_defaults.json, full size): every grid condition, its
    # estimator and contour error; `pvfc estimators` prints it and its JSON carries it.
    import json

    from pvfc.cli import main
    from pvfc.estimators._recommended import DATE, RECOMMENDED

    study = _study()
    assert study["tiny"] is False and DATE == study["date"]
    g = study["grid"]
    n_cells = len(g["T_ms"]) * len(g["counts"]) * len(g["noise_counts"])
    assert len(RECOMMENDED) == n_cells == 90  # 6 periods x 5 encoders x 3 noise levels
    got = {(t, c, nz): (k, ce) for t, c, nz, k, ce in RECOMMENDED}
    for cell in study["recommended"]:
        kind, ce = got[(cell["T_ms"], cell["counts"], cell["noise_counts"])]
        assert kind == cell["recommended"] and kind in estimators.ESTIMATORS
        assert ce == pytest.approx(cell["contour_mm"], abs=5.01e-5)  # rounded to 4 decimals
    assert main(["estimators"]) == 0
    out = capsys.readouterr().out
    assert "Recommended estimator per condition" in out
    for t, c, nz, k, _ in RECOMMENDED:
        assert any(line.split()[:4] == [f"{t:g}", c, str(nz), k] for line in out.splitlines())
    assert main(["estimators", "--json", "--recommended"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["recommended"]) == n_cells and data["study_date"] == DATE


@pytest.mark.parametrize("T, counts, noise, want", [
    (4e-4, 10000, 1, (0.5, "2^14", 1)),  # nearest in log T (0.22 vs 0.47), log counts (0.49
    # vs 0.89); the same noise level
    (1.25e-4, 2**18, 0, (0.125, "2^18", 0)),  # a grid condition is its own
    (2.5e-3, None, 0, (2.0, "2^18", 0)),  # an ideal sensor counts as the finest encoder
])
def test_recommendation_returns_the_nearest_condition(T, counts, noise, want):
    from pvfc.estimators._recommended import RECOMMENDED

    r = estimators.recommendation(T, counts, noise)
    assert (r["T_ms"], r["counts"], r["noise_counts"]) == want
    row = next(x for x in RECOMMENDED if x[:3] == want)
    assert (r["estimator"], r["contour_mm"]) == row[3:]

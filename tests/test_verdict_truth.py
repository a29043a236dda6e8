"""Issue 26: the verdict tells the truth (effort limits, short runs, the encoder's floor, sweeps,
tuning advice). Each test failed before its fix (see the commit messages)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pvfc import verdict
from pvfc.cli import main
from pvfc.config import load_scenario
from pvfc.exceptions import ConfigError
from pvfc.runner import run

NO_FILES = ["--set", "output.plots=false", "--set", "output.animation=false"]
QUIET = ["output.plots=false", "output.animation=false"]
#: the paper's arm with a joint-2 gain above its URDF effort limit (15 N m): the run converges
#: and its joint-2 torque peaks near 18 N m during the approach
HOT = ["simulation.mode=sampled", "controller.Kv=[5, 17]", "simulation.duration=1.0"]


# ---------------------------------------------------------------- 1. effort limits
def test_a_torque_above_the_effort_limit_fails_the_verdict(tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["run", "--out", str(out), *[a for s in HOT for a in ("--set", s)], *NO_FILES])
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert code == 3, cap.err
    assert "torque above the URDF's effort limit: joint2 peak" in err[-1]
    assert "> limit 15 N m" in err[-1] and "% of samples" in err[-1]
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] is True and s["verdict"]["passed"] is False
    (o,) = s["effort_exceeded"]
    assert o["joint"] == "joint2" and o["limit"] == 15.0 and o["peak"] > 15.0
    assert o["peak"] == pytest.approx(s["torque_peak"][1])
    assert 0.0 < o["fraction"] < 0.2
    assert s["effort_limit"] == [150.0, 15.0]
    # the summary table shows it
    assert "over effort limit: joint2" in cap.out
    # the share is the samples' own: count them in the trajectory (every sample logged)
    tau = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1,
                     usecols=_columns(out, "tau[joint2]"))
    assert o["fraction"] == pytest.approx(np.mean(np.abs(tau) > 15.0), abs=2e-3)


def _columns(out, name):
    head = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    return next(i for i, h in enumerate(head) if h == name or h.startswith(name + " "))


def test_a_run_saturated_by_torque_limit_reports_it_and_may_pass():
    scn = load_scenario(None, [*QUIET, *HOT, "controller.torque_limit=effort"])
    s = run(scn).summary
    assert s["effort_exceeded"] == []
    assert s["saturated_fraction"] > 0.0
    assert s["verdict"]["passed"], s["verdict"]
    assert max(s["torque_peak"][1], 0) <= 15.0 * (1 + 1e-9)


def test_torques_png_draws_the_limits(tmp_path):
    from pvfc.viz.plots import plot_torques

    scn = load_scenario(None, [*QUIET, *HOT[:2], "simulation.duration=0.2"])
    res = run(scn).result
    assert np.array_equal(res.effort_limit, [150.0, 15.0])
    import matplotlib

    matplotlib.use("Agg")
    drawn = {}
    from pvfc.viz import plots as P

    real = P._effort_limits

    def spy(ax, result, tau):
        real(ax, result, tau)
        drawn["y"] = sorted({round(float(line.get_ydata()[0]), 6) for line in ax.get_lines()
                             if line.get_linestyle() == "--" and len(line.get_ydata())})
        drawn["text"] = [t.get_text() for t in ax.texts]

    P._effort_limits = spy
    try:
        plot_torques(res, tmp_path / "torques.png")
    finally:
        P._effort_limits = real
    assert (tmp_path / "torques.png").stat().st_size > 0
    assert drawn["y"] == [-15.0, 15.0]  # joint 2's limit is on the torque's scale
    assert any("joint1 150" in t for t in drawn["text"])  # joint 1's is named off scale


def test_effort_excess_rule():
    got = verdict.effort_excess([10.0, 20.0, 5.0], [15.0, 15.0, None], [0.0, 0.3, 0.5],
                                ["a", "b", "c"])
    assert got == [{"joint": "b", "peak": 20.0, "limit": 15.0, "fraction": 0.3}]
    at_limit = verdict.effort_excess([15.0], [15.0], [0.0], ["a"])  # clipped to it: fine
    assert at_limit == []


# ---------------------------------------------------------------- 2. short runs
def test_a_short_run_that_converged_passes():
    """The paper example sampled at 1 kHz with 4096 counts converges in ~0.11 s; with 0.6 s it
    was "not converged" (only windows starting before end - 0.5 s counted). Auto window:
    min(0.5 s, duration / 2)."""
    scn = load_scenario(None, [*QUIET, "simulation.mode=sampled", "sensor.encoder_counts=4096",
                               "simulation.duration=0.6"])
    s = run(scn).summary
    assert s["convergence_window"] == pytest.approx(0.3)
    assert s["converged"] and s["verdict"]["passed"], s["verdict"]
    assert s["convergence_time"] < 0.2


def test_a_duration_too_short_for_an_explicit_window_is_refused(capsys, tmp_path):
    code = main(["validate", "fields/paper_circle.yaml", "--set", "simulation.duration=0.6",
                 "--set", "simulation.convergence_window=0.5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "too short to judge" in err[0] and "the minimum is 1 s" in err[0]
    with pytest.raises(ConfigError, match="minimum is 0.4 s"):
        verdict.window_for(0.3, 0.2)
    assert verdict.window_for(0.4, 0.2) == 0.2
    assert verdict.window_for(3.0, None) == verdict.DEFAULT_WINDOW
    assert verdict.window_for(0.6, None) == pytest.approx(0.3)


def test_windows_come_from_the_time_stamps():
    """Uneven stamps (a real-time run's late samples): the window spans W seconds, not W / dt
    samples of the first spacing. Before: a first gap of 10 ms made the 0.5 s window 50
    samples long, so a 0.1 s burst at the end of a 1 kHz run went unjudged."""
    t = np.concatenate([[0.0], 0.01 + np.arange(2000) * 1e-3])
    e = np.full(t.size, 0.01)
    e[(t > 1.85) & (t < 1.95)] = 0.2  # RMS over any 0.5 s window holding it: ~0.09 > 0.05
    assert verdict.convergence_time(t, e, 0.05, 0.5) is None
    e[:] = 0.01
    assert verdict.convergence_time(t, e, 0.05, 0.5) == 0.0


# ---------------------------------------------------------------- 3. the encoder's floor
def test_encoder_floor_one_joint_closed_form():
    """One joint: P = var K_v / (M T) (the Lyapunov equation's scalar solution)."""
    M, kv, T, var, J = 0.3, 5.0, 1e-3, (2 * math.pi / 4096) ** 2 / 12, 0.4
    got = verdict.encoder_floor(np.array([[M]]), np.array([[J]]), np.array([kv]), T,
                                np.array([var]))
    assert got == pytest.approx(J * math.sqrt(var * kv / (M * T)), rel=1e-12)
    assert verdict.encoder_floor(np.eye(2), np.eye(2), np.ones(2), T, np.zeros(2)) == 0.0


def test_encoder_floor_matches_a_monte_carlo_of_the_linear_loop():
    """The oracle: simulate qdot' = -B qdot + B w (Euler at h << 1/b) with w the white noise of
    differenced readings, and compare the task velocity's RMS. Two coupled joints."""
    rng = np.random.default_rng(3)
    M = np.array([[0.4, 0.1], [0.1, 0.2]])
    kv = np.array([5.0, 3.0])
    J = np.array([[0.3, 0.1], [-0.2, 0.25]])
    T = 1e-3
    var = np.array([2e-7, 5e-7])
    B = np.linalg.solve(M, np.diag(kv))
    x = np.zeros(2)
    n = 120_000
    acc = 0.0
    noise = rng.standard_normal((n, 2)) * np.sqrt(2 * var / T**2)  # (z_k - z_{k-1}) / T
    for k in range(n):
        x = x + T * (B @ (noise[k] - x))
        if k > 2000:
            v = J @ x
            acc += v @ v
    mc = math.sqrt(acc / (n - 2001))
    # MC error: ~2 % (correlation time 1/b ~ 70 samples: ~1700 independent ones); seed fixed
    assert verdict.encoder_floor(M, J, kv, T, var) == pytest.approx(mc, rel=0.06)


def test_the_encoder_floor_sets_the_threshold_and_the_reason_names_both(tmp_path, capsys):
    """circle.yaml at 4096 counts: contour error 0.06 mm, field error 7.4 % of 0.2 m/s, exit 3
    before. The threshold is now max(5 %, 0.5 x the floor): it passes."""
    out = tmp_path / "o"
    code = main(["run", "fields/circle.yaml", "--quiet", "--out", str(out), "--set",
                 "sensor.encoder_counts=4096", "--set", "simulation.duration=2.0", *NO_FILES])
    s = json.loads((out / "summary.json").read_text())
    assert code == 0, capsys.readouterr().err
    # the documented factor 0.5 (docs/verdict.md), a literal: not the constant under test
    assert s["encoder_floor"] > 0.05 * 0.2 / 0.5
    assert s["convergence_threshold"] == pytest.approx(0.5 * s["encoder_floor"], rel=1e-12)
    assert s["field_error_rms"] < s["convergence_threshold"]
    # a reason, when the run does fail, names the field error and the floor
    s2 = dict(s, converged=False, convergence_time=None)
    (reason,) = verdict.verdict(s2)["reasons"]
    assert "the encoder's floor" in reason and f"{s['encoder_floor']:.3g} m/s" in reason
    assert f"{s['field_error_rms']:.3g} m/s" in reason


def test_an_ideal_sensor_has_no_floor():
    s = run(load_scenario("fields/circle.yaml", [*QUIET, "simulation.duration=1.0"])).summary
    assert s["encoder_floor"] == 0.0
    assert s["convergence_threshold"] == pytest.approx(0.05 * 0.2)


# ---------------------------------------------------------------- 6. pvfc tune
def test_tune_shows_auto_gains_and_no_unusable_set_line(capsys):
    code = main(["tune", "--samples", "20", "--set", "simulation.duration=0.3"])
    text = capsys.readouterr().out
    assert code == 0
    assert "Automatic gains (pvfc.auto" in text
    assert "very conservative" in text
    # the paper arm's sufficient gains (k_v ~ 1e7 N m) exceed its 15-150 N m effort limits
    assert "not usable on an arm" in text and "effort limits" in text
    assert "--set controller.Kv=" not in text

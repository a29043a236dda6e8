"""Issue 29: the verdict's constants have one definition each, and the runs obey their values.

The expected values are the documented ones (docs/verdict.md), written here as literals:
threshold 5 % of the field's nominal speed, moving-RMS window min(0.5 s, duration / 2),
contour tolerance 10 % of the field's size. The convergence time of a run is recomputed from
its own samples by brute force over 0.5 s windows. Each run is chosen so that a different value
of a constant changes the outcome: a run whose field error sits between 5 % and 50 % of the
nominal speed (a joint velocity limit holds the arm below the field's speed), a run that
converges at 0.6 s of 1.5 s (so a window longer than 0.5 s moves its convergence time).
"""

from __future__ import annotations

import ast
import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pvfc import verdict
from pvfc.cli import main
from pvfc.config import load_scenario
from pvfc.runner import run

PVFC = Path(__file__).resolve().parents[1] / "pvfc"
NOMINAL = 0.65  # the paper circle's v0 [m/s] (fields/paper_circle.yaml)
RADIUS = 0.085  # its radius [m]
NAMES = ("CONVERGENCE_FRACTION", "DEFAULT_WINDOW", "CONTOUR_TOLERANCE_FRACTION", "FLOOR_FACTOR",
         "CONTOUR_TOLERANCE_MIN")


def paper_run(*sets: str):
    return run(load_scenario(None, ["simulation.mode=sampled", "simulation.duration=1.5",
                                    *sets]))


def brute_force_convergence_time(t: np.ndarray, e: np.ndarray, threshold: float, window: float
                                 ) -> float | None:
    """The first sample below the threshold from which every full window of ``window`` seconds
    (window / dt samples, ending inside the run) has its RMS below it (docs/verdict.md)."""
    dt = float(t[1] - t[0])
    w = int(round(window / dt))
    rms = np.sqrt(np.mean(np.lib.stride_tricks.sliding_window_view(e * e, w), axis=1))
    for i in range(rms.size):
        if e[i] < threshold and np.all(rms[i:] < threshold):
            return float(t[i])
    return None


def test_each_verdict_constant_is_assigned_in_pvfc_verdict_only():
    """No module but pvfc/verdict.py assigns these names (a copy would not follow a change)."""
    found = []
    for path in PVFC.rglob("*.py"):
        if path.name == "verdict.py" and path.parent == PVFC:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = node.targets if isinstance(node, ast.Assign) else \
                [node.target] if isinstance(node, ast.AnnAssign) else []
            found += [f"{path.relative_to(PVFC)}:{node.lineno} {t.id}" for t in targets
                      if isinstance(t, ast.Name) and t.id in NAMES]
    assert not found


def test_a_run_whose_field_error_sits_between_5_and_50_percent_of_the_speed_fails():
    """Velocity limit 2.5 rad/s per joint: the arm follows the circle (final contour distance
    well under 10 % of the radius) but slower than the field asks, a field error of 15 % of the
    nominal speed over the last half: above the 5 % threshold, below 50 %."""
    r = paper_run("controller.velocity_limit=[2.5, 2.5]")
    res, s = r.result, r.summary
    half = res.t >= 0.5 * res.t[-1]
    ratio = float(np.sqrt(np.mean(res.field_error[half] ** 2))) / NOMINAL
    assert 0.1 < ratio < 0.3  # between the threshold 0.05 and 10 x it, with room
    assert s["convergence_threshold"] == pytest.approx(0.05 * NOMINAL, rel=1e-12)
    assert s["contour_error_final"] < 0.1 * 0.1 * RADIUS  # on the curve: not why it fails
    assert s["converged"] is False and s["convergence_time"] is None
    assert s["verdict"]["passed"] is False


def test_convergence_time_and_window_are_the_documented_ones():
    """Velocity limit 3.5 rad/s: converges at ~0.6 s of a 1.5 s run. The run's window is 0.5 s
    (min(0.5, 1.5 / 2)); its convergence time equals the brute-force one over 0.5 s windows at
    the threshold 0.05 x 0.65 m/s, and differs from the one over 0.75 s windows (what a longer
    default window would give), so the window's value decides this run's figure."""
    r = paper_run("controller.velocity_limit=[3.5, 3.5]")
    res, s = r.result, r.summary
    assert s["convergence_window"] == 0.5
    thr = 0.05 * NOMINAL
    want = brute_force_convergence_time(res.t, res.field_error, thr, 0.5)
    assert want is not None and 0.5 < want < 0.75
    assert s["convergence_time"] == pytest.approx(want, abs=1e-9)
    longer = brute_force_convergence_time(res.t, res.field_error, thr, 0.75)
    assert longer is None or abs(longer - want) > 0.01
    assert s["converged"] is True


def test_contour_tolerance_is_ten_percent_of_the_size_and_decides_converged():
    """The run records 0.1 x the radius; a final distance between 10 % and 100 % of the size
    (a spurious equilibrium off the curve) is not convergence."""
    r = paper_run()
    assert r.summary["contour_tolerance"] == pytest.approx(0.1 * RADIUS, rel=1e-12)

    class Field:
        size = RADIUS

    tol = verdict.contour_tolerance(Field())
    assert tol == pytest.approx(0.1 * RADIUS, rel=1e-12)
    for frac in (0.2, 0.5, 0.9):
        assert not verdict.is_converged(False, 0.2, 2.0, frac * RADIUS, tol)
    assert verdict.is_converged(False, 0.2, 2.0, 0.05 * RADIUS, tol)


def test_a_run_that_does_not_converge_exits_3_says_by_how_much_and_writes_its_outputs(
        tmp_path, capsys):
    """The CLI on the 15 % run above: exit 3, one line whose percentage is the field error RMS
    over the last half recomputed here from trajectory.csv (||v - ydot|| per row)."""
    out = tmp_path / "o"
    code = main(["run", "--out", str(out), "--quiet", "--set", "simulation.mode=sampled",
                 "--set", "simulation.duration=1.5", "--set",
                 "controller.velocity_limit=[2.5, 2.5]", "--set", "output.plots=false",
                 "--set", "output.animation=false"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3
    assert len(err) == 1 and err[0].startswith("pvfc: verdict failed: not converged")
    pct = float(re.search(r"= ([0-9.]+) % of 0.65 m/s", err[0]).group(1))
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t [s]"]) for r in rows])
    e = np.array([math.hypot(float(r["v[x] [m/s]"]) - float(r["ydot[x] [m/s]"]),
                             float(r["v[z] [m/s]"]) - float(r["ydot[z] [m/s]"])) for r in rows])
    want = 100 * math.sqrt(float(np.mean(e[t >= 0.5 * t[-1]] ** 2))) / NOMINAL
    assert pct == pytest.approx(want, rel=2e-3)  # the message prints 3 digits
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] is False and s["verdict"]["passed"] is False

"""The verdict: robust convergence time, ``converged``, exit 3; bad starts exit 2; what pvfc chose.

Closed forms for the moving RMS and the convergence time; the issue's sampled paper runs; a run
that does not converge exits 3 with its outputs written; a q0 outside the limits, a singular q0
and a model with massless moving links exit 2 with one line; ``summary["chosen"]`` records the
automatic gains, start posture and field centre.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from pvfc import auto, verdict
from pvfc.cli import main
from pvfc.config import load_scenario, parse_scenario
from pvfc.runner import build, run

NO_FILES = ["--set", "output.plots=false", "--set", "output.animation=false"]


def test_moving_rms_equals_the_brute_force_windows():
    rng = np.random.default_rng(0)
    e = rng.normal(size=200)
    for w in (1, 7, 50, 500):
        got = verdict.moving_rms(e, w)
        want = [math.sqrt(np.mean(e[i:i + w] ** 2)) for i in range(e.size)]
        # cumulative sums: the difference of two sums of ~N values ~1 loses ~N eps absolutely
        np.testing.assert_allclose(got**2, np.square(want), rtol=0, atol=1e-12)
    e[10] = np.nan  # undefined field samples count as above any threshold
    assert np.all(np.isinf(verdict.moving_rms(e, 5)[6:11]))


def test_convergence_time_of_a_decay_and_one_outlier_does_not_move_it():
    """e = exp(-t / tau) at 1 kHz, threshold 0.05: the first sample below is t = tau ln 20."""
    t = np.arange(0.0, 3.0, 1e-3)
    tau = 0.05
    e = np.exp(-t / tau)
    first_below = t[np.argmax(e < 0.05)]
    assert first_below == pytest.approx(tau * math.log(20), abs=1e-3)
    assert verdict.convergence_time(t, e, 0.05, 0.5) == pytest.approx(first_below)
    spiked = e.copy()
    spiked[1500] = 0.5  # one sample at 10 x the threshold: adds 0.5^2 / 500 to a window's MS
    assert verdict.convergence_time(t, spiked, 0.05, 0.5) == pytest.approx(first_below)
    # the pointwise "for good" clock would restart after the outlier
    assert t[np.nonzero(spiked >= 0.05)[0][-1] + 1] > 1.5
    # a sustained excursion is not an outlier: it moves the time
    burst = e.copy()
    burst[1500:1700] = 0.1
    assert verdict.convergence_time(t, burst, 0.05, 0.5) >= 1.7
    assert verdict.convergence_time(t, np.full(t.size, 0.1), 0.05, 0.5) is None


def test_converged_needs_the_curve_at_the_end_and_half_the_duration():
    assert verdict.is_converged(False, 0.2, 2.0, 1e-4, 1e-3)
    assert not verdict.is_converged(False, 0.2, 2.0, 5e-3, 1e-3)  # a spurious equilibrium
    assert not verdict.is_converged(False, 1.2, 2.0, 1e-4, 1e-3)
    assert not verdict.is_converged(True, 0.2, 2.0, 1e-4, 1e-3)
    assert not verdict.is_converged(False, None, 2.0, 1e-4, 1e-3)


@pytest.mark.parametrize("sets", [
    ["simulation.control_period=0.0005", "sensor.encoder_counts=8192"],
    ["simulation.control_period=0.001", "sensor.encoder_counts=4096"],
], ids=["T0.5ms-8192", "T1ms-4096"])
def test_sampled_paper_runs_converge_within_0_3_s(sets):
    scn = load_scenario(None, ["simulation.mode=sampled", *sets])
    m = run(scn).result.metrics
    assert m.converged
    assert m.convergence_time < 0.3  # measured 0.114 s and 0.112 s


# the run that does not converge (exit 3, by how much): tests/test_verdict_constants.py, a run
# whose field error sits between 5 % and 50 % of the nominal speed (issue 29: the 0.4 s run here
# could not tell a 5 % threshold from a 50 % one)


@pytest.mark.parametrize("q0, match", [
    ([4.0, 1.0], "outside its limits"),
    ([0.5, 0.0], "singular for the task"),
])
def test_a_bad_start_exits_2_with_one_line(q0, match, capsys, tmp_path):
    code = main(["validate", "fields/paper_circle.yaml", "--set", f"robot.q0={q0}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and match in err[0]
    assert "omit robot.q0" in err[0]


MASSLESS = """<robot name="massless">
  <link name="base"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0"
    iyz="0"/></inertial></link>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.1 0 0"/><inertia ixx="0.01"
    iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"/>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="t" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.2 0 0"/>
  </joint>
</robot>
"""


def test_a_model_with_a_massless_moving_link_exits_2(tmp_path, capsys):
    urdf = tmp_path / "massless.urdf"
    urdf.write_text(MASSLESS)
    scn = tmp_path / "s.yaml"
    scn.write_text(f"robot: {{urdf: {urdf}, ee_frame: tip, task: xz}}\n"
                   "field: {type: circle, center: auto, radius: 0.03}\n")
    code = main(["run", str(scn), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "no controllable model" in err[0] and "j2" in err[0] and "mass" in err[0]
    assert not (tmp_path / "o").exists()


def test_chosen_records_the_automatic_gains_posture_and_centre():
    scn = parse_scenario({"robot": {"name": "panda"},
                          "field": {"type": "circle3d", "center": "auto", "radius": 0.05},
                          "sensor": {"encoder_counts": 4096},
                          "simulation": {"mode": "sampled", "control_period": 0.002}})
    s = build(scn)
    c = s.chosen
    assert {k: c[k]["source"] for k in c} == {"q0": "auto", "field_center": "auto",
                                               "Kv": "auto", "A": "auto"}
    # the documented rule with its documented constants as literals (not auto's): kappa 25 1/s,
    # inertia floor 0.01, K_v T / M <= 0.5; at T = 2 ms the Panda's sampled loop is far from
    # its bound (mu <= 4/3, from the eigenvalues of T M^-1 K_v here), so nothing lowers them
    M = np.diag(s.robot.mass(s.q0))
    kv = np.minimum(25.0 * np.maximum(M, 0.01 * M.max()), 0.5 * M / 0.002)
    mu = np.linalg.eigvals(0.002 * np.linalg.solve(s.robot.mass(s.q0), np.diag(kv))).real
    assert mu.max() < 0.5
    np.testing.assert_allclose(c["Kv"]["value"], kv, rtol=1e-9)
    np.testing.assert_allclose(s.controller.Kv, kv, rtol=1e-9)
    # A = 0.3 / T = 150 1/s, capped by the encoder at 0.25 x 4096 / (2 pi) = 163: 150
    assert c["A"]["value"] == [pytest.approx(150.0)]
    assert auto.auto_gains(s.robot, s.q0, "sampled", 1e-3, 4096)[1] == pytest.approx(
        0.25 * 4096 / (2 * math.pi))
    assert auto.auto_gains(s.robot, s.q0, "continuous", 1e-3, None)[1] == 300.0
    # the start posture: q_ref (inside the limits, well conditioned) for the Panda
    np.testing.assert_allclose(s.q0, s.robot.q_ref)
    # the centre: 1.5 radii from the start tcp, in its horizontal plane, towards the base
    p0 = s.robot.ee_position(s.q0)
    ctr = np.asarray(c["field_center"]["value"])
    assert np.linalg.norm(ctr - p0) == pytest.approx(1.5 * 0.05)
    assert ctr[2] == pytest.approx(p0[2])
    base = auto.base_position(s.robot)
    d = (base - p0)[:2] / np.linalg.norm((base - p0)[:2])
    np.testing.assert_allclose((ctr - p0)[:2] / 0.075, d, atol=1e-9)
    assert s.field.distance(p0) == pytest.approx(0.5 * 0.05)


def test_auto_start_posture_avoids_a_singular_reference_posture():
    from pvfc.robot import load_robot

    r = load_robot("paper_2link", q_ref=[0.3, 0.0])  # the elbow stretched out: singular
    assert auto.sigma_min(r, r.q_ref) < 1e-9
    q = auto.start_posture(r, 0.02)
    assert auto.sigma_min(r, q) >= 0.04
    np.testing.assert_array_equal(q, auto.start_posture(r, 0.02))  # deterministic
    lo, hi = r.position_lower, r.position_upper
    assert np.all(q > lo + 0.1 * (hi - lo)) and np.all(q < hi - 0.1 * (hi - lo))


def test_center_auto_refuses_a_curve_too_big_for_the_arm(capsys):
    code = main(["validate", "fields/paper_circle.yaml", "--set", "field.type=circle",
                 "--set", "field.center=auto", "--set", "field.radius=0.5",
                 "--set", "field={type: circle, center: auto, radius: 0.5}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "center: auto" in err[0]


@pytest.mark.parametrize("missing", [("converged",),
                                     ("converged", "velocity_error_rms", "velocity_lag")])
def test_a_sweep_folder_without_the_converged_column_resumes(tmp_path, missing):
    from pvfc.sweep import FIXED_COLUMNS, TAIL_COLUMNS, cell_id, read_results, run_sweep

    # a folder of the first version has none of the later columns (converged: issue 12;
    # velocity_error_rms and velocity_lag: issue 13)
    old = [*FIXED_COLUMNS, *(c for c in TAIL_COLUMNS if c not in missing)]
    with open(tmp_path / "results.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(old)
        row = {c: "" for c in old}
        row.update(cell_id=cell_id({}, None), status="ok", overrides="{}",
                   started_at="2026-01-01T00:00:00", contour_error_rms="0.001",
                   diverged="false")
        w.writerow([row[c] for c in old])
    quick = ["simulation.mode=sampled", "simulation.duration=0.2"]
    report = run_sweep(None, {}, base_overrides=quick, out_dir=tmp_path)
    assert report.counts["skipped"] == 1 and report.counts["ran"] == 0
    (got,) = read_results(tmp_path)
    assert got.get("converged") is None and got["contour_error_rms"] == 0.001


def test_center_auto_places_the_position_part_of_a_pose_field():
    scn = parse_scenario({
        "robot": {"name": "ur5", "task": "pose", "q0": [0.0, -1.2, 1.5, -1.9, -1.5707963, 0.0]},
        "field": {"type": "pose", "k_R": 2.0, "rpy": [3.141592653589793, 0.0, -1.5707963],
                  "position": {"type": "ellipse3d", "center": "auto", "normal": [0, 0, 1],
                               "semi_axes": [0.06, 0.04]}},
    })
    s = build(scn)
    c = np.asarray(s.chosen["field_center"]["value"])
    p0 = s.robot.ee_position(s.q0)
    assert s.chosen["field_center"]["source"] == "auto"
    assert np.linalg.norm(c - p0) == pytest.approx(1.5 * 0.06)
    np.testing.assert_allclose(s.field.params["position"]["center"], c)


def test_convergence_time_uses_every_control_sample_not_the_decimated_log():
    base = ["simulation.mode=sampled", "simulation.duration=1.2", "sensor.encoder_counts=4096"]
    full = run(load_scenario(None, base)).result.metrics
    sparse = run(load_scenario(None, [*base, "output.log_every=25"])).result
    assert sparse.t.size < 60  # the log keeps 1 sample in 25
    assert sparse.metrics.convergence_time == pytest.approx(full.convergence_time, abs=1e-12)


def test_a_sweep_cell_records_converged():
    from pvfc.sweep import TAIL_COLUMNS, plan_cells, run_cell

    assert "converged" in TAIL_COLUMNS
    quick = ["simulation.mode=sampled", "output.plots=false", "output.animation=false"]
    short, long_ = (
        run_cell(plan_cells(None, {}, base_overrides=[*quick, f"simulation.duration={d}"])[0])
        for d in (0.3, 1.2)
    )
    assert short["status"] == long_["status"] == "ok"
    assert short["converged"] is False and long_["converged"] is True

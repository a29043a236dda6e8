"""What a run leaves behind: every file, the summary.json contract, atomic writing."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from pvfc.cli import main
from pvfc.config import load_scenario

SUMMARY_KEYS = {  # DESIGN.md's contract, plus context
    "field_error_rms", "contour_error_rms", "field_error_max", "convergence_time",
    "torque_peak", "wall_time", "real_time_factor", "diverged", "message", "robot", "field",
    "simulation", "versions", "scenario", "files", "q0", "joint_limits_violated", "joint_drift",
    "torque_chatter", "outputs", "schema_version",
}
FILES = {"summary.json", "trajectory.csv", "field_path.png", "field_error.png", "torques.png",
         "estimator.png", "animation.html"}


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    code = main(["run", "--out", str(out), "--quiet", "--set", "simulation.duration=0.6"])
    # 0.6 s is judged over its last half (issue 26: auto window min(0.5 s, duration / 2)):
    # the paper example converges well inside it, exit 0, every output written
    assert code == 0
    return out


def test_paper_run_writes_every_file(paper_run):
    names = {p.name for p in paper_run.iterdir()}
    assert names == FILES  # and nothing else (no staging folder, no temp files)
    for name in FILES:
        assert (paper_run / name).stat().st_size > 1000


def test_summary_json_contract(paper_run):
    s = json.loads((paper_run / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(s)
    assert s["robot"]["name"] == "paper_2link" and s["robot"]["dof"] == 2
    assert len(s["torque_peak"]) == 2 and s["diverged"] is False
    assert s["scenario"]["controller"]["Kv"] == 5.0 and s["scenario"]["field"]["type"] == \
        "paper_circle"
    assert s["simulation"]["mode"] == "continuous" and s["simulation"]["duration"] == 0.6
    assert set(s["files"]) == FILES
    for key in ("field_error_rms", "contour_error_rms", "wall_time", "real_time_factor"):
        assert np.isfinite(s[key]) and s[key] >= 0


def test_trajectory_csv_columns_and_rows(paper_run):
    with open(paper_run / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    # schema 3: every header cell is NAME [UNIT]; task columns named by their axes
    for col in ("t [s]", "q[joint1] [rad]", "q[joint2] [rad]", "xi[joint1] [rad/s]",
                "tau[joint2] [N m]", "v[x] [m/s]", "ydot[z] [m/s]", "y[x] [m]", "y[z] [m]",
                "distance [m]", "p_world[x] [m]"):
        assert col in header
    assert all(cell.endswith("]") and " [" in cell for cell in header)
    names = [cell.rsplit(" [", 1)[0] for cell in header]
    summary = json.loads((paper_run / "summary.json").read_text())
    assert summary["schema_version"] >= 3
    assert summary["trajectory_columns"] == {
        n: cell.rsplit(" [", 1)[1][:-1] for n, cell in zip(names, header, strict=True)}
    data = np.array(rows[1:], dtype=float)
    assert data.shape[1] == len(header)
    t = data[:, names.index("t")]
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.6) and np.all(np.diff(t) > 0)


def test_failed_write_leaves_no_file_that_looks_complete(tmp_path, monkeypatch):
    """An error while writing (here: the animation) leaves neither summary.json nor partial
    outputs, and removes the staging folder; an earlier complete run in the folder is dropped
    only file by file as new ones replace it."""
    import pvfc.viz.animation as anim
    from pvfc.runner import run

    def boom(*args, **kwargs):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(anim, "write_animation", boom)
    scn = load_scenario(None, ["simulation.duration=0.1", "simulation.mode=sampled"])
    out = tmp_path / "o"
    with pytest.raises(OSError, match="disk full"):
        run(scn, out)
    assert list(out.iterdir()) == []


def test_rerun_replaces_stale_outputs_and_keeps_files_pvfc_did_not_write(tmp_path):
    """A re-run deletes the files its previous run listed in summary.json and does not write
    now (the plots), never a file of an output name that pvfc did not write (issue 16, 2)."""
    out = tmp_path / "o"
    base = ["run", "--out", str(out), "--quiet", "--set", "simulation.duration=0.1",
            "--set", "simulation.mode=sampled"]
    # K_v = 0.05 N m cannot follow the field: exit 3, outputs written all the same
    base += ["--set", "controller.Kv=0.05"]
    assert main(base + ["--set", "output.animation=false"]) == 3
    first = json.loads((out / "summary.json").read_text())
    assert "torques.png" in first["outputs"] and "animation.html" not in first["outputs"]
    assert first["schema_version"] >= 3  # 3: units in trajectory.csv (issue 30)
    (out / "animation.html").write_text("the user's own file")
    assert main(base + ["--set", "output.animation=false", "--set", "output.plots=false"]) == 3
    names = {p.name for p in out.iterdir()}
    assert names == {"summary.json", "trajectory.csv", "animation.html"}
    assert (out / "animation.html").read_text() == "the user's own file"
    assert json.loads((out / "summary.json").read_text())["outputs"] == [
        "summary.json", "trajectory.csv"]

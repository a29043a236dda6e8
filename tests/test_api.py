"""The Python API (issue 30): ``pvfc.run``, ``pvfc.load_scenario``, ``pvfc.make_controller``,
``Result.to_dataframe`` / ``plot``, the controller's deprecated default; and the CLI items
(``--version``, help texts, a closed pipe, prismatic units, the plant in the table, A T)."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import pvfc
from pvfc.cli import EXIT_BROKEN_PIPE, build_parser, main, print_summary
from pvfc.exceptions import ConfigError, MissingDependencyError, PvfcError

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
QUICK = {"simulation.mode": "sampled", "simulation.duration": 0.1}


@pytest.fixture(scope="module")
def quick_result():
    return pvfc.run(None, QUICK)


# -- pvfc.run / load_scenario ---------------------------------------------------------------
def test_overrides_reach_the_same_scenario_as_set():
    from pvfc.config import load_scenario

    path = ROOT / "fields" / "circle.yaml"
    sets = ["controller.Kv=7.5", "field.radius=0.05", "simulation.duration=0.4",
            "robot.q0=[0.4, 1.1]", "sensor.encoder_counts=null"]
    by_cli = load_scenario(path, sets)
    by_api = pvfc.load_scenario(path, {"controller.Kv": 7.5, "field.radius": 0.05,
                                       "simulation.duration": 0.4,
                                       "robot.q0": np.array([0.4, 1.1]),
                                       "sensor.encoder_counts": None})
    assert by_api == by_cli
    assert pvfc.load_scenario(str(path), sets) == by_cli  # --set strings work too
    # a mapping, and a Scenario with overrides on top
    again = pvfc.load_scenario(by_cli.model_dump(mode="python"), {"controller.Kv": 2.0})
    assert again.controller.Kv == 2.0 and again.field == by_cli.field
    assert pvfc.load_scenario(by_cli, {"controller.Kv": 2.0}) == again
    assert pvfc.load_scenario().name == "paper_circle"


def test_run_returns_the_result_with_its_summary(quick_result, tmp_path):
    r = quick_result
    assert isinstance(r, pvfc.Result) and r.t.size == 101
    s = r.summary
    assert s["schema_version"] >= 3 and s["plant"] == "pinocchio"
    assert s["contour_error_rms"] == r.metrics.contour_error_rms
    assert s["verdict"]["passed"] is False  # 0.1 s: too short to converge, returned anyway
    out = tmp_path / "o"
    r2 = pvfc.run(None, {**QUICK, "output.plots": False, "output.animation": False}, out=out)
    assert sorted(r2.summary["outputs"]) == ["summary.json", "trajectory.csv"]
    assert json.loads((out / "summary.json").read_text())["outputs"] == r2.summary["outputs"]


def test_import_pvfc_and_help_load_no_pinocchio():
    """The API names are imported on first use: ``import pvfc`` and ``pvfc --help`` load no
    Pinocchio, pydantic, SciPy (the start-up benchmark measures the time)."""
    lazy = ("import sys, pvfc\n"
            "assert 'pvfc.api' not in sys.modules\n"
            "assert {'run', 'load_scenario', 'make_controller', 'Result'} <= set(dir(pvfc))\n"
            "heavy = [m for m in ('pinocchio', 'pydantic', 'scipy') if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "assert callable(pvfc.run) and 'pvfc.api' in sys.modules\n")
    subprocess.run([PY, "-c", lazy], check=True, cwd=ROOT)
    help_run = ("import sys, runpy\nsys.argv = ['pvfc', '--help']\n"
                "try:\n    runpy.run_module('pvfc', run_name='__main__')\n"
                "except SystemExit:\n    pass\n"
                "third = sorted({m.split('.')[0] for m in sys.modules} & {'pinocchio', "
                "'pydantic', 'scipy', 'matplotlib', 'pandas', 'rosbags', 'yaml'})\n"
                "assert not third, third\n")
    subprocess.run([PY, "-c", help_run], check=True, cwd=ROOT, capture_output=True)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        pvfc.nothing  # noqa: B018


def test_to_dataframe_matches_trajectory_csv(quick_result, tmp_path):
    pd = pytest.importorskip("pandas")
    r = quick_result
    df = r.to_dataframe()
    from pvfc.runner import write_timeseries

    (path,) = write_timeseries(r, tmp_path)
    csv = pd.read_csv(path)
    assert [c.rsplit(" [", 1)[0] for c in csv.columns] == list(df.columns)
    assert df.attrs["units"]["q[joint1]"] == "rad" and df.attrs["units"]["t"] == "s"
    assert df.attrs["units"]["tau[joint2]"] == "N m" and df.attrs["units"]["v[x]"] == "m/s"
    assert np.array_equal(df["q[joint2]"].to_numpy(), r.q[:, 1])
    # the CSV keeps 10 significant digits
    assert np.allclose(csv.to_numpy(), df.to_numpy(), rtol=1e-9, atol=1e-12, equal_nan=True)


def test_to_dataframe_without_pandas_is_one_clear_line(quick_result, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(MissingDependencyError) as exc:
        quick_result.to_dataframe()
    assert isinstance(exc.value, PvfcError) and isinstance(exc.value, ImportError)
    assert "pip install 'pvfc[pandas]'" in str(exc.value) and "\n" not in str(exc.value)


def test_plot_returns_a_figure_with_the_runs_curve(quick_result, tmp_path):
    fig = quick_result.plot()
    assert len(fig.axes) == 4
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert "curve" in labels and "end effector" in labels  # the field rebuilt from the run
    fig.savefig(tmp_path / "r.png")
    assert (tmp_path / "r.png").stat().st_size > 10_000


# -- make_controller and the deprecated default ---------------------------------------------
def test_make_controller_takes_the_gains_pvfc_run_chooses():
    from pvfc import fields
    from pvfc.robot import load_robot
    from pvfc.runner import build

    setup = build(pvfc.load_scenario(None, {"simulation.mode": "sampled", "controller.Kv": None,
                                            "controller.A": None,
                                            "simulation.control_period": 5e-4}))
    robot = load_robot("paper_2link")
    field = fields.make({"type": "paper_circle"})
    ctrl = pvfc.make_controller(robot, field, 5e-4, q0=setup.q0)
    assert np.array_equal(ctrl.Kv, setup.controller.Kv)
    assert np.array_equal(ctrl.estimator.A, setup.controller.estimator.A)
    assert setup.chosen["Kv"]["source"] == "auto"
    # the gains are not the old default of 5 N m
    assert not np.allclose(ctrl.Kv, 5.0)
    tau = ctrl.reset(setup.q0).tau
    assert np.all(np.isfinite(tau))
    mine = pvfc.make_controller(robot, field, 5e-4, Kv=3.0, estimator="difference")
    assert np.all(mine.Kv == 3.0) and type(mine.estimator).__name__ == "BackwardDifference"
    for bad, what in ((0.0, "control_period"), (float("nan"), "control_period"),
                      ("1 ms", "control_period")):
        with pytest.raises(ConfigError, match=what):
            pvfc.make_controller(robot, field, bad)
    with pytest.raises(ConfigError, match="q0: needs 2 finite values"):
        pvfc.make_controller(robot, field, 1e-3, q0=[0.1])


def test_a_controller_without_kv_warns_once_for_this_version():
    from pvfc import fields
    from pvfc.controller import PAPER_KV, VelocityFieldController
    from pvfc.estimators import PositionFilter
    from pvfc.robot import load_robot

    r = load_robot("paper_2link")
    f = fields.make({"type": "paper_circle"})
    with pytest.warns(FutureWarning, match="pvfc.make_controller"):
        c = VelocityFieldController(r, f, PositionFilter(2))
    assert np.all(c.Kv == PAPER_KV)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        VelocityFieldController(r, f, PositionFilter(2), 5.0)  # given: no warning


# -- CLI items ------------------------------------------------------------------------------
def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"pvfc {pvfc.__version__}"


def _help(*path: str) -> str:
    parser = build_parser()
    for action in parser._actions:
        if hasattr(action, "choices") and isinstance(action.choices, dict) and path:
            return action.choices[path[0]].format_help()
    return parser.format_help()


def test_validate_help_says_the_scenario_is_required():
    text = " ".join(_help("validate").split())
    assert "scenario YAML (required" in text and "default:" not in text
    run = " ".join(_help("run").split())
    assert "(default: the paper's example" in run  # run's is optional


def test_every_sweep_option_has_a_help_text():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(getattr(a, "choices", None), dict))
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.option_strings and action.dest != "help":
                assert action.help, f"pvfc {name} {action.option_strings[0]} has no help"
    text = " ".join(_help("sweep").split())
    assert "every combination" in text and "same seed, same states" in text
    assert "no progress bar" in text


class _ClosedPipe(io.TextIOBase):
    def write(self, s):
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        raise BrokenPipeError(32, "Broken pipe")


def test_a_closed_pipe_is_not_an_error(monkeypatch, capsys):
    """Before: ``pvfc estimators | head`` printed "pvfc: error: [Errno 32] Broken pipe"."""
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    assert main(["estimators"]) == EXIT_BROKEN_PIPE
    monkeypatch.undo()
    assert capsys.readouterr().err == ""


def test_a_closed_pipe_in_a_real_process_prints_nothing():
    proc = subprocess.Popen([PY, "-m", "pvfc", "estimators"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader leaves before pvfc writes
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Broken pipe" not in err and "Traceback" not in err and err == ""
    assert proc.returncode == EXIT_BROKEN_PIPE


SLIDER = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <joint name="rail" type="prismatic">
    <parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="200" velocity="1.5"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="40" velocity="3"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="l2"/><child link="tool"/><origin xyz="0.3 0 0"/>
  </joint>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="2.0"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.15 0 0"/><mass value="1.0"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="tool"/>
</robot>
"""


def test_prismatic_joints_are_shown_in_m_and_n(tmp_path, capsys):
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(SLIDER)
    assert main(["inspect", str(urdf), "--ee-frame", "tool", "--task", "xz"]) == 0
    text = capsys.readouterr().out
    rail = next(line for line in text.splitlines() if line.strip().startswith("rail"))
    elbow = next(line for line in text.splitlines() if line.strip().startswith("elbow"))
    assert "-0.5 m" in rail and "1.5 m/s" in rail and "200 N" in rail and "rad" not in rail
    assert "-2.5 rad" in elbow and "3 rad/s" in elbow and "40 N m" in elbow
    assert "g(q0): [0 N, " in text and " N m]" in text
    assert "diag M(q0): [3 kg, " in text  # M_11 of the rail: the moving mass, 2 + 1 kg
    assert "Kv = [" in text and " N, " in text
    # a run: the CSV's and the summary's units, the table's torque row
    from pvfc.robot import load_robot

    robot = load_robot(urdf=urdf, ee_frame="tool", task="xz")
    assert robot.joint_units == ("m", "rad")
    scn = {"robot": {"urdf": str(urdf), "ee_frame": "tool", "task": "xz"},
           "field": {"type": "circle", "center": "auto", "radius": 0.05},
           "simulation": {"mode": "sampled", "duration": 0.05}}
    r = pvfc.run(scn)
    units = {c.name: c.unit for c in r.columns()}
    assert units["q[rail]"] == "m" and units["qd[rail]"] == "m/s" and units["tau[rail]"] == "N"
    assert units["q[elbow]"] == "rad" and units["tau[elbow]"] == "N m"
    assert r.summary["joint_units"] == ["m", "rad"]
    print_summary(r.summary, None)
    table = capsys.readouterr().out
    row = next(line for line in table.splitlines() if "torque peak" in line)
    assert "[N m]" not in row and " N, " in row and row.rstrip().endswith("N m]")


def test_the_summary_table_says_which_plant_ran(quick_result, capsys):
    print_summary(quick_result.summary, None)
    out = capsys.readouterr().out
    assert "plant" in out and "pinocchio (Pinocchio ABA, RK4)" in out
    summary = dict(quick_result.summary, plant="mujoco",
                   scenario={**quick_result.summary["scenario"],
                             "plant": {"payload_mass": 0.5, "mismatch": {"mass": 0.1}}})
    print_summary(summary, None)
    out = capsys.readouterr().out
    assert "mujoco (MuJoCo; model mismatch, payload 0.5 kg)" in out


@pytest.mark.parametrize("sets,expected", [
    (["controller.A=300", "simulation.control_period=1", "simulation.duration=3"],
     "controller.A x simulation.control_period = 300 1/s x 1 s = 300: filter filters nothing "
     "past A T = 10"),
    (["controller.A=3000", "estimator.discretization=euler"],
     "= 3: the explicit-Euler filter (estimator.discretization: euler) is stable only for "
     "A T < 2; lower controller.A below 2000 1/s"),
    (["estimator.type=dirty_derivative", "estimator.params={A: 20000}"],
     "estimator.params.A x simulation.control_period = 20000 1/s x 0.001 s = 20: "
     "dirty_derivative filters nothing"),
])
def test_a_gain_beyond_the_filters_range_is_refused_at_validate(capsys, sets, expected):
    args = ["validate", str(ROOT / "fields" / "paper_circle.yaml"), "--set",
            "simulation.mode=sampled"]
    assert main([*args, *(x for s in sets for x in ("--set", s))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0]


def test_gains_inside_the_range_pass(capsys):
    args = ["validate", str(ROOT / "fields" / "paper_circle.yaml")]
    for sets in (["simulation.mode=sampled", "controller.A=1999",
                  "estimator.discretization=euler"],          # A T = 1.999 < 2
                 ["simulation.mode=sampled", "controller.A=10000"],  # implicit: A T = 10
                 ["controller.A=1e6"]):                       # continuous mode: no sampling
        assert main([*args, *(x for s in sets for x in ("--set", s))]) == 0, sets
    capsys.readouterr()

"""The ``pvfc`` command: exit codes, one-line errors, nothing written on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import CATALOG_ARMS

from pvfc import cli
from pvfc.cli import main

QUICK = ["--set", "simulation.duration=0.2", "--set", "simulation.mode=sampled"]
NO_FILES = ["--set", "output.plots=false", "--set", "output.animation=false"]


def run_cli(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def scenario(tmp_path: Path, text: str, name="s.yaml") -> str:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return str(p)


GOOD = """
robot: {name: paper_2link, q0: [0.5, 1.2]}
field: {type: paper_circle}
simulation: {mode: sampled, duration: 0.1}
output: {plots: false, animation: false}
"""

BAD_SCENARIOS = {
    "unknown key": (GOOD + "controler: {Kv: 5}\n",
                    "controler: unknown key; did you mean 'controller'"),
    "unknown nested key": (GOOD.replace("duration: 0.1", "duration: 0.1, periode: 1"),
                           "simulation.periode: unknown key"),
    "wrong type": (GOOD + "controller: {Kv: fast}\n", "controller.Kv"),
    "negative period": (GOOD.replace("duration: 0.1", "duration: 0.1, control_period: -0.001"),
                        "simulation.control_period"),
    "unknown robot": (GOOD.replace("paper_2link", "paper_3link"), "paper_3link"),
    "unknown field type": (GOOD.replace("type: paper_circle", "type: paper_cirle"),
                           "paper_cirle"),
    "missing urdf": (GOOD.replace("name: paper_2link", "urdf: /nonexistent/arm.urdf"),
                     "/nonexistent/arm.urdf"),
    "malformed yaml": ("robot: {name: paper_2link\nfield: [1, 2\n", "malformed YAML"),
    "wrong q0 length": (GOOD.replace("q0: [0.5, 1.2]", "q0: [0.5, 1.2, 3]"), "robot.q0"),
    "bad field parameter": (GOOD.replace("{type: paper_circle}",
                                         "{type: paper_circle, radius: -1}"),
                            "radius"),
    "unknown estimator": (GOOD + "estimator: {type: kalmann}\n", "estimator.type"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_bad_scenarios_print_one_line_exit_2_and_write_nothing(tmp_path, capsys, case):
    text, expected = BAD_SCENARIOS[case]
    path = scenario(tmp_path, text)
    out_dir = tmp_path / "out"
    code, out, err = run_cli(capsys, "run", path, "--out", str(out_dir))
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("pvfc: error:")
    assert expected in err
    assert not out_dir.exists()


def test_bad_set_override_and_missing_file(tmp_path, capsys):
    code, _, err = run_cli(capsys, "run", "--set", "controller.Kvv=3", "--out", str(tmp_path / "o"))
    assert code == 2 and "controller.Kvv: unknown key; did you mean 'Kv'" in err
    code, _, err = run_cli(capsys, "run", "--set", "nonsense", "--out", str(tmp_path / "o"))
    assert code == 2 and "KEY=VALUE" in err
    code, _, err = run_cli(capsys, "run", str(tmp_path / "nope.yaml"))
    assert code == 2 and "scenario file not found" in err
    assert not (tmp_path / "o").exists()


def test_validate_and_listings(tmp_path, capsys):
    code, out, _ = run_cli(capsys, "validate", scenario(tmp_path, GOOD))
    assert code == 0 and "ok" in out and "paper_2link" in out
    code, out, _ = run_cli(capsys, "robots")
    assert code == 0
    for name in CATALOG_ARMS:
        assert name in out
    code, out, _ = run_cli(capsys, "fields")
    assert code == 0 and "paper_circle" in out and "radius" in out


def test_set_reaches_the_design_keys(tmp_path, capsys):
    """Every key DESIGN.md lists can be set from the command line."""
    from pvfc.config import load_scenario

    keys = {
        "robot.name": "paper_2link", "robot.ee_frame": "tip", "robot.q0": "[0.4, 1.1]",
        "field.type": "paper_circle", "field.radius": "0.08", "controller.Kv": "[4, 6]",
        "controller.A": "500", "estimator.type": "dirty_derivative",
        "sensor.encoder_counts": "65536", "sensor.noise_std": "1e-5",
        "simulation.mode": "sampled", "simulation.control_period": "0.0005",
        "simulation.duration": "0.5",
    }
    scn = load_scenario(None, [f"{k}={v}" for k, v in keys.items()])
    assert scn.robot.q0 == [0.4, 1.1] and scn.field["radius"] == 0.08
    assert scn.controller.Kv == [4, 6] and scn.controller.A == 500
    assert scn.estimator.type == "dirty_derivative" and scn.sensor.encoder_counts == 65536
    assert scn.simulation.control_period == 0.0005 and scn.robot.ee_frame == "tip"
    scn = load_scenario(None, ["sensor.encoder_counts=null", "robot.urdf=/x.urdf"])
    assert scn.sensor.encoder_counts is None and scn.robot.urdf == "/x.urdf"


def test_diverged_run_exits_1_and_keeps_outputs(tmp_path, capsys):
    out_dir = tmp_path / "div"
    code, _, err = run_cli(capsys, "run", "--out", str(out_dir), *NO_FILES, "--set",
                           "simulation.mode=sampled", "--set", "controller.Kv=100", "--set",
                           "simulation.control_period=0.005", "--quiet")
    assert code == 1 and "diverged" in err
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["diverged"] is True and summary["message"]
    assert (out_dir / "trajectory.csv").exists()


def test_module_entry_point_runs(tmp_path):
    out_dir = tmp_path / "m"
    proc = subprocess.run(
        [sys.executable, "-m", "pvfc", "run", "--out", str(out_dir), *QUICK, *NO_FILES],
        capture_output=True, text=True, timeout=120,
    )
    # 0.2 s is too short to converge: exit 3, the table and the outputs written, the last
    # stderr line says why
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("pvfc: verdict failed: not converged")
    assert "field error RMS" in proc.stdout
    assert (out_dir / "summary.json").exists()


def test_relative_urdf_in_a_scenario_is_relative_to_the_file(tmp_path, capsys, monkeypatch):
    """A scenario folder with its own URDF runs from any working directory."""
    import shutil

    from pvfc._resources import data_dir

    folder = tmp_path / "task"
    folder.mkdir()
    shutil.copy(data_dir("robots") / "paper_2link.urdf", folder / "arm.urdf")
    path = scenario(folder, GOOD.replace("name: paper_2link", "urdf: arm.urdf, ee_frame: tip"))
    monkeypatch.chdir(tmp_path)
    code, out, _ = run_cli(capsys, "validate", path)
    assert code == 0 and "2 DOF" in out


@pytest.mark.parametrize(
    "override,expected",
    [("simulation.duration=.inf", "simulation.duration: Input should be a finite number"),
     ("controller.Kv=.nan", "controller.Kv: Input should be a finite number"),
     ("robot.q0=[.nan, 1.0]", "robot.q0.0"),
     ("field.radius=.nan", "radius"),
     ("simulation.control_period=1e-9", "raise output.log_every")],
)
def test_non_finite_and_oversized_settings_are_bad_input(tmp_path, capsys, override, expected):
    out = tmp_path / "o"
    code, _, err = run_cli(capsys, "run", "--out", str(out), "--set", "simulation.mode=sampled",
                           "--set", override)
    assert code == 2 and expected in err and err.count("\n") == 1
    assert not out.exists()


def _all_parsers():
    import argparse

    parser = cli.build_parser()
    yield "pvfc", parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield f"pvfc {name}", sub


def test_help_texts_are_plain_text():
    import re

    markup = re.compile(r"``|:(class|func|meth|mod|data|attr):|^\s*\.\. ", re.M)
    for name, parser in _all_parsers():
        text = parser.format_help()
        assert not markup.search(text), (name, markup.search(text).group(0))


def test_exit_code_table_in_help_and_docs():
    # the table lives on the documentation site's getting-started page (issue 30)
    readme = (Path(__file__).resolve().parents[1] / "docs" / "getting-started.md").read_text(
        encoding="utf-8")
    top = cli.build_parser().format_help()
    run_help = dict(_all_parsers())["pvfc run"].format_help()
    assert [c for c, _ in cli.EXIT_CODES] == [0, 1, 2, 3, 4, 130, 143]
    for code, text in cli.EXIT_CODES:
        line = f"  {code:<4} {text}"
        assert line in top and line in run_help, line
        assert f"| {code} | {text} |" in readme, code

"""Hostile ``controller.type`` / ``controller.params`` (issue 31): exit 2, one line, no file.

A sibling of ``tests/test_hostile.py``: every bad value of the new keys is refused before the run
with its key path and what is valid; a law that cannot serve the scenario (a field without a
curve for the timed tracker, ``pvfc tune`` on another law) is refused the same way.
"""

from __future__ import annotations

import pytest

from pvfc.cli import main

NO_FILES = ["--set", "output.plots=false", "--set", "output.animation=false"]
QUICK = ["--set", "simulation.mode=sampled", "--set", "simulation.duration=0.05", *NO_FILES]


def refused(capsys, tmp_path, args, expected, *, code=2):
    out = tmp_path / "o"
    got = main(["run", "--out", str(out), *QUICK, *args])
    _, err = capsys.readouterr()
    assert got == code, err
    assert err.count("\n") == 1 and err.startswith("pvfc: error:"), err
    for part in expected:
        assert part in err, err
    assert not out.exists()
    return err


@pytest.mark.parametrize("override,expected", [
    ("controller.type=pasive", ["controller.type", "did you mean 'passive'", "valid: paper, "
                                "passive, pi, tracking"]),
    ("controller.type=[1, 2]", ["controller.type"]),
    ("controller.type=" + "x" * 5000, ["controller.type", "valid:"]),
    ("controller.params={gain: 3}", ["controller.params", "not a parameter of controller 'paper'",
                                     "valid: (none)"]),
    ("controller.params=[1, 2]", ["controller.params", "valid dictionary"]),
    ("controller.params=7", ["controller.params"]),
])
def test_bad_controller_types_are_exit_2(tmp_path, capsys, override, expected):
    refused(capsys, tmp_path, ["--set", override], expected)


@pytest.mark.parametrize("law,params,expected", [
    ("passive", "{gian: 3}", ["gian", "did you mean 'gain'", "valid: gain, energy"]),
    ("passive", "{gain: -1}", ["controller.params: gain", "> 0 [1/s]"]),
    ("passive", "{gain: .nan}", ["controller.params: gain", "finite"]),
    ("passive", "{gain: .inf}", ["controller.params: gain", "finite"]),
    ("passive", "{gain: true}", ["controller.params: gain", "finite number"]),
    ("passive", "{gain: '1e400'}", ["controller.params: gain", "finite"]),
    ("passive", "{energy: 0}", ["controller.params: energy", "> 0 [J]"]),
    ("passive", "{gravity: 1}", ["controller.params: gravity", "true or false"]),
    ("passive", "{gain: [1, 2]}", ["controller.params: gain"]),
    ("pi", "{Kp: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22,"
     " 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45,"
     " 46, 47, 48, 49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60, 61, 62, 63, 64, 65]}",
     ["controller.params: Kp"]),
    ("pi", "{Kp: [1.0, 2.0, 3.0]}", ["Kp", "2 joints"]),
    ("pi", "{Ki: []}", ["controller.params: Ki"]),
    ("pi", "{integral_limit: -3}", ["controller.params: integral_limit"]),
    ("pi", "{integral_limit: efort}", ["controller.params: integral_limit", "or 'effort'"]),
    ("pi", "{integral_limit: [1.0, 2.0, 3.0]}", ["integral_limit", "2 joints"]),
    ("pi", "{feedforward: sideways}", ["controller.params: feedforward", "'estimate', 'field'"]),
    ("tracking", "{variant: pid}", ["controller.params: variant", "'computed_torque', "
                                    "'pd_plus'"]),
    ("tracking", "{nullspace_damping: -1}", ["controller.params: nullspace_damping", ">= 0"]),
    ("tracking", "{speed: 0}", ["controller.params: speed"]),
    ("tracking", "{1: 2}", ["controller.params.1", "valid string"]),
])
def test_bad_controller_params_are_exit_2(tmp_path, capsys, law, params, expected):
    refused(capsys, tmp_path, ["--set", f"controller.type={law}", "--set",
                               f"controller.params={params}"], expected)


def test_tracking_needs_a_field_with_a_curve(tmp_path, capsys):
    refused(capsys, tmp_path, ["--set", "controller.type=tracking", "--set",
                               "field={type: attractor, target: [0.3, 0.0], gain: 3.0}"],
            ["'tracking' needs a field with a desired curve", "attractor"])


def test_tracking_refuses_a_pose_task(tmp_path, capsys):
    from pvfc.config import data_dir

    ur5 = data_dir("fields") / "ur5_pose.yaml"
    out = tmp_path / "o"
    got = main(["run", str(ur5), "--out", str(out), *QUICK, "--set", "controller.type=tracking"])
    _, err = capsys.readouterr()
    assert got == 2 and "position tasks only" in err and err.count("\n") == 1, err
    assert not out.exists()


def test_tune_refuses_another_law(tmp_path, capsys):
    got = main(["tune", "--set", "controller.type=pi", "--samples", "2"])
    _, err = capsys.readouterr()
    assert got == 2, err
    assert "controller.type is 'pi'" in err and err.count("\n") == 1, err


def test_drive_refuses_a_law_without_the_driver_capability_before_connecting(tmp_path):
    import numpy as np

    from pvfc.config import data_dir, load_scenario
    from pvfc.drive import drive
    from pvfc.drivers.fake import FakeDriver
    from pvfc.exceptions import ConfigError
    from pvfc.robot import load_robot

    scn = load_scenario(data_dir("fields") / "panda_circle3d.yaml",
                        ["controller.type=passive", "simulation.duration=0.05"])
    d = FakeDriver(load_robot("panda"), np.array(scn.robot.q0))
    with pytest.raises(ConfigError, match="controller.type 'passive' cannot drive"):
        drive(scn, d, tmp_path / "o")
    assert "connect" not in d.calls and not d.sent and not (tmp_path / "o").exists()

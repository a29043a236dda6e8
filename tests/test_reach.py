"""A field whose curve the arm cannot reach, or only through singularities, is bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import robot

from pvfc import fields
from pvfc.cli import main
from pvfc.exceptions import SingularRegionError, UnreachableRegionError
from pvfc.reach import REACH_TOL, check_reach

Q0 = np.array([0.5, 1.2])


def circle(cx, r):
    return fields.make({"type": "paper_circle", "center": [cx, 0.0], "radius": r})


def test_paper_circle_is_reachable_and_regular():
    rep = check_reach(robot("paper_2link"), circle(0.26, 0.085), Q0, 0.02)
    assert np.all(rep.residual < REACH_TOL)
    # on this circle the elbow stays between 97 and 141 degrees: sigma_min well above 0.02 m
    assert rep.sigma_min.min() > 0.05


def test_curve_beyond_reach_raises():
    with pytest.raises(UnreachableRegionError, match=r"leaves the reach of robot 'paper_2link'"):
        check_reach(robot("paper_2link"), circle(0.48, 0.085), Q0, 0.02)  # out to 0.565 > 0.52 m


def test_curve_at_the_workspace_boundary_raises_singular():
    # reaches out to 0.519 m of the 0.52 m reach: the elbow nearly straight (q2 ~ 0.12 rad)
    with pytest.raises(SingularRegionError, match="near a singularity"):
        check_reach(robot("paper_2link"), circle(0.434, 0.085), Q0, 0.02)


def test_cli_reports_unreachable_field_with_exit_2(tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["run", "--out", str(out), "--set", "field.center=[0.6, 0.0]"])
    err = capsys.readouterr().err
    assert code == 2 and "leaves the reach" in err and err.count("\n") == 1
    assert not out.exists()
    # the check can be switched off for tasks it cannot judge
    code = main(["validate", "fields/paper_circle.yaml", "--set", "field.center=[0.6, 0.0]",
                 "--set", "simulation.check_reach=false"])
    assert code == 0

"""A user's own arm (issue 25, items 1-7): what broke on vendor URDFs nobody here had tried.

The URDFs are synthetic (tests/urdf_factory.py), written into each test's temporary folder.
"""

from __future__ import annotations

import json

import numpy as np
from urdf_factory import chain, gripper

from pvfc import auto
from pvfc.cli import main
from pvfc.config import parse_scenario
from pvfc.robot import load_robot
from pvfc.runner import build


def _scenario(tmp_path, robot: str, field: str, extra: str = "") -> str:
    scn = tmp_path / "s.yaml"
    scn.write_text(f"robot: {robot}\nfield: {field}\n"
                   "simulation: {mode: sampled, control_period: 0.001, duration: 1.5}\n" + extra)
    return str(scn)


# ------------------------------------------------------------------ item 6: planar arms by path
def test_a_planar_arm_by_urdf_path_gets_the_plane_of_its_joint_axes(tmp_path, capsys):
    # failed before: task xyz by default, refused ("J(q) has rank < m = 3")
    urdf = tmp_path / "planar3.urdf"
    urdf.write_text(chain(3, axis="1 0 0"))
    assert "".join(load_robot(urdf=urdf).task.axes) == "yz"
    urdf_y = tmp_path / "planar3y.urdf"
    urdf_y.write_text(chain(3, axis="0 1 0"))
    assert "".join(load_robot(urdf=urdf_y).task.axes) == "xz"
    spatial = tmp_path / "spatial.urdf"
    spatial.write_text(chain(3, axis="1 0 0").replace(
        '<joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>'
        '<origin xyz="0 0 0.1"/><axis xyz="1 0 0"/>',
        '<joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>'
        '<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>'))
    assert "".join(load_robot(urdf=spatial).task.axes) == "xyz"
    out = tmp_path / "o"
    scn = _scenario(tmp_path, f"{{urdf: {urdf}}}", "{type: circle, center: auto, radius: 0.05}")
    assert main(["run", scn, "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["converged"]


# ---------------------------------------------- item 7: the start away from the undefined set
def test_the_automatic_start_posture_keeps_away_from_the_fields_undefined_set():
    # failed before: q0 = q_ref = (0.524, 2.094) put the tip at the circle's centre, refused
    s = build(parse_scenario({"robot": {"name": "paper_2link"}, "field": {"type": "paper_circle"},
                              "simulation": {"mode": "sampled", "duration": 0.5}}))
    y0 = s.robot.h(s.q0)
    r0 = s.field.size
    centre = np.array([0.26, 0.0])  # the paper's circle (Section 5)
    assert np.linalg.norm(y0 - centre) >= auto.FIELD_CLEARANCE * r0
    assert auto.field_start_ok(s.field, y0)
    assert not auto.field_start_ok(s.field, centre)
    assert s.chosen["q0"]["source"] == "auto"
    assert not np.allclose(s.q0, s.robot.q_ref)


def test_the_paper_circle_from_an_automatic_start_runs(tmp_path, capsys):
    scn = _scenario(tmp_path, "{name: paper_2link}", "{type: paper_circle}")
    code = main(["run", scn, "--out", str(tmp_path / "o"), "--quiet"])
    assert code == 0, capsys.readouterr().err


# --------------------------------------------- item 2: the automatic tip and gripper locking
def _arm_with_gripper(tmp_path, with_tcp=True):
    urdf = tmp_path / ("g.urdf" if with_tcp else "g_notcp.urdf")
    text = chain(4, tip=None, extra_links=gripper("link4", with_tcp=with_tcp))
    # a spatial arm: the first joint turns about z
    text = text.replace('<origin xyz="0 0 0.1"/><axis xyz="1 0 0"/>',
                        '<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>', 1)
    urdf.write_text(text)
    return urdf


def test_the_automatic_tip_skips_the_fingers_and_the_gripper_is_locked(tmp_path, capsys):
    # failed before: ee_frame right_finger_link, the fingers' prismatic joints free (n = 6)
    urdf = _arm_with_gripper(tmp_path)
    r = load_robot(urdf=urdf)
    assert r.ee_frame == "tcp"
    assert r.locked_joints == ("finger_left", "finger_right") and r.n == 4
    assert "".join(r.task.axes) == "xyz"
    r2 = load_robot(urdf=_arm_with_gripper(tmp_path, with_tcp=False))
    assert r2.ee_frame == "hand"
    r3 = load_robot(urdf=urdf, lock_joints=[])  # the user keeps the fingers
    assert r3.n == 6 and r3.locked_joints == ()
    out = tmp_path / "o"
    scn = _scenario(tmp_path, f"{{urdf: {urdf}}}",
                    "{type: circle3d, center: auto, radius: 0.04, normal: [0, 0, 1]}")
    assert main(["run", scn, "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err

"""A user's own arm (issue 25, items 1-7): what broke on vendor URDFs nobody here had tried.

The URDFs are synthetic (tests/urdf_factory.py), written into each test's temporary folder.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from urdf_factory import chain, fixed_link, gripper, spatial

from pvfc import auto
from pvfc.cli import main
from pvfc.config import parse_scenario
from pvfc.exceptions import UncontrollableModelError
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


# ------------------------------- items 1 and 5: massless inertias, impossible inertias, repair
def test_a_massless_link_with_an_inertia_is_refused_unless_repaired(tmp_path, capsys):
    # failed before: Pinocchio kept the 0.1 kg m^2 of the massless link8, MuJoCo dropped it:
    # the two engines ran different arms without a word
    urdf = tmp_path / "m.urdf"
    urdf.write_text(spatial(chain(3, tip=None, extra_links=fixed_link(
        "link3", "link8", mass=0.0, inertia=0.1))))
    with pytest.raises(UncontrollableModelError, match=r"link 'link8': mass 0 kg but inertia"):
        load_robot(urdf=urdf)
    scn = _scenario(tmp_path, f"{{urdf: {urdf}}}",
                    "{type: circle3d, center: auto, radius: 0.04, normal: [0, 0, 1]}",
                    extra="output: {plots: false, animation: false}\n")
    assert main(["run", scn, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "link8" in err[0] and "repair_inertia" in err[0], err
    assert not (tmp_path / "o").exists()
    r = load_robot(urdf=urdf, repair_inertia=True)
    assert [x.link for x in r.inertia_repairs] == ["link8"]
    # the repaired arm is the arm without that inertia, in both engines
    plain = tmp_path / "plain.urdf"
    plain.write_text(spatial(chain(3, tip=None, extra_links=fixed_link(
        "link3", "link8", mass=0.0, inertia=0.0))))
    q = np.array([0.3, -0.4, 0.5])
    np.testing.assert_allclose(r.mass(q), load_robot(urdf=plain).mass(q), rtol=1e-12)
    pytest.importorskip("mujoco")
    from pvfc.sim.plant_mujoco import MujocoPlant

    MujocoPlant(r)  # compares M and g of both engines at 4 postures: agrees


def test_mujoco_refuses_to_simulate_an_arm_other_than_pinocchios(tmp_path):
    pytest.importorskip("mujoco")
    from pvfc.exceptions import RobotError
    from pvfc.sim.plant_mujoco import MujocoPlant

    urdf = tmp_path / "a.urdf"
    urdf.write_text(spatial(chain(3)))
    heavy = tmp_path / "b.urdf"
    heavy.write_text(spatial(chain(3, masses=[1.0, 1.0, 1.2])))
    plant = MujocoPlant(load_robot(urdf=urdf))
    with pytest.raises(RobotError, match=r"builds a different arm .* M\(q\) differs"):
        plant.check_agrees(load_robot(urdf=heavy))


def _triangle_urdf(tmp_path) -> Path:
    # link2's principal moments 0.01, 0.01, 0.0202: I_a + I_b = 0.02 < I_c by 1 %
    text = spatial(chain(3))
    start = text.index('<link name="link2">')
    end = text.index("</link>", start)
    bad = ('<link name="link2"><inertial><origin xyz="0 0 0.1"/><mass value="1"/>'
           '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.0202"/></inertial>')
    urdf = tmp_path / "tri.urdf"
    urdf.write_text(text[:start] + bad + text[end:])
    return urdf


def test_the_triangle_inequality_refusal_says_what_is_wrong_and_repairs(tmp_path, capsys, caplog):
    # failed before: "... break the triangle inequality ... add <inertial> elements to the URDF"
    urdf = _triangle_urdf(tmp_path)
    with pytest.raises(UncontrollableModelError) as exc:
        load_robot(urdf=urdf)
    msg = str(exc.value)
    assert "link 'link2'" in msg and "triangle inequality" in msg and "by 0.99 % of I_c" in msg
    assert "add <inertial>" not in msg and "robot.repair_inertia: true" in msg
    r = load_robot(urdf=urdf, repair_inertia=True)
    (rep,) = r.inertia_repairs
    assert rep.link == "link2" and "nearest physical" in rep.change
    jid = r.model.getJointId("j2")
    ev = np.linalg.eigvalsh(r.model.inertias[jid].inertia)
    assert ev[0] + ev[1] >= ev[2] * (1 - 1e-9)
    # nearest: the projection moves each moment by (0.0202 - 0.02) / 3
    np.testing.assert_allclose(ev, [0.01 + 0.0002 / 3] * 2 + [0.0202 - 0.0002 / 3], rtol=1e-5)
    out = tmp_path / "o"
    scn = _scenario(tmp_path, f"{{urdf: {urdf}, repair_inertia: true}}",
                    "{type: circle3d, center: auto, radius: 0.04, normal: [0, 0, 1]}",
                    extra="output: {plots: false, animation: false}\n")
    assert main(["run", scn, "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert [x["link"] for x in summary["robot_repairs"]] == ["link2"]


def test_nearest_physical_is_a_projection_onto_the_physical_cone():
    from pvfc.robot.inertia import nearest_physical

    rng = np.random.default_rng(3)
    for _ in range(50):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        ev = np.sort(rng.uniform(0.01, 1.0, 3))
        ev[2] = ev[0] + ev[1] + rng.uniform(0.001, 0.5)  # broken
        fixed = nearest_physical((R * ev) @ R.T)
        e = np.linalg.eigvalsh(fixed)
        assert e[0] > 0 and e[0] + e[1] >= e[2] * (1 - 1e-5)
        # the principal axes are kept; the moments move along the plane's normal (1, 1, -1)
        d = np.diag(R.T @ fixed @ R) - ev
        np.testing.assert_allclose(d, d[0] * np.array([1.0, 1.0, -1.0]), atol=1e-9)
        np.testing.assert_allclose(R.T @ fixed @ R, np.diag(np.diag(R.T @ fixed @ R)),
                                   atol=1e-12)


# ------------------------------------------------- item 4: exit 2 is one line; run warnings
def test_a_refusal_is_one_line_whatever_was_logged_on_the_way(tmp_path, capsys):
    # failed before: "joint has no effort limit" once per joint, then the refusal
    text = spatial(chain(3, effort=0.0))  # effort 0: "no effort limit; treated as unlimited"
    start = text.index('<link name="link3">')
    end = text.index("</link>", start)
    urdf = tmp_path / "m.urdf"
    urdf.write_text(text[:start] + '<link name="link3">' + text[end:])  # link3: no inertial
    scn = _scenario(tmp_path, f"{{urdf: {urdf}}}", "{type: circle3d, center: auto, radius: 0.04}")
    assert main(["run", scn, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no controllable model" in err[0], err


def test_pinocchios_parser_messages_do_not_precede_the_refusal(tmp_path, capfd):
    # failed before: urdfdom printed its own lines on the process's stderr first
    urdf = tmp_path / "dup.urdf"
    text = spatial(chain(2))
    urdf.write_text(text.replace('<link name="link2">', '<link name="link1"/><link name="link2">'))
    code = main(["inspect", str(urdf)])
    out, err = capfd.readouterr()
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("pvfc: error:"), err
    assert "link 'link1' is not unique" in err  # urdfdom's reason, in pvfc's line


def test_a_runs_warnings_go_into_summary_json_and_one_stderr_line(tmp_path, capsys):
    urdf = tmp_path / "w.urdf"
    urdf.write_text(spatial(chain(3, effort=0.0)))
    out = tmp_path / "o"
    scn = _scenario(tmp_path, f"{{urdf: {urdf}}}",
                    "{type: circle3d, center: auto, radius: 0.04, normal: [0, 0, 1]}",
                    extra="output: {plots: false, animation: false}\n")
    code = main(["run", scn, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0, err
    assert len(summary["warnings"]) == 3
    assert all("no effort limit" in w for w in summary["warnings"])
    assert len(err) == 1 and err[0].startswith("pvfc: 3 warning(s)"), err


# ------------------------------------- item 3: meshes relative to the URDF, the robot's name
def test_meshes_relative_to_the_urdf_are_found_and_the_robot_is_named_from_the_urdf(
        tmp_path, capsys):
    # failed before: "Mesh meshes/box.obj could not be found" (no robot in the animation),
    # and the robot was named after the file
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "box.obj").write_text(
        "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    vis = '<visual><geometry><mesh filename="meshes/box.obj"/></geometry></visual>'
    urdf = tmp_path / "model.urdf"
    urdf.write_text(spatial(chain(3, name="my_arm", visual=vis)))
    r = load_robot(urdf=urdf)
    assert r.name == "my_arm"
    geom = r.visual_model
    geom = geom() if callable(geom) else geom
    assert geom is not None and len(geom.geometryObjects) == 3
    assert all(Path(o.meshPath) == tmp_path / "meshes" / "box.obj"
               for o in geom.geometryObjects)
    out = tmp_path / "o"
    scn = _scenario(tmp_path, f"{{urdf: {urdf}}}",
                    "{type: circle3d, center: auto, radius: 0.04, normal: [0, 0, 1]}",
                    extra="output: {plots: false, animation: true}\n")
    assert main(["run", scn, "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["robot"]["name"] == "my_arm"
    assert not [w for w in summary["warnings"] if "mesh" in w.lower()], summary["warnings"]


def test_a_bad_inertia_on_a_link_fixed_to_the_base_is_not_refused(tmp_path):
    # TIAGo's base antennas: a negative principal moment on a link no joint moves
    text = spatial(chain(2))
    antenna = ('<link name="antenna"><inertial><mass value="0.01"/><inertia ixx="-3.5e-8" '
               'ixy="0" ixz="0" iyy="3.5e-8" iyz="0" izz="9e-8"/></inertial></link>'
               '<joint name="antenna_fix" type="fixed"><parent link="base"/>'
               '<child link="antenna"/></joint>')
    urdf = tmp_path / "a.urdf"
    urdf.write_text(text.replace("</robot>", antenna + "</robot>"))
    assert load_robot(urdf=urdf).inertia_repairs == ()

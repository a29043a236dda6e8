"""Bad input to the robot layer raises the typed exceptions of pvfc.exceptions, with messages
that say what was wrong, where, and what would be valid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pvfc._resources import data_dir
from pvfc.exceptions import (
    FloatingBaseError,
    NonFiniteInputError,
    PvfcError,
    RobotError,
    ShapeError,
    TaskSpecError,
    UnknownFrameError,
    UnknownJointError,
    UnknownRobotError,
    URDFNotFoundError,
    URDFParseError,
)
from pvfc.robot import load_robot, parse_task

PAPER_URDF = data_dir("robots") / "paper_2link.urdf"

_INERTIAL = (
    '<inertial><mass value="1"/>'
    '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
)


def two_link(root_joint: str = "", joint_type: str = "revolute") -> str:
    """A tiny arm written inline: base -> link1 (j1) -> link2 (j2) -> tip (fixed, 0.2 m)."""
    return f"""<?xml version="1.0"?>
<robot name="tiny">
  {root_joint}
  <link name="base">{_INERTIAL}</link>
  <joint name="j1" type="{joint_type}">
    <parent link="base"/><child link="link1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="2"/>
  </joint>
  <link name="link1">{_INERTIAL}</link>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="2"/>
  </joint>
  <link name="link2">{_INERTIAL}</link>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/><child link="tip"/><origin xyz="0.2 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
"""


@pytest.fixture(scope="module")
def paper():
    return load_robot("paper")


def write(tmp_path, text, name="robot.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ---- files -----------------------------------------------------------------------------------
def test_missing_urdf(tmp_path):
    missing = tmp_path / "nope.urdf"
    with pytest.raises(URDFNotFoundError) as e:
        load_robot(urdf=missing)
    msg = str(e.value)
    assert "nope.urdf" in msg and "does not exist" in msg and "catalog" in msg
    assert isinstance(e.value, RobotError) and isinstance(e.value, PvfcError)


def test_urdf_that_is_a_directory(tmp_path):
    with pytest.raises(URDFNotFoundError, match="is a directory"):
        load_robot(urdf=tmp_path)


def test_missing_package_dir(tmp_path):
    with pytest.raises(URDFNotFoundError) as e:
        load_robot(urdf=PAPER_URDF, package_dirs=[tmp_path / "meshes_here"])
    assert "meshes_here" in str(e.value) and "package" in str(e.value)


def test_malformed_xml(tmp_path):
    p = write(tmp_path, '<robot name="x"><link name="a"></robot>')
    with pytest.raises(URDFParseError) as e:
        load_robot(urdf=p)
    msg = str(e.value)
    assert "not well-formed XML" in msg and "line 1" in msg and "robot.urdf" in msg


def test_not_a_urdf(tmp_path):
    p = write(tmp_path, "<sdf><model/></sdf>")
    with pytest.raises(URDFParseError, match=r"root element <sdf>.*must be\s+<robot>"):
        load_robot(urdf=p)


def test_joint_naming_missing_link(tmp_path):
    text = two_link().replace('<child link="link2"/>', '<child link="link3"/>')
    with pytest.raises(URDFParseError) as e:
        load_robot(urdf=write(tmp_path, text))
    assert "link3" in str(e.value)


def test_two_root_links(tmp_path):
    text = two_link().replace("</robot>", '<link name="stray"/></robot>')
    with pytest.raises(URDFParseError) as e:
        load_robot(urdf=write(tmp_path, text))
    assert "one root link" in str(e.value) and "stray" in str(e.value)


# ---- catalog ---------------------------------------------------------------------------------
def test_unknown_catalog_name():
    with pytest.raises(UnknownRobotError) as e:
        load_robot("pandaa")
    msg = str(e.value)
    assert "'pandaa'" in msg and "did you mean 'panda'" in msg
    for name in (
        "paper_2link",
        "panda",
        "ur5",
        "xarm7",
        "z1",
        "kinova",
        "so101",
        "double_pendulum",
    ):
        assert name in msg


def test_no_robot_given():
    with pytest.raises(UnknownRobotError, match="no robot given.*paper_2link.*urdf="):
        load_robot()


# ---- frames ----------------------------------------------------------------------------------
def test_unknown_frame_lists_close_matches():
    with pytest.raises(UnknownFrameError) as e:
        load_robot("panda", ee_frame="panda_hand_tpc")
    msg = str(e.value)
    assert "'panda_hand_tpc'" in msg and "'panda'" in msg
    assert "close matches" in msg and "panda_hand_tcp" in msg


def test_unknown_frame_on_urdf(tmp_path):
    with pytest.raises(UnknownFrameError) as e:
        load_robot(urdf=write(tmp_path, two_link()), ee_frame="gripper")
    assert "valid body frames" in str(e.value) and "link2" in str(e.value)


# ---- floating base ---------------------------------------------------------------------------
def test_floating_root_joint(tmp_path):
    root = (
        '<link name="world"/><joint name="float_root" type="floating">'
        '<parent link="world"/><child link="base"/></joint>'
    )
    with pytest.raises(FloatingBaseError) as e:
        load_robot(urdf=write(tmp_path, two_link(root_joint=root)))
    msg = str(e.value)
    assert "float_root" in msg and "floating" in msg and "fixed-base" in msg


def test_planar_joint(tmp_path):
    with pytest.raises(FloatingBaseError, match="'j1'.*planar"):
        load_robot(urdf=write(tmp_path, two_link(joint_type="planar")))


def test_fixed_root_joint_is_fine(tmp_path):
    root = (
        '<link name="world"/><joint name="fix" type="fixed">'
        '<parent link="world"/><child link="base"/></joint>'
    )
    r = load_robot(urdf=write(tmp_path, two_link(root_joint=root)))
    # defaults for a URDF: the last body frame, and the two axes the tip moves along
    assert r.n == 2 and r.ee_frame == "tip" and r.task.axes == ("x", "y")
    assert r.name == "tiny" and r.source.startswith("urdf:")  # <robot name> (issue 25)


def test_frame_on_a_joint_axis_cannot_follow_a_2d_task(tmp_path):
    # link2's origin lies on joint 2's axis: only joint 1 moves it, so J has rank 1 < m = 2
    with pytest.raises(TaskSpecError, match="'xy' is not feasible.*rank < m = 2.*dependent"):
        load_robot(urdf=write(tmp_path, two_link()), ee_frame="link2", task="xy")


# ---- task ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("task", "fragment"),
    [
        ("xw", "unknown axis 'w'"),
        ("xx", "repeats axis 'x'"),
        ("", "selects no axis"),
        (["x", "q"], "unknown axis 'q'"),
        (3, "must be a string or a sequence"),
    ],
)
def test_bad_task_axes(task, fragment):
    with pytest.raises(TaskSpecError) as e:
        parse_task(task)
    msg = str(e.value)
    assert fragment in msg and "'pose'" in msg and "'x', 'y', 'z'" in msg


def test_task_bigger_than_robot():
    with pytest.raises(TaskSpecError, match=r"m = 3 .* only n = 2"):
        load_robot("paper", task="xyz")
    with pytest.raises(TaskSpecError, match=r"m = 6 .* n = 5 .*pose needs n >= 6"):
        load_robot("so101", task="pose")


def test_task_the_arm_cannot_follow():
    # the paper arm moves in the x-z plane: it can never move along world y
    with pytest.raises(TaskSpecError, match="cannot move along y"):
        load_robot("paper", task="xy")


# ---- joints ----------------------------------------------------------------------------------
def test_unknown_lock_joint():
    with pytest.raises(UnknownJointError) as e:
        load_robot("panda", lock_joints=["panda_finger_joint3"])
    msg = str(e.value)
    assert "panda_finger_joint3" in msg and "did you mean" in msg and "panda_joint1" in msg


def test_locking_a_fixed_joint():
    with pytest.raises(UnknownJointError, match="'panda_hand_joint'.*fixed joint"):
        load_robot("panda", lock_joints=["panda_hand_joint"])


def test_locked_position_of_joint_not_locked():
    with pytest.raises(UnknownJointError, match="'joint1'.*not locked.*jointGripper"):
        load_robot("z1", locked_positions={"joint1": 0.2})
    with pytest.raises(ShapeError, match="one value per locked joint"):
        load_robot("panda", locked_positions=[0.01])


# ---- arrays ----------------------------------------------------------------------------------
def test_wrong_q_shape(paper):
    with pytest.raises(ShapeError) as e:
        paper.h(np.zeros(3))
    msg = str(e.value)
    assert "paper_2link.h" in msg and "q must have shape (2,)" in msg and "(3,)" in msg
    with pytest.raises(ShapeError, match=r"mass: q must have shape \(2,\)"):
        paper.mass([[0.0, 0.0]])
    with pytest.raises(ShapeError, match=r"from_config: qp must have shape \(2,\)"):
        paper.from_config([1.0])


def test_nan_q(paper):
    with pytest.raises(NonFiniteInputError) as e:
        paper.jacobian([0.1, math.nan])
    assert "q[1] = nan" in str(e.value) and "finite" in str(e.value)
    with pytest.raises(NonFiniteInputError, match=r"jacobian_dot: w\[0\] = inf"):
        paper.jacobian_dot([0.1, 0.2], [math.inf, 0.0])
    with pytest.raises(NonFiniteInputError, match=r"rnea: a\[1\]"):
        paper.rnea([0.1, 0.2], [0.0, 0.0], [0.0, math.nan])


def test_bad_overrides():
    with pytest.raises(RobotError, match=r"q_ref\[1\] \(joint 'joint2'\) = 4 rad is outside"):
        load_robot("paper", q_ref=[0.0, 4.0])
    with pytest.raises(ShapeError, match=r"q_ref must have shape \(2,\)"):
        load_robot("paper", q_ref=[0.0])
    with pytest.raises(RobotError, match=r"friction_viscous\[0\] \(joint 'joint1'\).*negative"):
        load_robot("paper", friction_viscous=[-1.0, 0.0])
    with pytest.raises(ShapeError, match=r"friction_coulomb must have shape \(2,\)"):
        load_robot("paper", friction_coulomb=[1.0, 2.0, 3.0])
    with pytest.raises(NonFiniteInputError, match="friction_viscous must be finite"):
        load_robot("paper", friction_viscous=math.nan)


# ---- visual model ----------------------------------------------------------------------------
def test_missing_mesh_gives_no_visual_model_but_a_working_robot(tmp_path, caplog):
    mesh = '<visual><geometry><mesh filename="package://nopkg/meshes/x.stl"/></geometry></visual>'
    text = two_link().replace('<link name="link2">', f'<link name="link2">{mesh}', 1)
    r = load_robot(urdf=write(tmp_path, text))
    assert r.jacobian(r.q_ref).shape == (2, 2)  # the numerical model does not need meshes
    with caplog.at_level("WARNING", logger="pvfc.robot.model"):
        assert r.visual_model is None
    assert "could not be built" in caplog.text and "nopkg" in caplog.text

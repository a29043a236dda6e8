"""The refusal table of docs/own-arm.md is what the code does (issue 25: "README statements about
refused models match the code"; the table moved from the README to that page).

One case per row of "What pvfc refuses, and why": a synthetic URDF (tests/urdf_factory.py) run
through ``pvfc run`` exits 2 with exactly one stderr line that names the offending joint or link
and says what to do, and writes nothing. The MuJoCo row compares two engines, which no single
URDF makes disagree once the rows above it have refused theirs: it is checked on the plant's
own comparison. A row added to the page without a case here fails the first test.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from urdf_factory import chain, fixed_link, spatial

from pvfc.cli import main

PAGE = Path(__file__).resolve().parents[1] / "docs" / "own-arm.md"


def _rows() -> list[str]:
    """The first cells of the refusal table's rows."""
    text = PAGE.read_text(encoding="utf-8")
    section = text.split("## What pvfc refuses, and why", 1)[1].split("\n## ", 1)[0]
    cells = [line.split("|")[1].strip() for line in section.splitlines()
             if line.startswith("| ") and not line.startswith("| ---")]
    assert cells and cells[0] == "refused", cells
    return cells[1:]


def _inertial(mass: float, ixx: float, iyy: float, izz: float) -> str:
    return (f'<inertial><origin xyz="0 0 0.1"/><mass value="{mass}"/><inertia ixx="{ixx}" '
            f'ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>')


def _replace_inertial(text: str, link: str, inertial: str) -> str:
    return re.sub(rf'(<link name="{link}">)<inertial>.*?</inertial>', rf"\g<1>{inertial}", text,
                  flags=re.S)


ARM = spatial(chain(3))
#: row keyword (in the page's first cell) -> (URDF text, extra robot keys, what the one line
#: must say: the element named, the cause, the remedy the page gives)
CASES = {
    "a moving link without mass": (
        _replace_inertial(ARM, "link3", ""), "",
        ("'j3'", "mass 0 kg", "<inertial>", "robot.lock_joints")),
    "massless link with an inertia": (
        spatial(chain(3, extra_links=fixed_link("link3", "flange", mass=0.0, inertia=0.1))), "",
        ("'flange'", "mass 0 kg but inertia", "robot.repair_inertia")),
    "an impossible inertia": (
        _replace_inertial(ARM, "link2", _inertial(1.0, 0.01, 0.01, 0.0202)), "",
        ("'link2'", "triangle inequality", "robot.repair_inertia")),
    "a floating or planar base joint": (
        ARM.replace('<joint name="j1" type="revolute">', '<joint name="j1" type="floating">'),
        "", ("'j1'", "floating", "fixed-base", "make the base joint 'fixed'")),
    "a task the tip cannot follow": (
        chain(3, axis="0 1 0"), ", task: xyz",  # three joints about y: the tip never moves along y
        ("task 'xyz'", "rank", "along y", "choose axes")),
}
MUJOCO_ROW = "simulation.plant: mujoco"


def test_every_row_of_the_table_has_a_case():
    rows = _rows()
    for row in rows:
        keys = [k for k in (*CASES, MUJOCO_ROW) if k in row.replace("**", "")]
        assert len(keys) == 1, (row, keys)
    assert len(rows) == len(CASES) + 1


@pytest.mark.parametrize("row", list(CASES))
def test_the_refusal_is_one_line_that_names_the_cause_and_the_remedy(row, tmp_path, capsys):
    text, extra, needed = CASES[row]
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text)
    scn = tmp_path / "s.yaml"
    scn.write_text(f"robot: {{urdf: {urdf}{extra}}}\n"
                   "field: {type: circle3d, center: auto, radius: 0.03}\n"
                   "simulation: {mode: sampled, duration: 0.5}\n"
                   "output: {plots: false, animation: false}\n")
    out = tmp_path / "o"
    assert main(["run", str(scn), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for fragment in needed:
        assert fragment in err[0], (fragment, err[0])
    assert not out.exists()


def test_the_mujoco_row_refuses_a_plant_that_is_another_arm(tmp_path):
    # The row's rule: MuJoCo's M(q) or g(q) beyond the tolerance from Pinocchio's is refused,
    # and the remedy is the Pinocchio plant.
    pytest.importorskip("mujoco")
    from pvfc.exceptions import RobotError
    from pvfc.robot import load_robot
    from pvfc.sim.plant_mujoco import MujocoPlant

    a, b = tmp_path / "a.urdf", tmp_path / "b.urdf"
    a.write_text(ARM)
    b.write_text(_replace_inertial(ARM, "link3", _inertial(1.0 + 1e-4, 0.0034, 0.0034, 2e-4)))
    plant = MujocoPlant(load_robot(urdf=a))
    with pytest.raises(RobotError) as exc:
        plant.check_agrees(load_robot(urdf=b))
    msg = str(exc.value)
    assert "M(q) differs" in msg and "simulation.plant: pinocchio" in msg, msg

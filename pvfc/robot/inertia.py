"""Link inertias a URDF states but no rigid body has, found and (on request) repaired.

Two kinds of ``<inertial>`` on a link that moves (below a moving joint; links fixed to the
base carry no dynamics) make the model-based law (19) and the plants disagree with the arm,
and are refused before a model is built (:func:`check_link_inertias`, exit 2, the link named):

* **a massless link with an inertia** (mass 0 kg, some inertia entry != 0): Pinocchio keeps the
  inertia, MuJoCo's URDF compiler drops it, so the two engines simulate different arms
  (pybullet's ``franka_panda/panda.urdf``: ``panda_link8``, ``panda_grasptarget`` with
  0.1 kg m^2 moved M by 5.8 % and the contour error 20 x). ``robot.repair_inertia: true`` drops
  the inertia (the link stays a massless frame).
* **a physically impossible inertia** (mass > 0): the rotational inertia about the centre of
  mass has a negative principal moment, or its principal moments break the triangle inequality
  I_a + I_b >= I_c beyond the relative tolerance :data:`pvfc.robot.checks.TRIANGLE_RTOL`
  (pybullet's xArm6: links 2 and 3 by 0.9 %). ``robot.repair_inertia: true`` moves it to the
  nearest physical one (:func:`nearest_physical`, Euclidean in the principal moments, the
  principal axes kept).

Every repair is described in words (:class:`InertiaRepair`), printed as a warning and recorded
in ``summary.json`` (``robot_repairs``). Units: kg, kg m^2.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import NamedTuple

import numpy as np

from pvfc.exceptions import UncontrollableModelError
from pvfc.robot.checks import TRIANGLE_RTOL

__all__ = ["InertiaRepair", "check_link_inertias", "nearest_physical", "MASSLESS_INERTIA_TOL"]

#: an inertia entry of a massless link above this [kg m^2] is refused (URDFs write 0 or 1e-9)
MASSLESS_INERTIA_TOL = 1e-9
#: the repaired principal moments meet the triangle inequality with this relative slack, and
#: a non-positive moment is raised to this fraction of the largest
REPAIR_SLACK = 1e-6

_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


class InertiaRepair(NamedTuple):
    """One link's inertia problem and what the repair does.

    Attributes:
        link: the URDF link's name.
        problem: what is wrong, in words.
        change: what ``robot.repair_inertia: true`` does (or did), in words.
    """

    link: str
    problem: str
    change: str


def _tensor(inertia: ET.Element) -> np.ndarray:
    v = {k: float(inertia.get(k, "0")) for k in _KEYS}
    return np.array([[v["ixx"], v["ixy"], v["ixz"]],
                     [v["ixy"], v["iyy"], v["iyz"]],
                     [v["ixz"], v["iyz"], v["izz"]]])


def nearest_physical(inertia: np.ndarray) -> np.ndarray:
    """The physical rotational inertia (3, 3) [kg m^2] nearest to a symmetric ``inertia``.

    In the principal axes of ``inertia`` (kept), the moments are first raised to at least
    :data:`REPAIR_SLACK` x the largest, then, if I_a + I_b < I_c (c the largest), projected
    orthogonally onto the plane I_a + I_b = I_c (d = (I_c - I_a - I_b) / 3 added to I_a and I_b,
    taken from I_c), which is the nearest point of the physical cone, plus the slack.
    """
    ev, R = np.linalg.eigh(0.5 * (inertia + inertia.T))
    top = max(float(ev[-1]), 1e-12)
    ev = np.maximum(ev, REPAIR_SLACK * top)
    a, b, c = ev
    gap = c * (1.0 + REPAIR_SLACK) - a - b
    if gap > 0:
        d = gap / 3.0
        ev = np.array([a + d, b + d, c - d])
    return (R * ev) @ R.T


def _problems(link: ET.Element) -> tuple[str, str, np.ndarray | None] | None:
    """(problem, change, repaired tensor or None to drop it) of one link, or None if fine."""
    inertial = link.find("inertial")
    if inertial is None or inertial.find("inertia") is None or inertial.find("mass") is None:
        return None
    mass = float(inertial.find("mass").get("value", "0"))
    tensor = _tensor(inertial.find("inertia"))
    biggest = float(np.max(np.abs(tensor)))
    if mass <= 0.0:
        if biggest > MASSLESS_INERTIA_TOL:
            return (f"mass 0 kg but inertia entries up to {biggest:.3g} kg m^2 (Pinocchio keeps "
                    "that inertia, MuJoCo drops it: the two engines would move different arms)",
                    "the inertia of the massless link dropped (set to 0)", None)
        return None
    ev = np.linalg.eigvalsh(tensor)
    moments = ", ".join(f"{e:.4g}" for e in ev)
    if ev[2] <= MASSLESS_INERTIA_TOL:
        return None  # a point mass: physical (the model check judges the merged moving body)
    if ev[0] < -1e-9 * ev[2]:
        fixed = nearest_physical(tensor)
        return (f"principal moments {moments} kg m^2: a negative moment (no rigid body)",
                "moved to the nearest physical inertia, principal moments "
                + ", ".join(f"{e:.4g}" for e in np.linalg.eigvalsh(fixed)), fixed)
    if ev[0] + ev[1] < ev[2] * (1.0 - TRIANGLE_RTOL):  # (a point mass, all 0, passes above)
        by = (ev[2] - ev[0] - ev[1]) / ev[2]
        fixed = nearest_physical(tensor)
        return (f"principal moments {moments} kg m^2 break the triangle inequality "
                f"I_a + I_b >= I_c by {100 * by:.2g} % of I_c (no rigid body has them)",
                "moved to the nearest physical inertia, principal moments "
                + ", ".join(f"{e:.4g}" for e in np.linalg.eigvalsh(fixed)), fixed)
    return None


def _moved_links(root: ET.Element) -> set[str]:
    """Names of the links below at least one moving (non-fixed) joint."""
    children: dict[str, list[tuple[str, bool]]] = {}
    for j in root.iter("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            continue
        children.setdefault(parent.get("link", ""), []).append(
            (child.get("link", ""), j.get("type") != "fixed"))
    child_links = {c for lst in children.values() for c, _ in lst}
    roots = [lk.get("name", "") for lk in root.iter("link") if lk.get("name") not in child_links]
    out: set[str] = set()
    todo = [(r, False) for r in roots]
    seen: set[str] = set()
    while todo:
        link, moved = todo.pop()
        if link in seen:  # a malformed file with a cycle: read_urdf refuses it anyway
            continue
        seen.add(link)
        if moved:
            out.add(link)
        todo += [(c, moved or m) for c, m in children.get(link, [])]
    return out


def check_link_inertias(root: ET.Element, label: str, repair: bool) -> list[InertiaRepair]:
    """Refuse (or, with ``repair``, repair in place) the impossible link inertias of ``root``.

    Args:
        root: the parsed URDF ``<robot>`` element (modified in place when ``repair``).
        label: the robot's name for the message.
        repair: ``robot.repair_inertia``.

    Returns:
        The repairs made (empty when nothing was wrong).

    Raises:
        UncontrollableModelError: a link is wrong and ``repair`` is false; the message names
            every such link (up to 4), says what is wrong and the two ways out.
    """
    found: list[tuple[ET.Element, InertiaRepair, np.ndarray | None]] = []
    moving = _moved_links(root)
    bodies = {j.find("child").get("link") for j in root.iter("joint")
              if j.get("type") != "fixed" and j.find("child") is not None}
    for link in root.iter("link"):
        if link.get("name") not in moving:
            continue  # fixed to the base: no dynamics in either engine (TIAGo's antennas)
        p = _problems(link)
        if p is not None and p[2] is None and link.get("name") in bodies:
            continue  # a massless moving body: the model check refuses it, with its reason
        if p is not None:
            found.append((link, InertiaRepair(link.get("name", "?"), p[0], p[1]), p[2]))
    if not found:
        return []
    if not repair:
        names = "; ".join(f"link {r.link!r}: {r.problem}" for _, r, _ in found[:4])
        more = f"; and {len(found) - 4} more" if len(found) > 4 else ""
        raise UncontrollableModelError(
            f"robot {label!r}: {names}{more}. Correct the <inertial> of these links in the "
            "URDF, or set robot.repair_inertia: true to drop a massless link's inertia and move "
            "an impossible one to the nearest physical inertia (the change is printed and "
            "recorded in summary.json)"
        )
    out = []
    for link, rep, fixed in found:
        el = link.find("inertial").find("inertia")
        t = np.zeros((3, 3)) if fixed is None else fixed
        for k, (i, j) in zip(_KEYS, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
                             strict=True):
            el.set(k, repr(float(t[i, j])))
        out.append(rep)
    return out

"""Reading and validating URDF files (with ``yourdfpy``) before Pinocchio builds the model.

The checks here turn the ways a URDF can be wrong into the typed errors of
:mod:`pvfc.exceptions`: a missing file (:class:`~pvfc.exceptions.URDFNotFoundError`), text
that is not well-formed XML or not a URDF (:class:`~pvfc.exceptions.URDFParseError`), and a
floating or planar joint, which pvfc cannot control (:class:`~pvfc.exceptions.FloatingBaseError`).
``yourdfpy`` reads the joints' limits and dynamics (``<limit>``, ``<dynamics>``) by name; they are
given in *angle* coordinates: a ``continuous`` joint has no position limits (+-inf) whatever its
``<limit>`` tag says.
"""

from __future__ import annotations

import logging
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pvfc import budget
from pvfc.exceptions import FloatingBaseError, URDFNotFoundError, URDFParseError

_log = logging.getLogger(__name__)

#: largest URDF file read [bytes] (the bundled and catalog ones are < 1 MB)
MAX_URDF_BYTES = 32 << 20
_MOVING_TYPES = ("revolute", "continuous", "prismatic")
_FLOATING_TYPES = ("floating", "planar")
_ALL_TYPES = (*_MOVING_TYPES, "fixed", *_FLOATING_TYPES)


@dataclass(frozen=True)
class UrdfJoint:
    """One joint of a URDF, as written in the file (SI units, angle coordinates).

    Attributes:
        name: Joint name.
        type: URDF joint type (``revolute``, ``continuous``, ``prismatic``, ``fixed``, ...).
        parent: Parent link name.
        child: Child link name.
        lower: Lower position limit [rad] or [m]; ``-inf`` if none (continuous joints always).
        upper: Upper position limit [rad] or [m]; ``+inf`` if none.
        effort: Effort limit [N m] or [N]; ``None`` if the tag is missing.
        velocity: Velocity limit [rad/s] or [m/s]; ``None`` if the tag is missing.
        damping: Viscous friction coefficient of ``<dynamics damping>`` [N m s/rad]; 0 if absent.
        friction: Coulomb friction of ``<dynamics friction>`` [N m]; 0 if absent.
    """

    name: str
    type: str
    parent: str
    child: str
    lower: float
    upper: float
    effort: float | None
    velocity: float | None
    damping: float
    friction: float


@dataclass(frozen=True)
class UrdfInfo:
    """What pvfc reads from a URDF file besides the Pinocchio model.

    Attributes:
        path: Absolute path of the file.
        robot_name: The ``<robot name>`` attribute.
        root_link: Name of the one link without a parent.
        joints: Every joint by name, in file order.
        link_names: Every link name, in file order.
    """

    path: Path
    robot_name: str
    root_link: str
    joints: dict[str, UrdfJoint]
    link_names: tuple[str, ...]


def check_path(path: str | Path, what: str = "URDF file") -> Path:
    """Return ``path`` as an absolute :class:`~pathlib.Path` after checking that it exists.

    Args:
        path: File path.
        what: What the file is, for the error message.

    Raises:
        URDFNotFoundError: The file does not exist or is a directory.
    """
    p = Path(path).expanduser()
    if not p.is_file():
        reason = "is a directory, not a file" if p.is_dir() else "does not exist"
        raise URDFNotFoundError(
            f"{what} {str(path)!r} {reason} (resolved to {p.absolute()}); give the path of an "
            "existing .urdf file, or a catalog name (see `pvfc robots`)"
        )
    return p.resolve()


def check_package_dirs(package_dirs: Sequence[str | Path]) -> tuple[Path, ...]:
    """Return the mesh package directories as absolute paths after checking they exist.

    Args:
        package_dirs: Directories searched for ``package://`` mesh URIs (each is a folder that
            *contains* the package folder).

    Raises:
        URDFNotFoundError: One of them is not an existing directory.
    """
    if isinstance(package_dirs, str | Path):
        package_dirs = (package_dirs,)
    out = []
    for d in package_dirs:
        p = Path(d).expanduser()
        if not p.is_dir():
            raise URDFNotFoundError(
                f"mesh package directory {str(d)!r} is not an existing directory "
                f"(resolved to {p.absolute()}); package_dirs must list folders that contain the "
                "packages named in the URDF's package:// URIs"
            )
        out.append(p.resolve())
    return tuple(out)


def read_urdf(path: str | Path) -> UrdfInfo:
    """Read and validate a URDF file.

    Args:
        path: Path of the ``.urdf`` file.

    Returns:
        The file's joints (types, limits, dynamics) and links.

    Raises:
        URDFNotFoundError: The file does not exist.
        URDFParseError: Not well-formed XML, the root element is not ``<robot>``, ``yourdfpy``
            cannot read it, or the links do not form one tree.
        FloatingBaseError: A joint of type ``floating`` or ``planar``.
    """
    p = check_path(path)
    size = p.stat().st_size
    if size > MAX_URDF_BYTES:
        raise URDFParseError(
            f"URDF file {str(p)!r} has {size} bytes, more than the {MAX_URDF_BYTES} pvfc reads "
            "(a URDF is text; meshes are separate files)"
        )
    # yourdfpy's reader recovers silently from broken XML, so check well-formedness first.
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as exc:
        line, col = exc.position
        raise URDFParseError(
            f"URDF file {str(p)!r} is not well-formed XML: {exc} (line {line}, column {col}); "
            "fix the file or give another"
        ) from None
    if root.tag != "robot":
        raise URDFParseError(
            f"URDF file {str(p)!r} has root element <{root.tag}>; a URDF's root element must be "
            "<robot>"
        )
    joints_in_file = len(root.findall("joint"))
    if joints_in_file > budget.MAX_URDF_JOINTS:
        raise URDFParseError(
            f"URDF file {str(p)!r} has {joints_in_file} joints, more than the "
            f"{budget.MAX_URDF_JOINTS} pvfc loads (pvfc.budget: model building and the "
            "controllability checks grow with the joint count)"
        )
    check_inertials(root, str(p))
    import yourdfpy  # lazy: only needed when a file is loaded

    try:
        doc = yourdfpy.URDF.load(
            str(p),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises ValueError, TypeError, KeyError, ...
        raise URDFParseError(f"URDF file {str(p)!r} could not be read: {exc}") from None
    robot = doc.robot
    if not doc.validate():
        raise URDFParseError(
            f"URDF file {str(p)!r} is not a valid URDF: " + "; ".join(map(str, doc.errors))
        )
    links = tuple(link.name for link in robot.links)
    if not links:
        raise URDFParseError(f"URDF file {str(p)!r} has no <link>; a robot needs at least one")
    joints: dict[str, UrdfJoint] = {}
    children: set[str] = set()
    for j in robot.joints:
        if j.type not in _ALL_TYPES:
            raise URDFParseError(
                f"joint {j.name!r} in {str(p)!r} has type {j.type!r}; valid types: "
                + ", ".join(_ALL_TYPES)
            )
        if j.type in _FLOATING_TYPES:
            raise FloatingBaseError(
                f"joint {j.name!r} in {str(p)!r} is of type {j.type!r}: pvfc controls fixed-base "
                "arms only (joint types revolute, continuous, prismatic, fixed); make the base "
                "joint 'fixed' or remove it"
            )
        for end, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                raise URDFParseError(
                    f"joint {j.name!r} in {str(p)!r} names {end} link {link!r}, which is not "
                    f"defined; links: {', '.join(links)}"
                )
        if j.child in children:
            raise URDFParseError(f"link {j.child!r} in {str(p)!r} is the child of two joints")
        children.add(j.child)
        joints[j.name] = info = _joint_info(j)
        for what, value in (("<dynamics damping>", info.damping),
                            ("<dynamics friction>", info.friction),
                            ("<limit velocity>", info.velocity or 0.0),
                            ("<limit effort>", info.effort or 0.0)):
            if not (math.isfinite(value) and value >= 0.0):  # robot.friction_viscous's rule
                why = ("friction coefficients are finite and >= 0 (a negative one feeds energy "
                       "in)" if "dynamics" in what else "a limit is finite and >= 0 (0: none)")
                raise URDFParseError(f"joint {j.name!r} in {str(p)!r}: {what} is {value:g}; "
                                     f"{why}")
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise URDFParseError(
            f"URDF file {str(p)!r} must form one tree with one root link; roots found: "
            + (", ".join(roots) if roots else "none (the joints form a loop)")
        )
    return UrdfInfo(p, str(robot.name), roots[0], joints, links)


_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


def _strict_floats(text: str | None, count: int, where: str, what: str) -> list[float]:
    parts = (text or "").split()
    values = [float(v) for v in parts if _NUMBER.fullmatch(v)]
    if len(parts) != count or len(values) != count or not all(map(math.isfinite, values)):
        shown = text if text is None or len(text) <= 60 else text[:60] + "..."
        raise URDFParseError(
            f"{where}: {what} is {shown!r}; it must be {count} finite decimal number"
            f"{'s' if count > 1 else ''} (an inertial element that does not parse is refused, "
            "not read as 0)"
        )
    return values


def check_inertials(root: ET.Element, source: str) -> None:
    """Refuse any ``<inertial>`` whose values do not parse as finite numbers.

    URDF parsers read a garbled ``<mass value="nan"/>`` or a missing inertia as 0, which makes a
    different robot that runs silently; here every ``<inertial>`` of every ``<link>`` must have
    ``<mass value>`` (finite, >= 0 [kg]), ``<inertia ixx ixy ixz iyy iyz izz>`` (finite
    [kg m^2]) and, if present, an ``<origin>`` with 3 finite ``xyz`` [m] and ``rpy`` [rad].
    Physical validity (mass > 0 for a moving body, a positive-definite inertia) is checked on
    the built model by :func:`pvfc.robot.checks.check_controllable`.

    Raises:
        URDFParseError: naming the link, the element and the value.
    """
    for link in root.iter("link"):
        name = link.get("name", "?")
        for inertial in link.findall("inertial"):
            where = f"link {name!r} in {source!r}, <inertial>"
            mass = inertial.find("mass")
            if mass is None:
                raise URDFParseError(f"{where} has no <mass value=...>; add it or remove the "
                                     "<inertial> element")
            (m,) = _strict_floats(mass.get("value"), 1, where, "<mass value>")
            if m < 0:
                raise URDFParseError(f"{where}: <mass value> is {m:g} kg; a mass is >= 0")
            inertia = inertial.find("inertia")
            if inertia is None:
                raise URDFParseError(f"{where} has no <inertia ixx=... izz=...>; add it")
            for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                _strict_floats(inertia.get(key), 1, where, f"<inertia {key}>")
            origin = inertial.find("origin")
            if origin is not None:
                for key in ("xyz", "rpy"):
                    if origin.get(key) is not None:
                        _strict_floats(origin.get(key), 3, where, f"<origin {key}>")


def _float(value: object, default: float) -> float:
    if value is None:
        return default
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


def _joint_info(j: object) -> UrdfJoint:
    lim = getattr(j, "limit", None)
    dyn = getattr(j, "dynamics", None)
    lower, upper = -math.inf, math.inf
    effort = velocity = None
    if lim is not None:
        effort = _float(lim.effort, math.nan)
        velocity = _float(lim.velocity, math.nan)
        effort = None if math.isnan(effort) else effort
        velocity = None if math.isnan(velocity) else velocity
        if j.type in ("revolute", "prismatic"):
            lower = _float(lim.lower, -math.inf)
            upper = _float(lim.upper, math.inf)
    damping = _float(getattr(dyn, "damping", None), 0.0) if dyn is not None else 0.0
    friction = _float(getattr(dyn, "friction", None), 0.0) if dyn is not None else 0.0
    return UrdfJoint(
        name=j.name,
        type=j.type,
        parent=j.parent,
        child=j.child,
        lower=lower,
        upper=upper,
        effort=effort,
        velocity=velocity,
        damping=damping,
        friction=friction,
    )

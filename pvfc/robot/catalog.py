"""The robot catalog: the bundled paper arm and example-robot-data arms, with their defaults.

Each entry fixes what a URDF alone does not say: the end-effector frame, the joints to lock
(fingers), the default task coordinates, a reference posture away from singularities, and
values the URDF lacks (effort limits of the double pendulum, ...). Every arm is loaded with a
**fixed base**, even where example-robot-data's loader adds a free flyer (``so101``).

The example-robot-data files are located with its loader classes' attributes and
``getModelPath`` (no loader is instantiated: that would build the model with Pinocchio's
``RobotWrapper``, and for ``so101`` with a free-flyer root). Nothing is downloaded.
"""

from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from pvfc._resources import data_dir
from pvfc.exceptions import UnknownRobotError, URDFNotFoundError

_PI = math.pi


@dataclass(frozen=True)
class CatalogEntry:
    """One robot of the catalog and its defaults (all angles [rad], torques [N m]).

    Attributes:
        name: Catalog name.
        description: One line for ``pvfc robots``.
        dof: Number of controlled joints after locking (checked by the tests).
        ee_frame: Default end-effector frame.
        task: Default task (see :func:`pvfc.robot.parse_task`).
        q_ref: Reference posture (dof,), inside the limits, away from singularities of the
            default task.
        bundled_file: File name in the bundled ``robots/`` folder, or ``None``.
        erd_name: example-robot-data loader key, or ``None``.
        lock_joints: Joints locked out of the model (fingers).
        locked_positions: Their positions, aligned with ``lock_joints``.
        aliases: Other names accepted by :func:`pvfc.robot.load_robot`.
        extra_frame: ``(name, parent_frame, (x, y, z))``: a frame the URDF lacks, added at
            offset (x, y, z) [m] in the parent frame.
        effort_limit: Torque limits (dof,) that replace the URDF's, or ``None``.
        velocity_limit: Speed limits (dof,) [rad/s] that replace the URDF's, or ``None``.
        unlimited_positions: If True, the URDF's position limits are replaced by +-inf.
        source: Where the model comes from.
    """

    name: str
    description: str
    dof: int
    ee_frame: str
    task: str
    q_ref: tuple[float, ...]
    bundled_file: str | None = None
    erd_name: str | None = None
    lock_joints: tuple[str, ...] = ()
    locked_positions: tuple[float, ...] = ()
    aliases: tuple[str, ...] = ()
    extra_frame: tuple[str, str, tuple[float, float, float]] | None = None
    effort_limit: tuple[float, ...] | None = None
    velocity_limit: tuple[float, ...] | None = None
    unlimited_positions: bool = False
    source: str = ""

    def locate(self) -> tuple[Path, tuple[Path, ...]]:
        """Return the URDF path and the mesh package directories of this entry.

        Raises:
            URDFNotFoundError: The file is not installed.
        """
        if self.bundled_file is not None:
            path = data_dir("robots") / self.bundled_file
            if not path.is_file():
                raise URDFNotFoundError(
                    f"bundled URDF {self.bundled_file!r} of catalog robot {self.name!r} is missing "
                    f"from {path.parent}; reinstall pvfc"
                )
            return path, ()
        return _erd_locate(self.name, self.erd_name or self.name)


def _erd_locate(name: str, key: str) -> tuple[Path, tuple[Path, ...]]:
    try:
        from example_robot_data.robots_loader import ROBOTS, getModelPath
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise URDFNotFoundError(
            f"catalog robot {name!r} needs the package example-robot-data: {exc}"
        ) from None
    loader = ROBOTS[key]
    sub = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    try:
        root = Path(getModelPath(sub))
    except OSError:
        raise URDFNotFoundError(
            f"the URDF {sub!r} of catalog robot {name!r} is not installed with "
            "example-robot-data; install example-robot-data (>= 4.1)"
        ) from None
    # example-robot-data's meshes are package://example-robot-data/robots/...; the package
    # folder "example-robot-data" lives two levels above the robots folder (share/).
    return (root / sub).resolve(), ((root / ".." / "..").resolve(),)


_ERD = "example-robot-data"

CATALOG: dict[str, CatalogEntry] = {
    e.name: e
    for e in (
        CatalogEntry(
            name="paper_2link",
            description="the paper's 2-link direct-drive arm (Appendix B), plane x-z",
            dof=2,
            ee_frame="tip",
            task="xz",
            # the tip at the centre (0.26, 0) m of the paper's circle, elbow at 120 deg
            q_ref=(_PI / 6, 2 * _PI / 3),
            bundled_file="paper_2link.urdf",
            aliases=("paper",),
            source="bundled robots/paper_2link.urdf (paper Appendix B; see robots/README.md)",
        ),
        CatalogEntry(
            name="panda",
            description="Franka Emika Panda, 7 DOF, fingers locked",
            dof=7,
            ee_frame="panda_hand_tcp",
            task="xyz",
            # example-robot-data's SRDF "default" posture
            q_ref=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
            erd_name="panda",
            lock_joints=("panda_finger_joint1", "panda_finger_joint2"),
            locked_positions=(0.02, 0.02),
            source=f"{_ERD}: panda_description/urdf/panda.urdf",
        ),
        CatalogEntry(
            name="ur5",
            description="Universal Robots UR5, 6 DOF",
            dof=6,
            ee_frame="tool0",
            task="xyz",
            q_ref=(0.0, -1.2, 1.5, -1.9, -_PI / 2, 0.0),
            erd_name="ur5",
            source=f"{_ERD}: ur_description/urdf/ur5_robot.urdf",
        ),
        CatalogEntry(
            name="xarm7",
            description="UFactory xArm7, 7 DOF (URDF damping and friction)",
            dof=7,
            ee_frame="link_eef",
            task="xyz",
            q_ref=(0.0, -0.3, 0.0, 1.2, 0.0, 1.5, 0.0),
            erd_name="xarm7",
            source=f"{_ERD}: xarm_description/urdf/xarm7.urdf",
        ),
        CatalogEntry(
            name="z1",
            description="Unitree Z1, 6 DOF, gripper locked",
            dof=6,
            ee_frame="gripperStator",
            task="xyz",
            q_ref=(0.0, 1.3, -1.2, -0.3, 0.2, 0.3),
            erd_name="z1",
            lock_joints=("jointGripper",),
            locked_positions=(0.0,),
            source=f"{_ERD}: z1_description/urdf/z1.urdf",
        ),
        CatalogEntry(
            name="kinova",
            description="Kinova Jaco j2s6s200, 6 DOF (3 continuous joints: nq = 9)",
            dof=6,
            ee_frame="j2s6s200_end_effector",
            task="xyz",
            q_ref=(0.0, 3.6, 1.3, 0.3, 1.6, 0.2),
            erd_name="kinova",
            source=f"{_ERD}: kinova_description/robots/kinova.urdf",
        ),
        CatalogEntry(
            name="so101",
            description="SO-ARM101, 5 DOF, gripper locked, fixed base",
            dof=5,
            ee_frame="gripper_frame_link",
            task="xyz",
            q_ref=(0.2, -0.6, 0.7, 0.6, 0.0),
            erd_name="so101",
            lock_joints=("gripper",),
            locked_positions=(0.0,),
            source=f"{_ERD}: so_arm_description/urdf/so101.urdf (loaded without free flyer)",
        ),
        CatalogEntry(
            name="double_pendulum",
            description="double pendulum, 2 DOF, plane y-z; tip frame added, limits supplied",
            dof=2,
            ee_frame="tip",
            task="yz",
            q_ref=(0.5, 1.0),
            erd_name="double_pendulum",
            # link2.stl reaches z = 0.22 m in link2's frame: the tip of the pendulum
            extra_frame=("tip", "link2", (0.0, 0.0, 0.22)),
            # the URDF has zero effort, velocity and position limits (placeholders):
            # ~3x the largest static gravity torque (0.75 and 0.33 N m), a chosen speed limit,
            # and unlimited rotation
            effort_limit=(2.5, 1.0),
            velocity_limit=(10.0, 10.0),
            unlimited_positions=True,
            source=f"{_ERD}: double_pendulum_description/urdf/double_pendulum.urdf",
        ),
    )
}

_ALIASES: dict[str, str] = {a: e.name for e in CATALOG.values() for a in e.aliases}


class CatalogInfo(NamedTuple):
    """What ``pvfc robots`` prints for one catalog entry.

    Attributes:
        name: Catalog name.
        aliases: Other accepted names.
        dof: Controlled joints n.
        ee_frame: Default end-effector frame.
        task: Default task (e.g. ``"xz"``, ``"xyz"``).
        source: Where the model comes from.
        description: One line.
    """

    name: str
    aliases: tuple[str, ...]
    dof: int
    ee_frame: str
    task: str
    source: str
    description: str

    def get(self, key: str, default: object = None) -> object:
        """Mapping-style read of a field (``info.get("dof")``), for table printers."""
        return getattr(self, key, default) if key in self._fields else default


def catalog_names(include_aliases: bool = False) -> tuple[str, ...]:
    """Names of the catalog robots, in catalog order (aliases appended if asked)."""
    names = tuple(CATALOG)
    return names + tuple(_ALIASES) if include_aliases else names


def describe_catalog() -> tuple[CatalogInfo, ...]:
    """One :class:`CatalogInfo` per catalog robot (no model is loaded)."""
    return tuple(
        CatalogInfo(e.name, e.aliases, e.dof, e.ee_frame, e.task, e.source, e.description)
        for e in CATALOG.values()
    )


def get_entry(name: str) -> CatalogEntry:
    """Return the catalog entry of ``name`` (a catalog name or alias, case-insensitive).

    Raises:
        UnknownRobotError: ``name`` is not in the catalog; the message lists the catalog.
    """
    if not isinstance(name, str):
        raise UnknownRobotError(
            f"robot name must be a string, got {name!r}; catalog: {', '.join(catalog_names())}"
        )
    key = name.strip().lower()
    key = _ALIASES.get(key, key)
    if key in CATALOG:
        return CATALOG[key]
    close = difflib.get_close_matches(key, catalog_names(include_aliases=True), n=3)
    hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
    raise UnknownRobotError(
        f"unknown robot {name!r}{hint} catalog: {', '.join(catalog_names())}"
        f" (aliases: {', '.join(f'{a}={t}' for a, t in _ALIASES.items())}); "
        "or load any fixed-base arm with urdf=PATH, package_dirs=..., ee_frame=..."
    )

"""Loading a :class:`~pvfc.robot.model.Robot` from the catalog or from any fixed-base URDF."""

from __future__ import annotations

import difflib
import logging
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pvfc._warnings import captured_stderr
from pvfc.exceptions import (
    NonFiniteInputError,
    RobotError,
    ShapeError,
    TaskSpecError,
    UnknownFrameError,
    UnknownJointError,
    UnknownRobotError,
    URDFParseError,
)
from pvfc.robot.catalog import CatalogEntry, catalog_names, get_entry
from pvfc.robot.checks import check_controllable, first_outside
from pvfc.robot.inertia import check_link_inertias
from pvfc.robot.model import ConfigMap, Robot
from pvfc.robot.task import POSITION_AXES, TaskSpec, parse_task
from pvfc.robot.urdf import UrdfInfo, check_package_dirs, read_urdf

_log = logging.getLogger(__name__)

#: a URDF's <robot name> becomes the robot's name when it matches (else the file's stem)
_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._ -]{0,63}")
_RANK_TOL = 1e-9  # smallest singular value [m/rad] below which J is taken as rank deficient
_RANK_SAMPLES = 8  # random postures (plus q_ref) tried before calling a task impossible


def load_robot(
    name: str | None = None,
    *,
    urdf: str | Path | None = None,
    package_dirs: Sequence[str | Path] | str | Path = (),
    ee_frame: str | None = None,
    task: str | Sequence[str] | TaskSpec | None = None,
    lock_joints: Sequence[str] | None = None,
    locked_positions: Mapping[str, float] | Sequence[float] | None = None,
    friction_viscous: float | Sequence[float] | None = None,
    friction_coulomb: float | Sequence[float] | None = None,
    q_ref: Sequence[float] | None = None,
    repair_inertia: bool = False,
    armature: float | Sequence[float] | None = None,
    dynamics: str | Path | None = None,
) -> Robot:
    """Load a fixed-base arm into Pinocchio, by catalog name or from a URDF file.

    With ``name`` only, the catalog entry gives every default (``pvfc robots`` lists them);
    every keyword overrides its default. With ``urdf``, the catalog is not consulted and
    ``name`` is only the robot's label (default: the URDF's ``<robot name>`` when it is a plain
    name, else the file's stem).

    Args:
        name: Catalog name (``paper_2link`` alias ``paper``, ``panda``, ``ur5``, ``xarm7``,
            ``z1``, ``kinova``, ``so101``, ``double_pendulum``), case-insensitive.
        urdf: Path of a URDF file of any fixed-base arm (revolute, continuous, prismatic and
            fixed joints).
        package_dirs: Folders searched for ``package://`` meshes (each *contains* a package
            folder); appended to the catalog's for a catalog robot. Only the visual model
            needs them.
        ee_frame: End-effector frame name. Default: the catalog's; for a URDF,
            :func:`automatic_tip` (a tool / tcp / ee / grasp frame on the last moving joint,
            never a gripper finger).
        task: Task coordinates: ``"pose"`` or world position axes such as ``"xz"``, ``"xyz"``
            (see :func:`pvfc.robot.parse_task`). Default: the catalog's; for a URDF the two
            world axes most perpendicular to the joint axes when they are all parallel (a
            planar arm, :func:`planar_task`), else ``"xyz"`` if n >= 3, else the n world axes
            along which the end effector moves most.
        lock_joints: Joint names to lock (removed from the model with
            ``pinocchio.buildReducedModel``); replaces the catalog's list (``[]`` locks none).
            Default: the catalog's; for a URDF the gripper joints (:func:`gripper_joints`),
            with a warning naming them.
        locked_positions: Positions [rad] / [m] of the locked joints: a mapping name ->
            value, or a sequence aligned with ``lock_joints``. Default: the catalog's, else 0
            clipped into the joint's limits.
        friction_viscous: Viscous friction F_v [N m s/rad]: a scalar for every joint or a
            sequence (n,). Default: the URDF's ``<dynamics damping>`` (0 where absent).
        friction_coulomb: Coulomb friction F_c [N m]: scalar or (n,). Default: 0 (the paper's
            model (2) has viscous friction only; the URDF's ``<dynamics friction>`` is not
            applied by default: docs/dynamics.md).
        q_ref: Reference posture (n,) [rad]. Default: the catalog's; for a URDF the middle of
            each finite joint range (0 where unlimited).
        repair_inertia: Drop the inertia of massless links and move impossible inertias to
            the nearest physical ones (:mod:`pvfc.robot.inertia`) instead of refusing them;
            each change is logged and kept in ``robot.inertia_repairs``.
        armature: Rotor inertia reflected at each joint, I_a [kg m^2] ([kg] for prismatic):
            scalar or (n,), finite and >= 0; Pinocchio's ``model.armature`` (added to M's
            diagonal by ``crba``, honoured by ``rnea`` and ``aba`` alike). Default: 0.
        dynamics: a ``dynamics.yaml`` written by ``pvfc identify``
            (:mod:`pvfc.identify.dynfile`): its armature, friction and link inertias replace the
            URDF's; ``friction_viscous``, ``friction_coulomb`` and ``armature`` given here win
            over the file's.

    Returns:
        The robot.

    Raises:
        UnknownRobotError: ``name`` not in the catalog (and no ``urdf``), or neither given.
        URDFNotFoundError: The URDF file or a package directory does not exist.
        URDFParseError: The file is not well-formed XML or not a valid URDF.
        FloatingBaseError: The URDF has a floating or planar joint.
        UnknownFrameError: ``ee_frame`` is not a frame of the model.
        UnknownJointError: A joint of ``lock_joints``/``locked_positions`` does not exist.
        TaskSpecError: Unknown or repeated task axes, m > n, or a task the end effector cannot
            follow (J rank deficient at every posture tried).
        ShapeError: An array override of the wrong length.
        NonFiniteInputError: A NaN or infinite override.
        RobotError: Other invalid overrides (negative friction, q_ref outside the limits).
        DynamicsFileError: a ``dynamics`` file that cannot be read or does not fit the robot.
    """
    load_args: dict[str, Any] = {
        "name": name,
        "urdf": urdf,
        "package_dirs": package_dirs,
        "ee_frame": ee_frame,
        "task": task,
        "lock_joints": lock_joints,
        "locked_positions": locked_positions,
        "friction_viscous": friction_viscous,
        "friction_coulomb": friction_coulomb,
        "q_ref": q_ref,
        "repair_inertia": repair_inertia,
        "armature": armature,
        "dynamics": dynamics,
    }
    entry: CatalogEntry | None = None
    if urdf is None:
        if name is None:
            raise UnknownRobotError(
                "no robot given: pass a catalog name ("
                + ", ".join(catalog_names())
                + ") or urdf=PATH"
            )
        entry = get_entry(name)
        urdf_path, default_dirs = entry.locate()
        label = entry.name
    else:
        urdf_path, default_dirs = Path(urdf), ()
        label = name if name is not None else Path(urdf).stem
    info = read_urdf(urdf_path)
    if urdf is not None and name is None and _NAME_RE.fullmatch(info.robot_name or ""):
        label = info.robot_name  # the URDF's <robot name>, when it is a plain name
    dirs = check_package_dirs((*default_dirs, *_as_paths(package_dirs)))

    root = ET.parse(info.path).getroot()  # read_urdf checked its size and form
    repairs = check_link_inertias(root, label, bool(repair_inertia))
    for rep in repairs:
        _log.warning("%s: repair_inertia: link %r: %s; %s", label, rep.link, rep.problem,
                     rep.change)
    repaired_text = ET.tostring(root, encoding="unicode") if repairs else None
    full = _build_model(info, repaired_text)
    ConfigMap(full, label)  # rejects free-flyer / planar / unsupported joints early
    if entry is not None and entry.extra_frame is not None:
        _add_frame(full, *entry.extra_frame)

    # -- locking -----------------------------------------------------------------------------
    auto_locked: tuple[str, ...] = ()
    if lock_joints is None and entry is None:
        auto_locked = gripper_joints(info)
        if auto_locked:
            _log.warning(
                "%s: gripper joints %s locked at their default positions (the arm is "
                "controlled without them; lock_joints: [] keeps them)",
                label, ", ".join(auto_locked),
            )
    locks = (
        tuple(entry.lock_joints if entry is not None else auto_locked)
        if lock_joints is None
        else (_names(lock_joints, "lock_joints"))
    )
    lock_values = _lock_values(
        full,
        info,
        label,
        locks,
        locked_positions,
        entry.locked_positions if (entry is not None and lock_joints is None) else None,
    )
    lock_ids = [int(full.getJointId(j)) for j in locks]
    q_lock = ConfigMap(full, label).to_config(lock_values)
    model = pin.buildReducedModel(full, lock_ids, q_lock) if lock_ids else full
    n = int(model.nv)
    if n == 0:
        raise RobotError(f"robot {label!r} has no moving joint left after locking {list(locks)}")
    joint_names = tuple(model.names[j] for j in range(1, model.njoints))

    # -- end-effector frame ------------------------------------------------------------------
    if ee_frame is None:
        ee_frame = entry.ee_frame if entry is not None else automatic_tip(model, info)
    fid = find_frame(model, ee_frame, label)

    # -- limits and friction (angle coordinates) ---------------------------------------------
    lower, upper, effort, velocity, damping, coulomb = _joint_arrays(info, joint_names, label,
                                                                      entry)
    # the catalog's per-joint values are aligned with its default (reduced) joint list; match
    # them by joint name, since lock_joints may have changed which joints are controlled
    entry_joints = tuple(j for j in full.names[1:] if j not in entry.lock_joints) if entry else ()
    if entry is not None and entry.effort_limit is not None:
        effort = _by_name(entry.effort_limit, entry_joints, joint_names, effort)
    if entry is not None and entry.velocity_limit is not None:
        velocity = _by_name(entry.velocity_limit, entry_joints, joint_names, velocity)
    if entry is not None and entry.unlimited_positions:
        lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    F_v = (
        damping
        if friction_viscous is None
        else _per_joint(friction_viscous, n, "friction_viscous", "[N m s/rad]", joint_names)
    )
    # the URDF's <dynamics friction> (``coulomb``) is parsed but not applied by default: the
    # automatic gains must stand above it (issue 28, item 4), which the light joints of hextilt,
    # TIAGo and TALOS's arm cannot at 1 kHz (docs/dynamics.md); give friction_coulomb to use it
    del coulomb
    F_c = (
        np.zeros(n)
        if friction_coulomb is None
        else _per_joint(friction_coulomb, n, "friction_coulomb", "[N m]", joint_names)
    )

    if armature is not None:
        model.armature[:] = _per_joint(armature, n, "armature", "[kg m^2]", joint_names,
                                       "an armature (rotor inertia)")

    # -- reference posture -------------------------------------------------------------------
    if q_ref is None:
        # middle of each finite range (0 where unlimited), then the catalog's posture by name
        finite = np.isfinite(lower) & np.isfinite(upper)
        qr = np.zeros(n)
        qr[finite] = 0.5 * (lower[finite] + upper[finite])
        qr = np.clip(qr, lower, upper)
        if entry is not None:
            qr = _by_name(entry.q_ref, entry_joints, joint_names, qr)
    else:
        qr = _vector(q_ref, n, "q_ref", "[rad]")
    i = first_outside(qr, lower, upper)
    if i is not None:
        raise RobotError(
            f"q_ref[{i}] (joint {joint_names[i]!r}) = {qr[i]:.6g} rad is outside its limits "
            f"[{lower[i]:.6g}, {upper[i]:.6g}]; give a reference posture within the limits"
        )

    # -- the controllable-model check (DESIGN.md): valid bodies, M(q_ref) positive definite --
    check_controllable(model, ConfigMap(model, label).to_config(qr), label=label)

    # -- task --------------------------------------------------------------------------------
    if task is None:
        task = entry.task if entry is not None else _default_task(model, fid, n, qr, lower, upper)
    spec = parse_task(task, n)
    _check_task_rank(model, fid, spec, qr, lower, upper, label)

    def build_visual() -> pin.GeometryModel:
        with captured_stderr(_log, f"Pinocchio's mesh loader on {info.path.name}"):
            # a mesh path relative to the URDF's folder (meshes/link_0.obj) is found there
            geom = pin.buildGeomFromUrdf(
                full, str(info.path), pin.GeometryType.VISUAL,
                package_dirs=[str(d) for d in dirs] + [str(info.path.parent)],
            )
        if lock_ids:
            _, geom = pin.buildReducedModel(full, geom, lock_ids, q_lock)
        for obj in geom.geometryObjects:
            p = Path(obj.meshPath)
            if p.is_file():
                obj.meshPath = str(p.resolve())
        return geom

    robot = Robot(
        name=label,
        model=model,
        ee_frame=ee_frame,
        ee_frame_id=fid,
        task=spec,
        urdf_path=info.path,
        package_dirs=dirs,
        locked_joints=locks,
        F_v=F_v,
        F_c=F_c,
        effort_limit=effort,
        velocity_limit=velocity,
        position_lower=lower,
        position_upper=upper,
        q_ref=qr,
        source=entry.source if entry is not None else f"urdf: {info.path}",
        visual_builder=build_visual,
        load_args=load_args,
        rebuild=_rebuild,
        inertia_repairs=tuple(repairs),
        urdf_text=repaired_text,
    )
    if dynamics is not None:
        from pvfc.identify.dynfile import apply_dynamics, read_dynamics

        robot = apply_dynamics(robot, read_dynamics(dynamics, robot),
                               keep_viscous=friction_viscous is not None,
                               keep_coulomb=friction_coulomb is not None,
                               keep_armature=armature is not None)
    return robot


def _rebuild(kwargs: dict[str, Any]) -> Robot:
    """Unpickle a :class:`Robot` by loading it again with the same arguments."""
    return load_robot(**kwargs)


# ---------------------------------------------------------------------------------------------
def find_frame(model: pin.Model, name: str, robot: str = "robot") -> int:
    """Index of frame ``name`` in ``model.frames`` (a body or operational frame preferred).

    Raises:
        UnknownFrameError: No such frame; the message lists close matches and body frames.
    """
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if ids:
        preferred = [
            i for i in ids if model.frames[i].type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
        ]
        return (preferred or ids)[0]
    names = [f.name for f in model.frames]
    bodies = [
        f.name for f in model.frames if f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
    ]
    close = difflib.get_close_matches(str(name), names, n=5, cutoff=0.4)
    hint = f"close matches: {', '.join(close)}; " if close else ""
    shown = bodies[-12:]
    raise UnknownFrameError(
        f"frame {name!r} is not in robot {robot!r}; {hint}valid body frames"
        f"{' (last 12)' if len(bodies) > 12 else ''}: {', '.join(shown)}"
    )


def _build_model(info: UrdfInfo, text: str | None = None) -> pin.Model:
    lines: list[str] = []
    try:
        with captured_stderr(_log, f"Pinocchio's URDF parser on {info.path.name}") as lines:
            if text is not None:
                return pin.buildModelFromXML(text)
            return pin.buildModelFromUrdf(str(info.path))
    except (ValueError, RuntimeError) as exc:
        why = "; ".join(x for x in lines if not x.startswith("at line"))[:300]
        raise URDFParseError(
            f"Pinocchio could not build a model from {str(info.path)!r}: "
            + (f"{why} ({exc})" if why else str(exc))
        ) from None


def _add_frame(model: pin.Model, name: str, parent: str, xyz: tuple[float, float, float]) -> None:
    pid = find_frame(model, parent)
    pf = model.frames[pid]
    placement = pf.placement * pin.SE3(np.eye(3), np.asarray(xyz, dtype=float))
    model.addFrame(pin.Frame(name, pf.parentJoint, pid, placement, pin.FrameType.OP_FRAME))


#: a joint or link whose name contains one of these belongs to a gripper (case-insensitive)
GRIPPER_WORDS = ("finger", "gripper", "jaw", "claw", "knuckle")
#: frame names preferred as the automatic tip, in order (substrings, case-insensitive)
TIP_WORDS = ("tcp", "tool", "grasp", "ee", "end_effector", "endeffector", "flange")


def _subtree_links(info: UrdfInfo, link: str) -> set[str]:
    out, todo = set(), [link]
    while todo:
        lk = todo.pop()
        out.add(lk)
        todo += [j.child for j in info.joints.values() if j.parent == lk]
    return out


def gripper_joints(info: UrdfInfo) -> tuple[str, ...]:
    """The moving joints of a gripper, locked automatically for a URDF (``lock_joints`` unset).

    A moving joint is a gripper joint when its subtree holds no other moving joint (a finger
    is a leaf) and either its name or its child link's name contains one of
    :data:`GRIPPER_WORDS`, or it is prismatic with a prismatic leaf sibling (two fingers on
    one hand). The joints of the arm itself are never leaves of this kind with a sibling.
    """
    moving = {n: j for n, j in info.joints.items() if j.type != "fixed"}
    below: dict[str, bool] = {}
    for n, j in moving.items():
        sub = _subtree_links(info, j.child)
        below[n] = any(m.parent in sub for k, m in moving.items() if k != n)
    leaves = {n for n in moving if not below[n]}
    out = []
    for n in leaves:
        j = moving[n]
        named = any(w in n.lower() or w in j.child.lower() for w in GRIPPER_WORDS)
        twin = j.type == "prismatic" and any(
            k != n and moving[k].type == "prismatic" and
            _hand_of(info, moving[k].parent) == _hand_of(info, j.parent) for k in leaves)
        if named or twin:
            out.append(n)
    # keep the arm: never lock every moving joint
    if len(out) == len(moving):
        return ()
    return tuple(n for n in info.joints if n in out)


def _hand_of(info: UrdfInfo, link: str) -> str:
    """The link's nearest ancestor reached through a moving joint (fixed joints collapsed)."""
    parents = {j.child: j for j in info.joints.values()}
    while link in parents and parents[link].type == "fixed":
        link = parents[link].parent
    return link


def automatic_tip(model: pin.Model, info: UrdfInfo) -> str:
    """The automatic end-effector frame of a URDF arm (after locking).

    Among the body and operational frames on the last moving joint, frames of gripper links
    (the subtrees of :func:`gripper_joints`, or names with :data:`GRIPPER_WORDS`) are skipped;
    a frame whose name contains one of :data:`TIP_WORDS` is preferred (the first word in that
    order, then the deepest frame); otherwise the deepest remaining body frame.
    """
    skip: set[str] = set()
    for n in gripper_joints(info):
        skip |= _subtree_links(info, info.joints[n].child)
    last = model.njoints - 1
    cands = [
        (i, f) for i, f in enumerate(model.frames)
        if f.parentJoint == last and f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
        and f.name not in skip and not any(w in f.name.lower() for w in GRIPPER_WORDS)
    ]
    if not cands:
        return _last_body_frame(model)

    def depth(i: int) -> int:
        d = 0
        while model.frames[i].parentFrame != i and model.frames[i].parentJoint == last:
            i = int(model.frames[i].parentFrame)
            d += 1
        return d

    def has(name: str, word: str) -> bool:  # "ee" as a whole token: not "knee", "wheel"
        low = name.lower()
        return word in re.split(r"[^a-z0-9]+", low) if word == "ee" else word in low

    for word in TIP_WORDS:
        named = [(i, f) for i, f in cands if has(f.name, word)]
        if named:
            return max(named, key=lambda c: (depth(c[0]), c[0]))[1].name
    bodies = [(i, f) for i, f in cands if f.type == pin.FrameType.BODY] or cands
    return max(bodies, key=lambda c: (depth(c[0]), c[0]))[1].name


def _last_body_frame(model: pin.Model) -> str:
    bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    return bodies[-1] if bodies else model.frames[-1].name


def _as_paths(dirs: Sequence[str | Path] | str | Path) -> tuple[str | Path, ...]:
    if isinstance(dirs, str | Path):
        return (dirs,)
    return tuple(dirs)


def _names(x: Sequence[str], what: str) -> tuple[str, ...]:
    if isinstance(x, str):
        return (x,)
    out = tuple(x)
    if not all(isinstance(s, str) for s in out):
        raise UnknownJointError(f"{what} must be joint names (strings), got {list(out)!r}")
    return out


def _moving_joints(info: UrdfInfo) -> list[str]:
    return [j.name for j in info.joints.values() if j.type != "fixed"]


def _unknown_joint(label: str, joint: str, info: UrdfInfo, what: str) -> UnknownJointError:
    moving = _moving_joints(info)
    if joint in info.joints:
        return UnknownJointError(
            f"{what}: joint {joint!r} of {label!r} is a fixed joint and cannot be locked; "
            f"moving joints: {', '.join(moving)}"
        )
    close = difflib.get_close_matches(joint, moving, n=3, cutoff=0.4)
    hint = f"did you mean {', '.join(map(repr, close))}? " if close else ""
    return UnknownJointError(
        f"{what}: robot {label!r} has no joint {joint!r}; {hint}moving joints: {', '.join(moving)}"
    )


def _lock_values(
    full: pin.Model,
    info: UrdfInfo,
    label: str,
    locks: tuple[str, ...],
    given: Mapping[str, float] | Sequence[float] | None,
    default: Sequence[float] | None,
) -> np.ndarray:
    """Angles (full nv,) with the locked joints' positions set (others 0)."""
    for j in locks:
        if j not in info.joints or info.joints[j].type == "fixed" or not full.existJointName(j):
            raise _unknown_joint(label, j, info, "lock_joints")
    if len(set(locks)) != len(locks):
        raise UnknownJointError(f"lock_joints lists a joint twice: {list(locks)}")
    values: dict[str, float] = {}
    if default is not None:
        values.update(zip(locks, default, strict=True))
    if given is not None:
        if isinstance(given, Mapping):
            for j, v in given.items():
                if j not in locks:
                    if j in info.joints and info.joints[j].type != "fixed":
                        raise UnknownJointError(
                            f"locked_positions names joint {j!r}, which is not locked; locked "
                            f"joints: {', '.join(locks) or '(none)'}"
                        )
                    raise _unknown_joint(label, j, info, "locked_positions")
                values[j] = v
        else:
            seq = np.asarray(given, dtype=float).reshape(-1)
            if seq.shape != (len(locks),):
                raise ShapeError(
                    f"locked_positions must have one value per locked joint ({len(locks)}: "
                    f"{', '.join(locks)}), got {seq.size}"
                )
            values.update(zip(locks, seq.tolist(), strict=True))
    out = np.zeros(full.nv)
    for j in locks:
        ji = info.joints[j]
        v = float(values.get(j, min(max(0.0, ji.lower), ji.upper)))
        if not math.isfinite(v):
            raise NonFiniteInputError(f"locked position of joint {j!r} is {v}; give a finite value")
        out[full.joints[full.getJointId(j)].idx_v] = v
    return out


def _joint_arrays(
    info: UrdfInfo, joint_names: tuple[str, ...], label: str, entry: CatalogEntry | None
) -> tuple[np.ndarray, ...]:
    n = len(joint_names)
    lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    effort, velocity, damping = np.full(n, np.inf), np.full(n, np.inf), np.zeros(n)
    coulomb = np.zeros(n)
    for i, jn in enumerate(joint_names):
        ji = info.joints[jn]
        where = f"{label}: joint {jn!r}"
        # a user's URDF is refused; a catalog model (a file pvfc does not own, e.g. from
        # example-robot-data, whose double pendulum has velocity="0") keeps the old reading
        if entry is None and ji.lower > ji.upper:
            raise URDFParseError(f"{where}: <limit lower> {ji.lower:g} is above upper "
                                 f"{ji.upper:g}; swap them (equal limits: unlimited)")
        if ji.velocity == 0.0:  # many published URDFs (e.g. example-robot-data's) write 0
            _log.warning("%s: joint %r has <limit velocity=\"0\">: read as no speed limit",
                         label, jn)
        if ji.lower < ji.upper:
            lower[i], upper[i] = ji.lower, ji.upper
        elif ji.type in ("revolute", "prismatic") and not (entry and entry.unlimited_positions):
            _log.warning(
                "%s: joint %r has position limits [%g, %g]; treated as unlimited",
                label,
                jn,
                ji.lower,
                ji.upper,
            )
        if ji.effort is not None and ji.effort > 0:
            effort[i] = ji.effort
        elif not (entry and entry.effort_limit):
            _log.warning("%s: joint %r has no effort limit; treated as unlimited", label, jn)
        if ji.velocity is not None and ji.velocity > 0:
            velocity[i] = ji.velocity
        damping[i] = max(ji.damping, 0.0)
        coulomb[i] = max(ji.friction, 0.0)
    return lower, upper, effort, velocity, damping, coulomb


def _by_name(
    values: Sequence[float],
    value_joints: tuple[str, ...],
    joint_names: tuple[str, ...],
    fallback: np.ndarray,
) -> np.ndarray:
    """Per-joint values given for ``value_joints``, placed on ``joint_names`` (else fallback)."""
    table = dict(zip(value_joints, values, strict=True))
    return np.array([table.get(j, f) for j, f in zip(joint_names, fallback, strict=True)], float)


def _vector(x: Any, n: int, name: str, unit: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (n,):
        raise ShapeError(f"{name} must have shape ({n},) {unit}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteInputError(f"{name} must be finite {unit}, got {arr.tolist()}")
    return arr


def _per_joint(x: Any, n: int, name: str, unit: str, joint_names: tuple[str, ...],
               what: str = "friction coefficients") -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{name} must be a number or {n} numbers {unit}; got "
                         f"{str(x)[:60]!r}") from None
    arr = np.full(n, float(arr)) if arr.ndim == 0 else _vector(arr, n, name, unit)
    if not np.all(np.isfinite(arr)):
        raise NonFiniteInputError(f"{name} must be finite {unit}, got {arr.tolist()}")
    if np.any(arr < 0):
        i = int(np.flatnonzero(arr < 0)[0])
        raise RobotError(
            f"{name}[{i}] (joint {joint_names[i]!r}) = {arr[i]:g} {unit} is negative; "
            f"{what} must be >= 0"
        )
    return arr


def _samples(q_ref: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> list[np.ndarray]:
    rng = np.random.default_rng(12345)
    lo = np.where(np.isfinite(lower), lower, -math.pi)
    hi = np.where(np.isfinite(upper), upper, math.pi)
    return [q_ref] + [rng.uniform(lo, hi) for _ in range(_RANK_SAMPLES)]


def _linear_jacobians(model: pin.Model, fid: int, qs: list[np.ndarray]) -> list[np.ndarray]:
    data = model.createData()
    cmap = ConfigMap(model)
    return [
        pin.computeFrameJacobian(
            model, data, cmap.to_config(q), fid, pin.LOCAL_WORLD_ALIGNED
        ).reshape(6, model.nv)
        for q in qs
    ]


def _default_task(
    model: pin.Model, fid: int, n: int, q_ref: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> str:
    if n >= 3:
        return planar_task(model) or "xyz"
    Js = _linear_jacobians(model, fid, _samples(q_ref, lower, upper))
    motion = np.mean([np.linalg.norm(J[:3], axis=1) for J in Js], axis=0)
    best = sorted(np.argsort(-motion)[:n])
    return "".join(POSITION_AXES[i] for i in best)


def planar_task(model: pin.Model) -> str | None:
    """The task of a planar arm: the two world axes most perpendicular to its joint axes.

    A planar arm has every joint axis parallel (revolute: the rotation axis, prismatic: the
    sliding direction then lies in the plane, so only revolute arms qualify here), in the
    world frame at the neutral posture, the rule :mod:`pvfc.robot.arms` applies to
    example-robot-data. Returns None for any other arm.
    """
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    axes = []
    for j in range(1, model.njoints):
        J = np.asarray(pin.getJointJacobian(model, data, j, pin.WORLD))
        for k in range(model.joints[j].nv):
            w = J[3:, model.joints[j].idx_v + k]
            if np.linalg.norm(w) < 1e-9:
                return None  # a prismatic joint
            axes.append(w / np.linalg.norm(w))
    A = np.array(axes)
    if len(A) < 2 or not np.all(np.abs(np.abs(A @ A[0]) - 1.0) < 1e-6):
        return None
    keep = sorted(np.argsort(np.abs(A[0]))[:2])
    return "".join(POSITION_AXES[i] for i in keep)


def _check_task_rank(
    model: pin.Model,
    fid: int,
    spec: TaskSpec,
    q_ref: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    label: str,
) -> None:
    rows = list(spec.rows)
    Js = _linear_jacobians(model, fid, _samples(q_ref, lower, upper))
    best = max(np.linalg.svd(J[rows], compute_uv=False)[-1] for J in Js)
    if best < _RANK_TOL:
        # which single axes cannot move at all?
        dead = [
            spec.axes[k]
            for k, r in enumerate(rows)
            if max(np.linalg.norm(J[r]) for J in Js) < _RANK_TOL
        ]
        why = (
            f"the end effector cannot move along {', '.join(dead)}"
            if dead
            else "the selected axes are dependent"
        )
        raise TaskSpecError(
            f"task {spec.label!r} is not feasible for robot {label!r}: J(q) has rank < "
            f"m = {spec.m} at every posture tried ({why}); choose axes the arm can move along"
        )

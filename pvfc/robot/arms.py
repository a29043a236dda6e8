"""The fixed-base serial arms of example-robot-data, found by a rule (not by a hand-made list).

The rule, applied to every loader of ``example_robot_data.robots_loader.ROBOTS`` (sorted by
key; loaders that share a URDF file are one model, listed under every key):

1. **floating base**: the loader declares a free flyer *and* the model has two or more limbs
   (leaf chains of movable joints) or none: legged robots, humanoids, drones. A free flyer on a
   single serial chain (``so100``, ``so101``: table-top arms) is dropped: the arm is bolted down.
2. The **longest movable chain**: the deepest leaf joints (most movable joints from the root);
   the chain is the common prefix of all of them (two fingers of a gripper end at the same depth:
   the chain stops at the wrist). **Branching after locking**: that common prefix holds fewer
   than half the joints of the deepest leaf (two arms, a hand's fingers).
3. Every movable joint off the chain is locked (at 0 clipped into its limits).
4. The **tip**: the deepest frame (longest chain of parent frames) attached to the chain's last
   joint. Chain joints that never move it (a zero Jacobian column at q_ref and 4 seeded
   postures: the tip on their axis, like a jaw on its own joint) are locked too. **No tip**: the
   chain is empty, or the tip does not move with the chain at all (J = 0), or the task needs more
   joints than the chain has.
5. **No controllable model**: :func:`pvfc.robot.checks.check_controllable` refuses the reduced
   model (a massless moving link, M singular).
6. The task: ``xyz``, or, if all joint axes of the chain are parallel (a planar arm), the two
   world axes most perpendicular to them.

Running a kept arm (its scenario, the run, the checks) is :mod:`pvfc.arm_runs`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from example_robot_data.robots_loader import ROBOTS, getModelPath

from pvfc.exceptions import PvfcError, TaskSpecError, UncontrollableModelError
from pvfc.robot.loader import load_robot

#: the closed set of exclusion reasons
REASONS = ("floating base", "branching after locking", "no controllable model", "no tip")


@dataclass
class ArmModel:
    """One model of example-robot-data and what the rule made of it.

    Attributes:
        keys: the loader keys that use this URDF.
        urdf: the URDF file.
        excluded: one of :data:`REASONS`, or ``None`` (the arm runs).
        detail: why, in words.
        chain: the movable joints of the chain (root to tip).
        locked: the joints locked off the chain.
        ee_frame: the tip frame.
        task: ``"xyz"`` or two world axes.
        dof: len(chain).
    """

    keys: list[str]
    urdf: Path
    excluded: str | None = None
    detail: str = ""
    chain: list[str] = field(default_factory=list)
    locked: list[str] = field(default_factory=list)
    ee_frame: str | None = None
    task: str | None = None

    @property
    def name(self) -> str:
        """The first loader key (the model's label)."""
        return self.keys[0]

    @property
    def dof(self) -> int:
        """Joints of the chain."""
        return len(self.chain)


def _urdf_of(loader) -> Path | None:
    if not loader.urdf_filename:
        return None
    sub = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    try:
        return (Path(getModelPath(sub)) / sub).resolve()
    except OSError:
        return None


def _analyse(model, free_flyer: bool) -> ArmModel:
    arm = ArmModel(keys=[], urdf=Path())
    nj = model.njoints
    parents = [int(model.parents[j]) for j in range(nj)]
    movable = [j > 0 and model.joints[j].nv > 0 for j in range(nj)]
    children: dict[int, list[int]] = {j: [] for j in range(nj)}
    for j in range(1, nj):
        children[parents[j]].append(j)

    def path(j: int) -> list[int]:
        out = []
        while j > 0:
            if movable[j]:
                out.append(j)
            j = parents[j]
        return out[::-1]

    def has_movable_below(j: int) -> bool:
        return any(movable[c] or has_movable_below(c) for c in children[j])

    # a leaf: a movable joint with no movable joint below it; a limb: the first movable joint
    # of a leaf's chain
    leaves = [j for j in range(1, nj) if movable[j] and not has_movable_below(j)]
    limbs = {path(j)[0] for j in leaves}
    if free_flyer and len(limbs) != 1:
        arm.excluded, arm.detail = "floating base", (
            f"the loader declares a free flyer and the model has {len(leaves)} leaf chains")
        return arm
    if not leaves:
        arm.excluded, arm.detail = "no tip", "no movable joint"
        return arm
    paths = [path(j) for j in leaves]
    depth = max(len(p) for p in paths)
    deepest = [p for p in paths if len(p) == depth]
    prefix = deepest[0]
    for p in deepest[1:]:
        k = 0
        while k < min(len(prefix), len(p)) and prefix[k] == p[k]:
            k += 1
        prefix = prefix[:k]
    if len(prefix) < 0.5 * depth or not prefix:
        arm.excluded, arm.detail = "branching after locking", (
            f"{len(deepest)} chains of {depth} movable joints share only {len(prefix)}")
        return arm
    chain = prefix
    arm.chain = [model.names[j] for j in chain]
    arm.locked = [model.names[j] for j in range(1, nj) if movable[j] and j not in chain]
    last = chain[-1]
    # deepest frame on the last joint of the chain (frame-tree depth)
    def fdepth(i: int) -> int:
        d = 0
        while i > 0 and model.frames[i].parentFrame != i:
            i = int(model.frames[i].parentFrame)
            d += 1
        return d

    cands = [i for i, f in enumerate(model.frames) if int(f.parentJoint) == last
             and f.type in (pin.FrameType.BODY, pin.FrameType.FIXED_JOINT, pin.FrameType.OP_FRAME)]
    bodies = [i for i in cands if model.frames[i].type == pin.FrameType.BODY]
    cands = bodies or cands
    if not cands:
        arm.excluded, arm.detail = "no tip", f"no frame on the chain's last joint {arm.chain[-1]!r}"
        return arm
    best = max(cands, key=lambda i: (fdepth(i), i))
    arm.ee_frame = model.frames[best].name
    # planar: every joint axis of the chain parallel (world frame, neutral posture)
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    axes = []
    for j in chain:
        col = np.asarray(pin.getJointJacobian(model, data, j, pin.WORLD))[:, model.joints[j].idx_v]
        axes.append(col[3:] if np.linalg.norm(col[3:]) > 1e-9 else col[:3])
    A = np.array([a / np.linalg.norm(a) for a in axes if np.linalg.norm(a) > 1e-9])
    planar = len(A) == len(chain) and np.all(np.abs(np.abs(A @ A[0]) - 1.0) < 1e-6)
    if planar:
        ax = np.abs(A[0])
        keep = sorted(np.argsort(ax)[:2])
        arm.task = "".join("xyz"[i] for i in keep)
    else:
        arm.task = "xyz"
    if len(chain) < len(arm.task):
        arm.excluded, arm.detail = "no tip", (
            f"{len(chain)} joints cannot move the tip along {arm.task}")
    return arm


def enumerate_arms() -> list[ArmModel]:
    """Apply the rule (module docstring) to every example-robot-data model, sorted by key."""
    by_path: dict[Path, ArmModel] = {}
    order: list[ArmModel] = []
    for key in sorted(ROBOTS):
        loader = ROBOTS[key]
        urdf = _urdf_of(loader)
        if urdf is None or not urdf.is_file():
            arm = ArmModel(keys=[key], urdf=Path(str(urdf)), excluded="floating base"
                           if getattr(loader, "free_flyer", False) else "no tip",
                           detail="the loader names no URDF file")
            order.append(arm)
            continue
        if urdf in by_path:
            by_path[urdf].keys.append(key)
            continue
        try:
            model = pin.buildModelFromUrdf(str(urdf))
        except (ValueError, RuntimeError) as exc:
            arm = ArmModel(keys=[key], urdf=urdf, excluded="no tip",
                           detail=f"Pinocchio cannot build it: {exc}")
        else:
            arm = _analyse(model, bool(getattr(loader, "free_flyer", False)))
            arm.keys, arm.urdf = [key], urdf
            if arm.excluded is None:
                try:
                    load_arm(arm)
                except PvfcError as exc:
                    arm.excluded = ("no controllable model"
                                    if isinstance(exc, UncontrollableModelError) else "no tip")
                    arm.detail = " ".join(str(exc).split())[:200]
        by_path[urdf] = arm
        order.append(arm)
    return order


def load_arm(arm: ArmModel):
    """Load the arm; chain joints that never move the tip are moved to the locked list."""
    robot = load_robot(arm.name, urdf=arm.urdf, ee_frame=arm.ee_frame, task=arm.task,
                       lock_joints=arm.locked)
    rng = np.random.default_rng(0)
    qs = [np.asarray(robot.q_ref, float)] + [robot.random_q(rng) for _ in range(4)]
    col = np.max([np.linalg.norm(robot.jacobian(q), axis=0) for q in qs], axis=0)
    if not np.any(col > 1e-9):
        raise TaskSpecError(f"the tip {arm.ee_frame!r} does not move with the chain")
    idle = [robot.joint_names[i] for i in np.flatnonzero(col <= 1e-9)]
    if idle and len(idle) < robot.n:
        try:
            robot = load_robot(arm.name, urdf=arm.urdf, ee_frame=arm.ee_frame, task=arm.task,
                               lock_joints=arm.locked + idle)
        except ValueError:  # Pinocchio cannot lock it (a link of the same name): keep it
            return robot
        arm.locked = arm.locked + idle
        arm.chain = [j for j in arm.chain if j not in idle]
    return robot


__all__ = ["REASONS", "ArmModel", "enumerate_arms", "load_arm"]

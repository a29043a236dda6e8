"""Task coordinates y = h(q) of the end-effector frame (the paper's eqs. (7)-(8)).

A task is a choice of rows of the end-effector frame's 6-D velocity in the world frame
(``LOCAL_WORLD_ALIGNED`` in Pinocchio's terms: linear velocity of the frame origin and angular
velocity, both expressed in world axes):

* a **position** task selects world position axes, any non-empty subset of ``"x"``, ``"y"``,
  ``"z"`` in any order (e.g. ``"xz"`` for the paper's planar arm: y1 = world x, y2 = world z);
* the **pose** task (``"pose"``) is the 3-D position followed by the orientation. Its velocity
  has m = 6 components (linear, then angular velocity in the world frame) while y itself has
  ny = 12 numbers: the position [m] then the rotation matrix of the frame in the world frame,
  row-major.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from pvfc.exceptions import TaskSpecError

POSITION_AXES: tuple[str, ...] = ("x", "y", "z")
"""Names of the world position axes a position task may select."""

POSE_AXES: tuple[str, ...] = ("x", "y", "z", "rx", "ry", "rz")
"""Velocity components of the pose task: linear then angular velocity, world axes."""

_ROW = {"x": 0, "y": 1, "z": 2, "rx": 3, "ry": 4, "rz": 5}


@dataclass(frozen=True)
class TaskSpec:
    """Which task coordinates y the robot exposes.

    Attributes:
        kind: ``"position"`` (a subset of world position axes) or ``"pose"`` (position and
            orientation).
        axes: Names of the velocity components, in order: e.g. ``("x", "z")``; for the pose
            task ``("x", "y", "z", "rx", "ry", "rz")``.
        m: Dimension of the task velocity (rows of the Jacobian J).
        ny: Length of y = h(q): ``m`` for a position task; 12 for the pose task (position
            [m], then the world-frame rotation matrix, row-major).
    """

    kind: Literal["position", "pose"]
    axes: tuple[str, ...]
    m: int
    ny: int

    @property
    def rows(self) -> tuple[int, ...]:
        """Rows of the 6-row ``LOCAL_WORLD_ALIGNED`` frame Jacobian that the task selects."""
        return tuple(_ROW[a] for a in self.axes)

    @property
    def label(self) -> str:
        """Short text form that :func:`parse_task` accepts back: ``"xz"``, ``"xyz"``, ``"pose"``."""
        return "pose" if self.kind == "pose" else "".join(self.axes)

    def __str__(self) -> str:
        return self.label


def parse_task(task: str | Sequence[str] | TaskSpec, n: int | None = None) -> TaskSpec:
    """Build a :class:`TaskSpec` from its short form.

    Args:
        task: ``"pose"``; a string of world position axes such as ``"xz"`` or ``"xyz"`` (any
            order, no repeats); a sequence of axis names such as ``("x", "z")``; or a
            :class:`TaskSpec` (returned after the ``n`` check).
        n: Number of controlled joints, if known: a task with more velocity components than
            joints (m > n) is rejected, since J(q) (m x n) could not have full row rank.

    Returns:
        The task specification.

    Raises:
        TaskSpecError: Unknown or repeated axes, an empty task, or m > n.
    """
    if isinstance(task, TaskSpec):
        spec = task
    else:
        spec = _parse(task)
    if n is not None and spec.m > n:
        raise TaskSpecError(
            f"task {spec.label!r} has m = {spec.m} velocity components but the robot has only "
            f"n = {n} controlled joints; choose at most {n} position axes out of "
            f"{''.join(POSITION_AXES)!r}" + (" (pose needs n >= 6)" if spec.kind == "pose" else "")
        )
    return spec


def _parse(task: object) -> TaskSpec:
    valid = "valid: 'pose' or a non-empty subset of 'x', 'y', 'z' in any order, e.g. 'xz'"
    if isinstance(task, str):
        text = task.strip().lower()
        if text == "pose":
            return TaskSpec("pose", POSE_AXES, 6, 12)
        names = list(text)
    elif isinstance(task, Sequence) and all(isinstance(a, str) for a in task):
        names = [a.strip().lower() for a in task]
        if names == ["pose"]:
            return TaskSpec("pose", POSE_AXES, 6, 12)
    else:
        raise TaskSpecError(
            f"task must be a string or a sequence of axis names, got {task!r}; {valid}"
        )
    if not names:
        raise TaskSpecError(f"task {task!r} selects no axis; {valid}")
    unknown = [a for a in names if a not in POSITION_AXES]
    if unknown:
        raise TaskSpecError(f"task {task!r} has unknown axis {unknown[0]!r}; {valid}")
    repeated = sorted({a for a in names if names.count(a) > 1})
    if repeated:
        raise TaskSpecError(f"task {task!r} repeats axis {repeated[0]!r}; {valid}")
    return TaskSpec("position", tuple(names), len(names), len(names))

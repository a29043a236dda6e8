"""The robot layer: fixed-base arms in Pinocchio, in joint-angle coordinates.

Nothing else in pvfc calls Pinocchio's kinematics or dynamics directly. The pieces:

* :func:`load_robot` builds a :class:`Robot` from the catalog (:func:`catalog_names`,
  :func:`describe_catalog`) or from any fixed-base URDF;
* :class:`Robot` answers h(q), J(q), J'(q, w), M(q), C(q, w), g(q), RNEA and ABA (the paper's
  eqs. (2), (7), (8)) with validated inputs;
* :class:`Workspace` (``robot.workspace()``) evaluates the same quantities on the control
  step's hot path without validation or avoidable allocation;
* :class:`TaskSpec` / :func:`parse_task` describe the task coordinates y.
"""

from __future__ import annotations

from pvfc.robot.catalog import CatalogEntry, CatalogInfo, catalog_names, describe_catalog
from pvfc.robot.loader import find_frame, load_robot
from pvfc.robot.model import COULOMB_SMOOTHING, ConfigMap, Robot, Workspace
from pvfc.robot.task import POSE_AXES, POSITION_AXES, TaskSpec, parse_task

__all__ = [
    "COULOMB_SMOOTHING",
    "POSE_AXES",
    "POSITION_AXES",
    "CatalogEntry",
    "CatalogInfo",
    "ConfigMap",
    "Robot",
    "TaskSpec",
    "Workspace",
    "catalog_names",
    "describe_catalog",
    "find_frame",
    "load_robot",
    "parse_task",
]

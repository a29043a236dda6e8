"""Shared helpers of the plots and the animation: checking a Result and reading a field.

Private to :mod:`pvfc.viz`. Nothing here imports matplotlib or meshcat.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from pvfc.exceptions import PvfcError, VizError

logger = logging.getLogger("pvfc.viz")

POSITION_AXES = ("x", "y", "z")

# Series that must be (N, n) joint arrays, (N, k) task arrays, and (N,) scalars.
_JOINT_SERIES = ("q", "qd", "q_meas", "omega_d", "xi", "tau")
_TASK_SERIES = ("y", "ydot", "v")


def as_2d(result: Any, name: str) -> np.ndarray:
    """Return ``result.<name>`` as a float array of shape (N, k) (a 1-D series becomes (N, 1))."""
    value = getattr(result, name, None)
    if value is None:
        raise VizError(f"Result.{name} is missing; a Result needs every series of Result.SERIES")
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise VizError(f"Result.{name} has shape {arr.shape}; expected (N,) or (N, k)")
    return arr


def check_result(result: Any) -> int:
    """Check that the series of a Result have consistent shapes and return N.

    NaN and infinite values are allowed (a diverged run ends in them); shapes are not.

    Args:
        result: a :class:`~pvfc.result.Result` (or an object with the same attributes).

    Returns:
        The number of logged samples N (>= 1).

    Raises:
        VizError: a series is missing, or its shape disagrees with ``t`` or the other series.
    """
    t = np.asarray(getattr(result, "t", None), dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise VizError(f"Result.t has shape {t.shape}; expected (N,) with N >= 1 samples")
    n_samples = t.size
    n_joints = None
    for name in _JOINT_SERIES + _TASK_SERIES + ("distance",):
        arr = as_2d(result, name)
        if arr.shape[0] != n_samples:
            raise VizError(
                f"Result.{name} has {arr.shape[0]} rows but Result.t has {n_samples} samples; "
                "every series must have one row per sample"
            )
        if name in _JOINT_SERIES:
            if n_joints is None:
                n_joints = arr.shape[1]
            elif arr.shape[1] != n_joints:
                raise VizError(
                    f"Result.{name} has {arr.shape[1]} columns but Result.q has {n_joints}; "
                    "joint series must have one column per joint"
                )
    if as_2d(result, "ydot").shape[1] != as_2d(result, "v").shape[1]:
        raise VizError(
            f"Result.ydot has {as_2d(result, 'ydot').shape[1]} columns and Result.v "
            f"{as_2d(result, 'v').shape[1]}; both must have the task dimension m"
        )
    p_world = getattr(result, "p_world", None)
    if p_world is not None:
        p = np.asarray(p_world, dtype=float)
        if p.shape != (n_samples, 3):
            raise VizError(
                f"Result.p_world has shape {p.shape}; expected ({n_samples}, 3) "
                "(the end-effector position in the world frame [m]) or None"
            )
    names = tuple(getattr(result, "joint_names", ()) or ())
    if names and n_joints is not None and len(names) != n_joints:
        raise VizError(
            f"Result.joint_names has {len(names)} names but the joint series have "
            f"{n_joints} columns"
        )
    return n_samples


def joint_labels(result: Any) -> list[str]:
    """Joint names of a Result, or ``q1..qn`` when it has none."""
    n = as_2d(result, "q").shape[1]
    names = tuple(getattr(result, "joint_names", ()) or ())
    return list(names) if len(names) == n else [f"q{i + 1}" for i in range(n)]


def task_labels(result: Any) -> list[str]:
    """Names of the m task velocity coordinates (``task_axes``, or ``y1..ym``)."""
    m = as_2d(result, "v").shape[1]
    axes = tuple(getattr(result, "task_axes", ()) or ())
    return list(axes) if len(axes) == m else [f"y{i + 1}" for i in range(m)]


def position_axes(result: Any, robot: Any = None) -> tuple[str, ...]:
    """The position axes among the task axes, e.g. ("x", "z") for the planar paper arm.

    Falls back to ``robot.task.axes`` when the Result has no axes, and to ("x", "y", "z")[:k]
    (k = number of position columns of y, at most 3) when neither has them.
    """
    axes = tuple(getattr(result, "task_axes", ()) or ())
    if not axes and robot is not None:
        task = getattr(robot, "task", None)
        axes = tuple(getattr(task, "axes", ()) or ())
    pos = tuple(a for a in axes if a in POSITION_AXES)
    if pos:
        return pos
    k = min(as_2d(result, "y").shape[1], 3)
    return POSITION_AXES[:k]


def finite_rows(arr: np.ndarray) -> np.ndarray:
    """Boolean mask of the rows of a 2-D array whose entries are all finite."""
    return np.all(np.isfinite(arr), axis=1)


def field_region(field: Any, dim: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the field's box of intended use as (center, half_widths), or None.

    ``region()`` may return a mapping with ``center`` and ``half_widths`` or an object with
    those attributes (:class:`pvfc.fields.base.Region`). Accepts a missing ``region`` method,
    one that returns None or raises, and boxes whose size does not match ``dim`` (those are
    ignored with a logged note).
    """
    region_fn = getattr(field, "region", None)
    if region_fn is None:
        return None
    try:
        region = region_fn() if callable(region_fn) else region_fn
    except (PvfcError, NotImplementedError, TypeError, ValueError) as exc:
        logger.info("field.region() failed (%s); using the data extent", exc)
        return None
    if region is None:
        return None
    try:  # a mapping {"center", "half_widths"} or an object with those attributes
        if isinstance(region, Mapping):
            center, half = region["center"], region["half_widths"]
        else:
            center, half = region.center, region.half_widths
        center = np.asarray(center, dtype=float).reshape(-1)
        half = np.abs(np.asarray(half, dtype=float)).reshape(-1)
    except (AttributeError, KeyError, TypeError, ValueError):
        logger.info("field.region() is not a {'center', 'half_widths'} box; ignored")
        return None
    if half.size == 1 and center.size == dim:
        half = np.full(dim, float(half[0]))
    if center.size != dim or half.size != dim or not (
        np.all(np.isfinite(center)) and np.all(np.isfinite(half))
    ):
        logger.info("field.region() has dimension %d, not %d; ignored", center.size, dim)
        return None
    return center, half


def curve_points(field: Any, n: int = 400) -> np.ndarray | None:
    """Points on the field's desired curve in task coordinates, shape (n, dim_pos), or None."""
    fn = getattr(field, "curve_points", None)
    if fn is None:
        return None
    try:
        pts = np.asarray(fn(n), dtype=float)
    except (PvfcError, NotImplementedError, TypeError, ValueError) as exc:
        logger.info("field.curve_points() failed (%s); no desired curve drawn", exc)
        return None
    if pts.ndim == 1:
        pts = pts[:, None]
    if pts.ndim != 2 or pts.shape[0] == 0:
        return None
    pts = pts[finite_rows(pts)]
    return pts if pts.shape[0] else None


def field_velocity_at(
    field: Any, positions: np.ndarray, y_ref: np.ndarray | None = None
) -> np.ndarray:
    """Evaluate the field's (translational) velocity at task positions [m/s].

    For a position field (``field.ny``, else ``field.dim``, equal to the number of position
    coordinates) this is ``field.velocity(p)``. For a field over a larger task vector (a pose
    task: y = [p, R row-major]), the other task coordinates are taken from ``y_ref`` (e.g. the
    orientation at t = 0) and the first ``dim_pos`` components of the velocity are returned.
    Points where the field is undefined (e.g. the circle's centre) or raises give NaN.

    Args:
        field: a field object with ``velocity(y)``.
        positions: shape (K, dim_pos) task positions [m].
        y_ref: a full task vector used to fill the non-position coordinates, shape (ny,).

    Returns:
        Shape (K, dim_pos) velocities [m/s], NaN where undefined.
    """
    positions = np.asarray(positions, dtype=float)
    k, dim_pos = positions.shape
    out = np.full((k, dim_pos), np.nan)
    ny = int(getattr(field, "ny", None) or getattr(field, "dim", dim_pos) or dim_pos)
    base = None
    if ny != dim_pos:
        if y_ref is None or np.asarray(y_ref).size != ny:
            return out
        base = np.array(y_ref, dtype=float).reshape(-1)
    with np.errstate(all="ignore"):
        for i, p in enumerate(positions):
            y = p if base is None else np.concatenate([p, base[dim_pos:]])
            try:
                v = np.asarray(field.velocity(y), dtype=float).reshape(-1)
            except (PvfcError, ArithmeticError, ValueError, TypeError):
                continue
            if v.size >= dim_pos and np.all(np.isfinite(v[:dim_pos])):
                out[i] = v[:dim_pos]
    return out

"""A 6-D pose field: a 3-D position field plus orientation regulation (``type: pose``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from pvfc.capabilities import KERNEL
from pvfc.exceptions import FieldParameterError
from pvfc.fields._math import (
    quat_to_matrix,
    rpy_to_matrix,
    so3_exp,
    so3_left_jacobian_inverse,
    so3_log,
)
from pvfc.fields.base import Field, Region, check_float, check_vector
from pvfc.fields.registry import make, register
from pvfc.kernels.programs import ROTATION, Leaf, field_leaves

__all__ = ["PoseField"]


@register("pose")
class PoseField(Field):
    r"""Pose field: follow a 3-D position field and hold a fixed orientation (dim 6, ny 12).

    y = [p (3) [m], R (9, row-major)], R the end-effector rotation in the world frame. The
    velocity is the twist (pdot [m/s], omega [rad/s]) in the world frame:

    .. math::

        v(y) = [v_p(p);\; -k_R \log_3(R R_t^T)],

    with R_t the target rotation. With R_e = R R_t^T and R' = [omega]x R, R_e' = [omega]x R_e,
    so omega = -k_R log3(R_e) makes the rotation angle decay as exp(-k_R t).

    Jacobian (dv/dt = J ydot, ydot = (pdot, omega)): block diagonal,
    [[dv_p/dp, 0], [0, -k_R Jl^-1(log3 R_e)]] with Jl^-1 the inverse left Jacobian of SO(3).

    Non-smooth set: the position field's, and the rotations at angle pi from the target
    (log3 is discontinuous there; exactly at pi it returns the axis with a non-negative
    largest component). R is not re-orthonormalised: pass a rotation matrix.

    Give the target as exactly one of ``rpy``, ``quaternion`` or ``matrix`` (default: the
    identity).

    Args:
        position: the position field: a nested mapping (e.g. {type: circle3d, ...}) of a
            3-D position field.
        k_R: orientation gain k_R [1/s].
        rpy: target (roll, pitch, yaw), R = Rz(yaw) Ry(pitch) Rx(roll) [rad].
        quaternion: target unit quaternion (x, y, z, w) (normalised).
        matrix: target rotation matrix, 3x3 rows (world frame).
    """

    kind = "pose"
    capabilities = frozenset({KERNEL})
    _kernel_evaluations = ("_split",)

    def __init__(
        self,
        position: Any = None,
        k_R: float = 2.0,  # the gain's usual symbol
        rpy: Any = None,
        quaternion: Any = None,
        matrix: Any = None,
    ) -> None:
        t = "pose"
        if position is None:
            position = {"type": "circle3d"}
        if not isinstance(position, Mapping | Field):
            raise FieldParameterError(
                f"field {t!r}, parameter 'position' must be a field mapping like "
                f"{{type: circle3d, ...}}, got {position!r}"
            )
        pos = make(position)
        if pos.kind != "position" or pos.dim != 3:
            raise FieldParameterError(
                f"field {t!r}, parameter 'position' must be a 3-D position field, got "
                f"{pos.type_name!r} (kind {pos.kind!r}, dim {pos.dim})"
            )
        self._pos = pos
        self._k = check_float(t, "k_R", k_R, unit="1/s", positive=True)
        self._Rt = _target_rotation(rpy, quaternion, matrix)
        params: dict[str, Any] = {"position": pos, "k_R": self._k}
        if rpy is not None:
            params["rpy"] = check_vector(t, "rpy", rpy, 3).tolist()
        elif quaternion is not None:
            params["quaternion"] = np.asarray(quaternion, float).tolist()
        else:  # as given (the SVD of an SVD's result can move the last bit): round trip exact
            params["matrix"] = (np.eye(3) if matrix is None else np.asarray(matrix, float)
                                ).tolist()
        super().__init__(
            dim=6, ny=12, nominal_speed=pos.nominal_speed, size=pos.size, params=params
        )

    @property
    def position_field(self) -> Field:
        """The 3-D position field v_p of the translational part (public API).

        The field built from the ``position`` parameter: its ``velocity(p)`` is the linear
        part of :meth:`velocity` [m/s] at the position p [m] (world frame), its ``distance``
        and ``curve_points`` are this field's. E.g. to plot or evaluate the path of a pose task
        on its own.
        """
        return self._pos

    @property
    def target_rotation(self) -> np.ndarray:
        """The target rotation R_t (world frame), shape (3, 3)."""
        return self._Rt.copy()

    def _split(self, y: Any) -> tuple[np.ndarray, np.ndarray]:
        y = self._check_y(y)
        return y[:3], y[3:].reshape(3, 3)

    def rotation_error(self, y: Any) -> np.ndarray:
        """log3(R R_t^T): the world-frame rotation vector from the target to R [rad].

        Args:
            y: pose (p [m], R row-major).
        """
        _, r = self._split(y)
        return so3_log(r @ self._Rt.T)

    def angle_error(self, y: Any) -> float:
        """Rotation angle between R and the target [rad], in [0, pi].

        Args:
            y: pose (p [m], R row-major).
        """
        return float(np.linalg.norm(self.rotation_error(y)))

    def velocity(self, y: Any) -> np.ndarray:
        """Twist (v_p [m/s], omega [rad/s]), shape (6,), world frame.

        Args:
            y: pose (p [m], R row-major).
        """
        p, r = self._split(y)
        return np.concatenate([self._pos.velocity(p), -self._k * so3_log(r @ self._Rt.T)])

    def jacobian(self, y: Any) -> np.ndarray:
        """dv/dt = J (pdot, omega): block diagonal, shape (6, 6) [1/s].

        Args:
            y: pose (p [m], R row-major).
        """
        return self.velocity_and_jacobian(y)[1]

    def velocity_and_jacobian(self, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the twist (6,) and its Jacobian (6, 6) with shared work.

        Args:
            y: pose (p [m], R row-major).
        """
        p, r = self._split(y)
        vp, jp = self._pos.velocity_and_jacobian(p)
        phi = so3_log(r @ self._Rt.T)
        jac = np.zeros((6, 6))
        jac[:3, :3] = jp
        jac[3:, 3:] = -self._k * so3_left_jacobian_inverse(phi)
        return np.concatenate([vp, -self._k * phi]), jac

    def _kernel_leaves(self):
        """The position field's leaves, then a ROTATION leaf (k_R, R_t) on y[3:], v[3:]."""
        pos = field_leaves(self._pos)
        if pos is None:
            return None
        return [*pos, Leaf(ROTATION, (self._k, *self._Rt.ravel().tolist()), yo=3, vo=3)]

    def distance(self, y: Any) -> float:
        """Distance of the position part to the position field's curve [m].

        Args:
            y: pose (p [m], R row-major).
        """
        p, _ = self._split(y)
        return self._pos.distance(p)

    def curve_points(self, n: int = 256) -> np.ndarray:
        """Return the position field's curve points, shape (n, 3) [m].

        Args:
            n: number of points.
        """
        return self._pos.curve_points(n)

    def region(self) -> Region:
        """Return the position field's region plus rotations within 0.9 pi of the target."""
        reg = self._pos.region()
        return Region(
            center=reg.center,
            half_widths=reg.half_widths,
            excluded=reg.excluded + "; rotations more than 0.9 pi from the target",
            max_angle=0.9 * math.pi,
        )

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """Random poses: position-field samples, rotations up to 0.9 pi from the target.

        Args:
            rng: the random generator.
            k: number of poses.

        Returns:
            Poses of shape (k, 12).
        """
        pts = self._pos.sample(rng, k)
        out = np.empty((k, 12))
        for i in range(k):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            ang = rng.uniform(0.0, 0.9 * math.pi)
            out[i, :3] = pts[i]
            out[i, 3:] = (so3_exp(ang * axis) @ self._Rt).ravel()
        return out


def _target_rotation(rpy: Any, quaternion: Any, matrix: Any) -> np.ndarray:
    t = "pose"
    given = [
        n
        for n, v in (("rpy", rpy), ("quaternion", quaternion), ("matrix", matrix))
        if v is not None
    ]
    if len(given) > 1:
        raise FieldParameterError(
            f"field {t!r}: give the target orientation once, as 'rpy', 'quaternion' or "
            f"'matrix'; got {', '.join(given)}"
        )
    if rpy is not None:
        return rpy_to_matrix(check_vector(t, "rpy", rpy, 3, unit="rad"))
    if quaternion is not None:
        q = check_vector(t, "quaternion", quaternion, 4)
        nq = math.hypot(*q.tolist())  # plain doubles, not BLAS: the same on every CPU
        if nq < 1e-9:
            raise FieldParameterError(
                f"field {t!r}, parameter 'quaternion' (x, y, z, w) must be non-zero, got "
                f"{q.tolist()}"
            )
        return quat_to_matrix(q / nq)
    if matrix is None:
        return np.eye(3)
    try:
        m = np.asarray(matrix, dtype=float)
    except (TypeError, ValueError):
        m = np.zeros(0)
    if m.shape != (3, 3) or not np.isfinite(m).all():
        raise FieldParameterError(
            f"field {t!r}, parameter 'matrix' must be a 3x3 rotation matrix (3 rows of 3 "
            f"numbers), got {matrix!r}"
        )
    if np.max(np.abs(m @ m.T - np.eye(3))) > 1e-6 or np.linalg.det(m) < 0.0:
        raise FieldParameterError(
            f"field {t!r}, parameter 'matrix' is not a rotation (orthonormal, det +1 within "
            f"1e-6): {m.tolist()}"
        )
    u, _, vt = np.linalg.svd(m)
    return u @ vt

"""Reachability: is the field's curve inside the robot's reachable, non-singular workspace.

Before a run, :func:`check_reach` solves the inverse kinematics of points along the desired
curve (continuation from the initial configuration, damped least squares, joint limits
respected) and reports, per point, the residual and the smallest singular value of J there.
A curve point the arm cannot reach, or (for a non-redundant arm, whose solutions are isolated)
one it can only reach through a singular configuration, raises a typed error naming the point,
so an impossible scenario stops before it runs instead of stalling against the workspace
boundary. The check is local (continuation from q0); ``simulation.check_reach: false`` turns it
off for tasks it cannot judge.

Units: positions [m] in the robot's world frame, angles [rad], singular values [m].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pvfc.exceptions import SingularRegionError, UnreachableRegionError


class JointLimitRegionError(UnreachableRegionError):
    """The curve is reachable only at (or next to) a joint limit."""

#: residual [m] below which a curve point counts as reached
REACH_TOL = 1e-4


class ReachReport(NamedTuple):
    """IK along the curve.

    Attributes:
        points: the curve points checked, shape (k, p) [m] (task position coordinates).
        residual: distance from each point to the best pose found, shape (k,) [m].
        sigma_min: smallest singular value of the (position) task Jacobian there, shape (k,) [m].
        q: the configurations found, shape (k, n) [rad].
    """

    points: np.ndarray
    residual: np.ndarray
    sigma_min: np.ndarray
    q: np.ndarray


def _solve(robot, rows, target, q, iters=200, lam=1e-3):
    lo, hi = robot.position_lower, robot.position_upper
    err = np.inf
    for _ in range(iters):
        y = robot.h(q)[rows]
        e = target - y
        err = float(np.linalg.norm(e))
        if err < 1e-9:
            break
        J = robot.jacobian(q)[rows]
        dq = J.T @ np.linalg.solve(J @ J.T + lam * lam * np.eye(len(rows)), e)
        step = float(np.linalg.norm(dq))
        if step > 0.2:
            dq *= 0.2 / step
        q = np.clip(q + dq, lo, hi)
    return q, err


def check_reach(robot, field, q0: np.ndarray, damping_epsilon: float, points: int = 24,
                seed: int = 0, joint_margin: float = 0.0) -> ReachReport:
    """Check that the field's curve can be reached, away from singularities.

    Args:
        robot: the :class:`pvfc.robot.Robot`.
        field: the :class:`pvfc.fields.Field` (its ``curve_points`` in task coordinates).
        q0: the initial configuration [rad] (start of the continuation).
        damping_epsilon: the pseudoinverse's damping threshold epsilon [m]: below it, J^+ is
            damped and the field cannot be followed exactly.
        points: how many curve points to check.
        seed: seed of the random restarts for points the continuation misses.
        joint_margin: the configurations found must stay this fraction of each joint range
            inside the position limits (0: at the limits is allowed).

    Returns:
        The :class:`ReachReport`.

    Raises:
        UnreachableRegionError: a curve point is farther than REACH_TOL from every pose found.
        SingularRegionError: a non-redundant arm reaches a curve point only with
            sigma_min(J) < epsilon.
        JointLimitRegionError: with ``joint_margin`` > 0, a curve point is reached only within
            the margin of a joint limit.
    """
    curve = np.asarray(field.curve_points(points), dtype=float)
    if curve.ndim != 2 or curve.shape[0] == 0:
        return ReachReport(curve, np.zeros(0), np.zeros(0), np.zeros((0, robot.n)))
    npos = min(curve.shape[1], 3 if robot.task.kind == "pose" else robot.m)
    rows = np.arange(npos)
    curve = curve[:, :npos]
    rng = np.random.default_rng(seed)
    # start from the curve point closest to the initial end-effector position
    y0 = robot.h(q0)[:npos]
    start = int(np.argmin(np.linalg.norm(curve - y0, axis=1)))
    order = [(start + i) % len(curve) for i in range(len(curve))]
    res = np.zeros(len(curve))
    sig = np.zeros(len(curve))
    qs = np.zeros((len(curve), robot.n))
    q = np.asarray(q0, dtype=float).copy()
    for i in order:
        q, err = _solve(robot, rows, curve[i], q)
        tries = 0
        while err > REACH_TOL and tries < 4:  # restarts from random postures
            qr, er = _solve(robot, rows, curve[i], robot.random_q(rng, margin=0.05))
            if er < err:
                q, err = qr, er
            tries += 1
        J = robot.jacobian(q)[rows] if robot.task.kind == "pose" else robot.jacobian(q)
        res[i], sig[i], qs[i] = err, float(np.linalg.svd(J, compute_uv=False)[-1]), q
    report = ReachReport(curve, res, sig, qs)
    worst = int(np.argmax(res))
    if res[worst] > REACH_TOL:
        reach = np.linalg.norm(robot.h(qs[worst])[:npos] - curve[worst])
        raise UnreachableRegionError(
            f"field: the desired curve leaves the reach of robot '{robot.name}': point "
            f"{np.round(curve[worst], 4).tolist()} m is {reach:.3g} m from the closest pose found "
            f"(from robot.q0 by continuation, with restarts); move or shrink the curve, or set "
            "simulation.check_reach: false"
        )
    if robot.n == robot.m and damping_epsilon > 0 and np.min(sig) < damping_epsilon:
        k = int(np.argmin(sig))
        raise SingularRegionError(
            f"field: robot '{robot.name}' reaches curve point {np.round(curve[k], 4).tolist()} m "
            f"only near a singularity (smallest singular value of J {sig[k]:.3g} m < "
            f"controller.damping.epsilon = {damping_epsilon:g} m); keep the curve away from the "
            "workspace boundary and from singular postures"
        )
    if joint_margin > 0:
        lo, hi = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
        fin = np.isfinite(lo) & np.isfinite(hi)
        span = np.where(fin, hi - lo, 0.0)
        near = fin & ((qs < lo + joint_margin * span) | (qs > hi - joint_margin * span))
        if np.any(near):
            k, j = (int(x[0]) for x in np.nonzero(near))
            raise JointLimitRegionError(
                f"field: robot '{robot.name}' reaches curve point "
                f"{np.round(curve[k], 4).tolist()} m only with joint "
                f"{robot.joint_names[j]!r} within {100 * joint_margin:g} % of its range from a "
                "limit; move or shrink the curve"
            )
    return report

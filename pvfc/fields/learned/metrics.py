"""How the LASA literature measures a learned field: RMSE, DTW, grid-start success.

Used by ``benchmarks/bench_learned.py`` and the tests; all in the model frame (target at the
origin) with positions in [m] (the benchmark reports mm, as LASA).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["dtw", "final_distance", "freeze_radius", "grid_starts", "reproduce", "velocity_rmse"]

Flow = Callable[[np.ndarray], np.ndarray]


def velocity_rmse(flow: Flow, pos: np.ndarray, vel: np.ndarray) -> float:
    """Root mean square of |v(x_n) - xdot_n| over the demonstration samples [m/s].

    Args:
        flow: v(X) for X of shape (n, d) [m] -> (n, d) [m/s].
        pos: demonstrated positions, shape (n, d) [m].
        vel: demonstrated velocities, shape (n, d) [m/s].
    """
    err = flow(pos) - vel
    return float(np.sqrt(np.mean(np.sum(err * err, axis=1))))


def _rk4(flow: Flow, x: np.ndarray, dt: float) -> np.ndarray:
    k1 = flow(x)
    k2 = flow(x + 0.5 * dt * k1)
    k3 = flow(x + 0.5 * dt * k2)
    k4 = flow(x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def reproduce(flow: Flow, x0: np.ndarray, duration: float, dt: float) -> np.ndarray:
    """Integral curves from several starts (classical RK4, fixed step).

    Args:
        flow: the field v(X) [m/s].
        x0: starts, shape (n, d) [m].
        duration: how long [s].
        dt: the step [s].

    Returns:
        The states at t = 0, dt, ..., shape (steps + 1, n, d) [m].
    """
    steps = int(np.ceil(duration / dt))
    out = np.empty((steps + 1, *x0.shape))
    out[0] = x = np.asarray(x0, dtype=float)
    for i in range(steps):
        x = _rk4(flow, x, dt)
        out[i + 1] = x
    return out


def final_distance(
    flow: Flow,
    x0: np.ndarray,
    t_max: float,
    dt: float,
    freeze: float = 0.0,
    *,
    rtol: float = 1e-5,
    atol: float = 1e-6,
    max_iter: int = 200_000,
) -> np.ndarray:
    """The distance to the target (0) of each integral curve at ``t_max`` [m].

    Integrated by the embedded Bogacki-Shampine 3(2) pair with a step size of its own for
    every curve (error per step below atol + rtol |x|), starting at ``dt``: a curve that meets
    a steep layer of the field (where a fixed step would hop back and forth across it) slows
    down there alone. With ``freeze`` > 0, a curve that comes within ``freeze`` of the target
    stops being integrated and keeps that distance (only sound for a field with a Lyapunov
    function V = x^T P x: pass :func:`freeze_radius`, and the curve can never leave the ball
    of radius tol again, since it stays in the sublevel set of V it entered). A curve that
    leaves to NaN / infinity gets ``inf``.

    Args:
        flow: the field v(X) [m/s].
        x0: starts, shape (n, d) [m].
        t_max: the horizon [s].
        dt: the initial (and largest) step [s].
        freeze: the radius below which a curve is frozen (0: integrate every curve) [m].
        rtol: relative error per step.
        atol: absolute error per step [m].
        max_iter: bound on the number of steps (bounded work); curves not finished get inf.
    """
    x = np.asarray(x0, dtype=float).copy()
    dist = np.linalg.norm(x, axis=1)
    active = np.flatnonzero(~(dist < freeze))
    xa = x[active]
    ta = np.zeros(active.size)
    ha = np.full(active.size, float(dt))
    for _ in range(max_iter):
        if not active.size:
            break
        h = np.minimum(ha, t_max - ta)[:, None]
        k1 = flow(xa)
        k2 = flow(xa + 0.5 * h * k1)
        k3 = flow(xa + 0.75 * h * k2)
        x3 = xa + h * (2.0 * k1 + 3.0 * k2 + 4.0 * k3) / 9.0
        k4 = flow(x3)
        x2 = xa + h * (7.0 * k1 / 24.0 + k2 / 4.0 + k3 / 3.0 + k4 / 8.0)
        err = np.linalg.norm(x3 - x2, axis=1)
        tol = atol + rtol * np.linalg.norm(xa, axis=1)
        ok = err <= tol
        xa = np.where(ok[:, None], x3, xa)
        ta = np.where(ok, ta + h[:, 0], ta)
        factor = np.clip(0.9 * (tol / np.maximum(err, 1e-300)) ** (1.0 / 3.0), 0.2, 5.0)
        ha = np.minimum(ha * factor, dt)
        r = np.linalg.norm(xa, axis=1)
        bad = ~np.isfinite(r)
        dist[active] = np.where(bad, np.inf, r)
        keep = ~(bad | (r < freeze) | (ta >= t_max - 1e-12))
        active, xa, ta, ha = active[keep], xa[keep], ta[keep], ha[keep]
    dist[active] = np.inf  # not finished within max_iter
    return dist


def freeze_radius(P: np.ndarray, tol: float) -> float:
    """Radius r' such that a V = x^T P x trajectory inside it never leaves the ball ``tol`` [m].

    Args:
        P: the Lyapunov matrix (symmetric positive definite).
        tol: the ball's radius [m].
    """
    lam = np.linalg.eigvalsh(P)
    return 0.5 * tol * float(np.sqrt(lam[0] / lam[-1]))


def grid_starts(pos: np.ndarray, n: int = 10, grow: float = 0.5) -> np.ndarray:
    """An n x n grid over the bounding box of the samples enlarged by ``grow`` (2-D) [m].

    Args:
        pos: demonstration positions, shape (N, 2) [m].
        n: points per axis.
        grow: the enlargement of the box's size (0.5: 50 % larger, about its centre).
    """
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo) * (1.0 + grow)
    u = np.linspace(-1.0, 1.0, n)
    g0, g1 = np.meshgrid(u, u, indexing="ij")
    return c + np.column_stack([g0.ravel(), g1.ravel()]) * h


def dtw(a: np.ndarray, b: np.ndarray) -> float:
    """Dynamic time warping distance: mean point distance along the optimal alignment [m].

    The classic recurrence D(i, j) = |a_i - b_j| + min(D(i-1, j), D(i, j-1), D(i-1, j-1));
    the result is D(end, end) divided by the length of the optimal warping path.

    Args:
        a: a trajectory, shape (n, d) [m].
        b: another, shape (m, d) [m].
    """
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2).tolist()
    n, m = len(cost), len(cost[0])
    inf = float("inf")
    prev_d = [0.0] + [inf] * m  # row i-1 of D (D[0][0] = 0)
    prev_l = [0.0] * (m + 1)
    for i in range(1, n + 1):
        row = cost[i - 1]
        cur_d = [inf] * (m + 1)
        cur_l = [0.0] * (m + 1)
        for j in range(1, m + 1):
            d_diag, d_up, d_left = prev_d[j - 1], prev_d[j], cur_d[j - 1]
            if d_diag <= d_up and d_diag <= d_left:
                best, length = d_diag, prev_l[j - 1]
            elif d_up <= d_left:
                best, length = d_up, prev_l[j]
            else:
                best, length = d_left, cur_l[j - 1]
            cur_d[j] = row[j - 1] + best
            cur_l[j] = length + 1.0
        prev_d, prev_l = cur_d, cur_l
    return float(prev_d[m] / prev_l[m])

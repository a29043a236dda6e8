"""Least squares on Pinocchio's joint-torque regressor plus armature and friction columns.

The model (2) with armature and Coulomb friction is linear in its parameters::

    tau = Y(q, q', q'') pi + diag(q'') I_a + diag(q') F_v + diag(sgn q') F_c

with ``Y = pinocchio.computeJointTorqueRegressor`` and pi the 10 dynamic parameters of each
moving body (m, m c, I about the joint frame: ``Inertia.toDynamicParameters`` order). The fit
(:func:`fit`) works from the **measured positions and the commanded torques only**:

1. *Zero-phase smoothing, offline* (:func:`smooth`): q', q'' are the first and second
   derivatives of a centred Savitzky-Golay polynomial (``scipy.signal.savgol_filter``, order
   :data:`SG_ORDER`, window :data:`SG_WINDOW` [s]) of the positions: a symmetric filter, so no
   phase lag. The commanded torque, held over each period, is centred on the sample
   ((tau_k-1 + tau_k) / 2) and passed through the same filter, so both sides of the regression
   see the same low-pass. The first and last half window are dropped.
2. *Rows*: one per joint and kept sample; a joint's row is dropped where |q'_i| <
   :data:`DWELL_SPEED` (a stiction-like or soft-constraint friction is not F_c sgn q' near
   zero speed; the excitation keeps each joint above it most of the time).
3. *Structure* (what no motion can separate): the columns, scaled to unit norm over random
   states (this scaling is used throughout), have a row space computed by SVD; a direction
   outside it is not identifiable from joint torques at all (e.g. the first link's mass of a
   fixed-base arm, or the armature of joint 1 beside the first link's inertia about that
   axis).
4. *The fit*: the residual of the prior (the scenario's model) is regressed on the structural
   row space restricted to the parameters being fitted (``all`` or ``drive``: armature and
   friction only); directions whose singular value is below 1 / :data:`COND_MAX` of the
   largest are *not excited* (kept at the prior, named: exit 3). The condition number is that
   of the column-scaled, structure-restricted regressor.
5. *Physical consistency* (:func:`project_physical`): each body's (m, m c, I) is projected to a
   physical one (mass >= a floor, the second moment of mass about the centre of mass
   positive semidefinite, which is the triangle inequality of the principal moments), and
   armature, F_v, F_c are clipped at 0.

Standard errors: sigma^2 (A^T A)^+ mapped back to the parameters, sigma^2 = |r|^2 / (N - rank)
(the usual least-squares estimate; the rows are not independent after smoothing, so they are
optimistic by about the square root of the window in samples).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

#: Savitzky-Golay window [s] and polynomial order
SG_WINDOW = 0.051
SG_ORDER = 4
#: joint rows slower than this [rad/s] are dropped (Coulomb friction is not a sign there: on
#: MuJoCo's soft-constraint friction loss, rows down to 0.05 rad/s biased F_c of the Panda's
#: joint 4 by -2 % and its F_v by +0.036 N m s/rad; from 0.2 rad/s both are within 0.2 %)
DWELL_SPEED = 0.2
#: directions with sigma < sigma_max / COND_MAX are not excited
COND_MAX = 1.0e3
#: relative singular value below which a direction is structurally absent
STRUCTURE_RTOL = 1.0e-9
#: a parameter counts as unidentified when this much of its unit vector lies outside the
#: identified directions (scaled coordinates)
UNIDENTIFIED = 0.5
#: random states of the structural analysis (per parameter)
STRUCTURE_SAMPLES = 4
#: mass floor [kg] and second-moment floor [kg m^2] of the physical projection
MASS_FLOOR = 1.0e-4
MOMENT_FLOOR = 1.0e-8

#: names of Pinocchio's 10 dynamic parameters of a body, in its order
INERTIAL = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
DRIVE = ("armature", "viscous", "coulomb")
MODES = ("all", "drive")


class Smoothed(NamedTuple):
    """Positions, velocities, accelerations and torques after zero-phase smoothing, (N, n)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray


class Fit(NamedTuple):
    """The identified parameters.

    Attributes:
        theta: every parameter (13 n,): n x 10 inertial, then armature, viscous, Coulomb.
        std_error: standard errors (13 n,) [parameter units]; NaN where not identified.
        names: parameter names (13 n,), e.g. ``panda_link3.m``, ``panda_joint3.coulomb``.
        prior: the prior (the model's) parameters (13 n,).
        condition_number: of the scaled, structure-restricted regressor (inf: rank lost).
        structural: names of the fitted parameters no motion can identify on their own.
        unexcited: names of the parameters this excitation did not identify (exit 3).
        residual_rms: torque residual RMS per joint [N m].
        rows: regression rows used.
        projected: whether the physical projection changed the inertial parameters.
    """

    theta: np.ndarray
    std_error: np.ndarray
    names: tuple[str, ...]
    prior: np.ndarray
    condition_number: float
    structural: tuple[str, ...]
    unexcited: tuple[str, ...]
    residual_rms: np.ndarray
    rows: int
    projected: bool


def parameter_names(robot: Any) -> tuple[str, ...]:
    """Names of the 13 n parameters: ``<link>.<m|mx|...|Izz>`` then ``<joint>.<drive>``."""
    from pvfc.sim.mismatch import moving_links

    links = moving_links(robot)
    out = [f"{link}.{p}" for link in links for p in INERTIAL]
    for kind in DRIVE:
        out += [f"{j}.{kind}" for j in robot.joint_names]
    return tuple(out)


def prior_parameters(robot: Any) -> np.ndarray:
    """The robot's own parameters (13 n,) in :func:`parameter_names` order."""
    model = robot.model
    inertial = np.concatenate([np.asarray(model.inertias[j].toDynamicParameters()).ravel()
                               for j in range(1, model.njoints)])
    return np.concatenate([inertial, robot.armature, robot.F_v, robot.F_c])


def smooth(q: np.ndarray, tau: np.ndarray, period: float,
           window: float = SG_WINDOW) -> Smoothed:
    """Zero-phase Savitzky-Golay smoothing and differentiation (module docstring, step 1).

    Args:
        q: measured positions (N, n) [rad].
        tau: commanded torques (N, n) [N m], tau_k held over [t_k, t_k+1).
        period: sample period T [s].
        window: the filter's window [s] (made an odd number of samples > SG_ORDER).

    Returns:
        :class:`Smoothed` with the first and last half window dropped.
    """
    from scipy.signal import savgol_filter

    w = max(int(round(window / period)) | 1, SG_ORDER + 2 | 1)
    if q.shape[0] < 3 * w:
        from pvfc.exceptions import ConfigError

        raise ConfigError(f"identify: {q.shape[0]} samples are too few for the {w}-sample "
                          "smoothing window; lengthen the excitation")
    tc = tau.copy()
    tc[1:] = 0.5 * (tau[1:] + tau[:-1])
    kw = {"window_length": w, "polyorder": SG_ORDER, "axis": 0, "mode": "interp"}
    qs = savgol_filter(q, **kw)
    qd = savgol_filter(q, deriv=1, delta=period, **kw)
    qdd = savgol_filter(q, deriv=2, delta=period, **kw)
    ts = savgol_filter(tc, **kw)
    h = w // 2 + 1
    return Smoothed(qs[h:-h], qd[h:-h], qdd[h:-h], ts[h:-h])


def regressor(robot: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
              sign: np.ndarray | None = None) -> np.ndarray:
    """Stacked regressor (N n, 13 n): Pinocchio's Y, then diag(q''), diag(q'), diag(sgn q').

    Rows are sample-major (sample k, joint i at row k n + i). ``sign`` replaces sgn q' (e.g.
    a smooth sign) when given.
    """
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    cmap = robot._cmap
    N, n = q.shape
    W = np.zeros((N * n, 13 * n))
    s = np.sign(qd) if sign is None else sign
    idx = np.arange(n)
    for k in range(N):
        Y = pin.computeJointTorqueRegressor(model, data, cmap.to_config(q[k]), qd[k], qdd[k])
        rows = slice(k * n, (k + 1) * n)
        W[rows, : 10 * n] = Y
        W[k * n + idx, 10 * n + idx] = qdd[k]
        W[k * n + idx, 11 * n + idx] = qd[k]
        W[k * n + idx, 12 * n + idx] = s[k]
    return W


def _columns(n: int, mode: str) -> np.ndarray:
    """Indices of the fitted parameters (``all``: every one; ``drive``: armature, friction)."""
    return np.arange(13 * n) if mode == "all" else np.arange(10 * n, 13 * n)


def _structure(robot: Any, cols: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Column scales (len(cols),) and a basis (len(cols), r) of the identifiable directions.

    Both from the regressor at random states, the basis orthonormal in the scaled coordinates.
    The scale of a column is its norm over the random states (a parameter's typical torque
    per unit); a column that is zero there is structurally absent (scale 1, outside the basis).
    """
    rng = np.random.default_rng([seed, 2828])
    n = robot.n
    N = max(8, STRUCTURE_SAMPLES * len(cols) // n + 1)
    lo = np.where(np.isfinite(robot.position_lower), robot.position_lower, -math.pi)
    hi = np.where(np.isfinite(robot.position_upper), robot.position_upper, math.pi)
    q = rng.uniform(lo, hi, size=(N, n))
    qd = rng.uniform(-2.0, 2.0, size=(N, n))
    qdd = rng.uniform(-5.0, 5.0, size=(N, n))
    W = regressor(robot, q, qd, qdd)[:, cols]
    norms = np.linalg.norm(W, axis=0)
    present = norms > STRUCTURE_RTOL * max(1e-300, float(norms.max()))
    scale = np.where(present, norms, 1.0)
    Ws = np.where(present, W / scale, 0.0)
    _, s, Vt = np.linalg.svd(Ws, full_matrices=False)
    r = int(np.sum(s > STRUCTURE_RTOL * s[0])) if s.size and s[0] > 0 else 0
    return scale, Vt[:r].T


def fit(robot: Any, data: Smoothed, mode: str = "all", dwell: float = DWELL_SPEED,
        cond_max: float = COND_MAX) -> Fit:
    """Identify the parameters from smoothed data (module docstring, steps 2-5).

    Args:
        robot: the prior model (its inertias, armature and friction; the joints' names).
        data: :func:`smooth`'s output.
        mode: ``all`` (inertias, armature, friction) or ``drive`` (armature and friction; the
            inertias kept at the prior's).
        dwell: joint rows slower than this [rad/s] are dropped.
        cond_max: directions weaker than sigma_max / cond_max are not excited.
    """
    n = robot.n
    names = parameter_names(robot)
    prior = prior_parameters(robot)
    cols = _columns(n, mode)
    W_all = regressor(robot, data.q, data.qd, data.qdd)
    y_all = data.tau.reshape(-1)
    keep = (np.abs(data.qd) >= dwell).reshape(-1)
    W, y = W_all[keep], y_all[keep]
    r = y - W @ prior  # what the prior does not explain
    A = W[:, cols]
    scale, B = _structure(robot, cols)  # identifiable directions, scaled coordinates
    As = A / scale
    structural = _unidentified(B, cols, names)
    M = As @ B
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    good = s > s[0] / cond_max if s.size else np.zeros(0, bool)
    cond = float(s[0] / s[-1]) if s.size and s[-1] > 0 else math.inf
    V = Vt[good].T
    coef = V @ ((U[:, good].T @ r) / s[good])
    delta_scaled = B @ coef
    G = B @ V  # the identified directions
    unexcited = tuple(x for x in _unidentified(G, cols, names) if x not in structural)
    theta = prior.copy()
    theta[cols] += delta_scaled / scale
    res = r - As @ delta_scaled
    dof = max(1, res.size - int(good.sum()))
    sigma2 = float(res @ res) / dof
    cov_scaled = G @ np.diag(1.0 / s[good] ** 2) @ G.T * sigma2
    se = np.full(theta.size, np.nan)
    se[cols] = np.sqrt(np.maximum(np.diag(cov_scaled), 0.0)) / scale
    lost = set(structural) | set(unexcited)
    for k in cols:
        if names[k] in lost:
            se[k] = np.nan
    theta, projected = project_physical(theta, n, mode)
    # residual per joint after the projection, on every row kept
    res_all = (y - W @ theta)
    joint = np.tile(np.arange(n), data.q.shape[0])[keep]
    rms = np.array([math.sqrt(float(np.mean(res_all[joint == i] ** 2)))
                    if np.any(joint == i) else math.nan for i in range(n)])
    return Fit(theta, se, names, prior, cond, structural, unexcited, rms, int(y.size),
               projected)


def _unidentified(G: np.ndarray, cols: np.ndarray, names: tuple[str, ...]) -> tuple[str, ...]:
    """Fitted parameters whose unit vector lies mostly outside span(G) (scaled coordinates)."""
    inside = np.sum(G**2, axis=1) if G.size else np.zeros(len(cols))
    return tuple(names[c] for c, f in zip(cols, inside, strict=True)
                 if math.sqrt(max(0.0, 1.0 - f)) > UNIDENTIFIED)


def project_physical(theta: np.ndarray, n: int, mode: str = "all") -> tuple[np.ndarray, bool]:
    """The nearest physical parameters (module docstring, step 5); and whether any changed.

    A body's second moment of mass about its centre of mass, Sigma = tr(I_c)/2 1 - I_c, must
    be positive semidefinite (then the principal moments meet the triangle inequality); its
    eigenvalues are floored at :data:`MOMENT_FLOOR`, the mass at :data:`MASS_FLOOR`.
    """
    out = theta.copy()
    changed = False
    if mode == "all":
        for i in range(n):
            p = out[10 * i : 10 * i + 10]
            m = p[0]
            if m < MASS_FLOOR:
                m, changed = MASS_FLOOR, True
            c = p[1:4] / m
            I0 = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
            cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
            Ic = I0 + m * cx @ cx  # I about the centre of mass
            S = 0.5 * np.trace(Ic) * np.eye(3) - Ic
            lam, E = np.linalg.eigh(0.5 * (S + S.T))
            if np.any(lam < MOMENT_FLOOR) or m != p[0]:
                changed = True
                lam = np.maximum(lam, MOMENT_FLOOR)
                S = E @ np.diag(lam) @ E.T
                Ic = np.trace(S) * np.eye(3) - S
                I0 = Ic - m * cx @ cx
                out[10 * i : 10 * i + 10] = [m, *(m * c), I0[0, 0], I0[0, 1], I0[1, 1],
                                             I0[0, 2], I0[1, 2], I0[2, 2]]
    drive = out[10 * n :]
    if np.any(drive < 0):
        changed = True
        out[10 * n :] = np.maximum(drive, 0.0)
    return out, changed

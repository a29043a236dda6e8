"""Compiled kernels of the control law: damped pseudoinverse, omega_d, omega_d*', torque, xi.

The same formulas as :mod:`pvfc.dls` and :class:`pvfc.controller.VelocityFieldController`
(cited beside each kernel), on the flat arrays laid out by :mod:`pvfc.kernels.step`:

* ``ci`` (int64): sizes, flags and offsets (the ``I_*`` indices below), then the task rows;
* ``buf`` (float64): ``cf = buf[:ci[I_CFLEN]]``, the constants (damping, gains, limits, the
  estimator's and the field's parameters), then ``work``: J, G, u, dv/dy, ... of the current
  step, the estimator's state, and the eigenvectors of J J^T kept from the previous step (the
  warm start of the m >= 4 solver). One array: every argument costs the dispatcher ~50 ns.
* the field program's rows are stored in ``ci`` too (``ci[I_PROG]``, ``ci[I_NPROG]`` rows);
* ``io`` (float64): the step's products, ``v (m) | y (ny) | omega_d (n) | omega_d*' (n) |
  xi (n) | tau (n)`` (:func:`io_layout`): a fresh array per call of the step (its outputs are
  views of it), one persistent array in the fused simulation loop (:mod:`pvfc.kernels.period`).

Status codes: 0 ok; 3 non-finite q; 2 singular J with damping off (SingularityError); 10 + s
a field status s (the caller re-runs the reference, which raises the typed error).
"""

from __future__ import annotations

import math

import numpy as np

from pvfc.kernels._fieldk import SCRATCH as FIELD_SCRATCH
from pvfc.kernels._fieldk import field_eval
from pvfc.kernels._numba import numba_module
from pvfc.kernels.codes import (
    EST_DIFFERENCE,
    EST_DIRTY_DERIVATIVE,
    EST_FILTER_EULER,
    EST_FILTER_IMPLICIT,
)

_nb = numba_module()
_jit = _nb.njit(cache=True, error_model="numpy")

# ---- ci layout (pvfc.kernels.step builds it)
I_N, I_M, I_NY, I_POSE, I_POSTURE, I_EST, I_FIELD, I_LIMIT = 0, 1, 2, 3, 4, 5, 6, 7
I_FRICTION, I_SATURATE = 8, 9
I_KV, I_FV, I_LIM, I_EPAR, I_POST = 10, 11, 12, 13, 14  # offsets into cf
I_WJ, I_WG, I_WU, I_WJV, I_WUM, I_WW0, I_WZ, I_WJD, I_WV, I_WS, I_WEST = (
    15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25)  # offsets into work
I_CFLEN, I_PROG, I_NPROG = 26, 27, 28  # length of cf in buf; the field program in ci
I_KZ, I_VLIM, I_WWF = 29, 30, 31  # null-space gains K_z and velocity limit (cf); omega_free (work)
I_WX = 32  # scratch (work): J J^T, V^T A V's two factors, omega_d*' before scaling, the field's
I_ROWS = 33
# ---- cf scalars
C_EPS, C_LAM = 0, 1
# ---- work scalars
W_SIGMA, W_LAM2, W_COEF, W_LAM2DOT, W_WARM, W_SCALE, W_SCALED = 0, 1, 2, 3, 4, 5, 6
# pvfc.limits.velocity_limit: P_NORM, R_ONSET, CEILING (the step checks they agree)
P_NORM = 16
R_ONSET = 0.8
CEILING = 0.95

SINGULAR_RTOL = 1e-14  # pvfc.dls.SINGULAR_RTOL
_TWO_PI_3 = 2.0 * math.pi / 3.0


@_jit
def _mv(A, x):
    """A x for small A (plain loops: no BLAS call on a handful of entries)."""
    r, c = A.shape
    out = np.empty(r)
    for i in range(r):
        acc = 0.0
        for j in range(c):
            acc += A[i, j] * x[j]
        out[i] = acc
    return out


@_jit
def _mtv(A, x):
    """A^T x for small A."""
    r, c = A.shape
    out = np.zeros(c)
    for i in range(r):
        xi = x[i]
        for j in range(c):
            out[j] += A[i, j] * xi
    return out


@_jit
def _aat(J, out):
    """J J^T for small J, into out (m, m)."""
    m, n = J.shape
    for i in range(m):
        for k in range(i, m):
            acc = 0.0
            for j in range(n):
                acc += J[i, j] * J[k, j]
            out[i, k] = acc
            out[k, i] = acc
    return out


@_jit
def _vtav(V, A, T, B):
    """V^T A V for small square V, A, into B (T: scratch of the same shape)."""
    m = V.shape[0]
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += A[i, k] * V[k, j]
            T[i, j] = acc
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += V[k, i] * T[k, j]
            B[i, j] = acc
    return B


@_jit
def _schedule(s2, sigma, trace, eps, lam_max):
    """pvfc.dls._schedule: (lambda^2, dlambda2_coef, status)."""
    if sigma >= eps:
        if eps == 0.0 and s2 <= SINGULAR_RTOL * max(trace, 1e-300):
            return 0.0, 0.0, 2
        return 0.0, 0.0, 0
    r = 1.0 - s2 / (eps * eps)
    return lam_max * lam_max * r * r, -4.0 * lam_max * lam_max * r / (eps * eps), 0


@_jit
def _jacobi(a, V, m):
    """Cyclic Jacobi on the symmetric a (m, m) in place (-> diagonal), rotations into V."""
    for _ in range(60):
        off = 0.0
        dg = 0.0
        for p in range(m):
            dg += a[p, p] * a[p, p]
            for q in range(p + 1, m):
                off += a[p, q] * a[p, q]
        if off <= 1e-34 * dg or off == 0.0:
            return
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                if abs(theta) > 1e150:
                    t = 0.5 / theta
                else:
                    t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(m):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(m):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq


@_jit
def _gram_eig(JJt, G, um, work, V, m, eps, lam_max, X):
    """m >= 3 general case of pvfc.dls.damped_gram (eigen-decomposition of J J^T).

    Jacobi sweeps on V^T (J J^T) V with V the previous step's eigenvectors (1-2 sweeps in
    steady operation); from scratch (V = I) on the first call.
    """
    if work[W_WARM] == 0.0:
        for i in range(m):
            for j in range(m):
                V[i, j] = 1.0 if i == j else 0.0
        work[W_WARM] = 1.0
    mm = m * m
    B = _vtav(V, JJt, X[mm : 2 * mm].reshape(m, m), X[2 * mm : 3 * mm].reshape(m, m))
    for i in range(m):  # exact symmetry for the sweeps
        for j in range(i + 1, m):
            x = 0.5 * (B[i, j] + B[j, i])
            B[i, j] = x
            B[j, i] = x
    _jacobi(B, V, m)
    imin = 0
    for i in range(1, m):
        if B[i, i] < B[imin, imin]:
            imin = i
    trace = 0.0
    for i in range(m):
        trace += JJt[i, i]
    s2 = max(B[imin, imin], 0.0)
    sigma = math.sqrt(s2)
    lam2, coef, st = _schedule(s2, sigma, trace, eps, lam_max)
    if st != 0:
        return sigma, lam2, coef, st
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += V[i, k] * (1.0 / (B[k, k] + lam2)) * V[j, k]
            G[i, j] = acc
    for i in range(m):
        um[i] = V[i, imin]
    return sigma, lam2, coef, 0


@_jit
def _gram(J, G, um, work, V, m, eps, lam_max, X):
    """pvfc.dls.damped_gram into G (m, m) and um (m,); returns (sigma, lambda2, coef, status).

    X: scratch of 3 m^2 floats (J J^T, then the eigen-solver's products).
    """
    JJt = _aat(J, X[: m * m].reshape(m, m))
    if m == 2:  # pvfc.dls.gram2_scalar
        a, b, c = JJt[0, 0], JJt[0, 1], JJt[1, 1]
        mean = 0.5 * (a + c)
        rad = math.hypot(0.5 * (a - c), b)
        s2 = mean - rad
        if s2 < 0.0:
            s2 = 0.0
        sigma = math.sqrt(s2)
        if sigma >= eps and eps > 0.0:
            lam2 = 0.0
            coef = 0.0
        else:
            lam2, coef, st = _schedule(s2, sigma, a + c, eps, lam_max)
            if st != 0:
                return sigma, lam2, coef, st
        a2, c2 = a + lam2, c + lam2
        det = a2 * c2 - b * b
        um[0] = 0.0
        um[1] = 0.0
        if coef != 0.0:
            if abs(s2 - a) + abs(b) > abs(s2 - c):
                v1, v2 = b, s2 - a
            else:
                v1, v2 = s2 - c, b
            nv = math.hypot(v1, v2)
            if nv > 0:
                um[0], um[1] = v1 / nv, v2 / nv
            else:
                um[0], um[1] = 1.0, 0.0
        G[0, 0] = c2 / det
        G[0, 1] = -b / det
        G[1, 0] = -b / det
        G[1, 1] = a2 / det
        return sigma, lam2, coef, 0
    if m == 1:
        s2 = JJt[0, 0]
        sigma = math.sqrt(max(s2, 0.0))
        lam2, coef, st = _schedule(s2, sigma, s2, eps, lam_max)
        G[0, 0] = 1.0 / (s2 + lam2)
        um[0] = 1.0
        return sigma, lam2, coef, st
    if m == 3:  # pvfc.dls._gram3_undamped
        a, d, e = JJt[0, 0], JJt[0, 1], JJt[0, 2]
        b, f, c = JJt[1, 1], JJt[1, 2], JJt[2, 2]
        p1 = d * d + e * e + f * f
        tr = a + b + c
        if p1 == 0.0:
            s2 = min(a, b, c)
        else:
            qm = tr / 3.0
            aq, bq, cq = a - qm, b - qm, c - qm
            p = math.sqrt((aq * aq + bq * bq + cq * cq + 2.0 * p1) / 6.0)
            detB = (aq * (bq * cq - f * f) - d * (d * cq - f * e) + e * (d * f - bq * e)) / (
                p * p * p)
            r = min(max(0.5 * detB, -1.0), 1.0)
            s2 = qm + 2.0 * p * math.cos(math.acos(r) / 3.0 + _TWO_PI_3)
        s2 = max(s2, 0.0)
        sigma = math.sqrt(s2)
        if sigma >= eps:
            _, _, st = _schedule(s2, sigma, tr, eps, 0.0)
            if st != 0:
                return sigma, 0.0, 0.0, st
            c00, c01, c02 = b * c - f * f, e * f - d * c, d * f - b * e
            c11, c12, c22 = a * c - e * e, d * e - a * f, a * b - d * d
            det = a * c00 + d * c01 + e * c02
            k = 1.0 / det
            G[0, 0], G[0, 1], G[0, 2] = c00 * k, c01 * k, c02 * k
            G[1, 0], G[1, 1], G[1, 2] = c01 * k, c11 * k, c12 * k
            G[2, 0], G[2, 1], G[2, 2] = c02 * k, c12 * k, c22 * k
            return sigma, 0.0, 0.0, 0
    return _gram_eig(JJt, G, um, work, V, m, eps, lam_max, X)


def scratch_size(n: int, m: int) -> int:
    """Floats of the work's scratch (``ci[I_WX]``): 3 m^2 (Gram), n (omega_d*'), the field's."""
    return 3 * m * m + n + FIELD_SCRATCH


def io_layout(n: int, m: int, ny: int) -> dict[str, slice]:
    """The slices of ``io`` (see the module docstring) for n joints, m task and ny y entries."""
    o = {"v": (0, m), "y": (m, m + ny)}
    b = m + ny
    for i, name in enumerate(("omega_d", "omega_d_dot", "xi", "tau")):
        o[name] = (b + i * n, b + (i + 1) * n)
    return {k: slice(*v) for k, v in o.items()}


@_jit
def resolve(ci, buf, q, J6, H, io):
    """Kinematic control (15): J rows, y, field, G, omega_d (+ posture); returns a status.

    ``VelocityFieldController.resolve``; writes v, y and omega_d into ``io``. With
    ``ci[I_FIELD] == 0`` the field was evaluated in Python: v holds v(y) and the work's dv/dy
    block holds its Jacobian.
    """
    n, m = ci[I_N], ci[I_M]
    ny = ci[I_NY]
    v = io[:m]
    y = io[m : m + ny]
    wd = io[m + ny : m + ny + n]
    cf = buf[: ci[I_CFLEN]]
    work = buf[ci[I_CFLEN] :]
    total = 0.0
    for j in range(n):
        total += q[j]
    if not math.isfinite(total):
        return 3
    J = work[ci[I_WJ] : ci[I_WJ] + m * n].reshape(m, n)
    for r in range(m):
        row = ci[I_ROWS + r]
        for j in range(n):
            J[r, j] = J6[row, j]
    if ci[I_POSE]:
        for i in range(3):
            y[i] = H[i, 3]
        for i in range(3):
            for j in range(3):
                y[3 + 3 * i + j] = H[i, j]
    else:
        for r in range(m):
            y[r] = H[ci[I_ROWS + r], 3]
    Jv = work[ci[I_WJV] : ci[I_WJV] + m * m].reshape(m, m)
    if ci[I_FIELD]:
        fprog = ci[ci[I_PROG] : ci[I_PROG] + 5 * ci[I_NPROG]].reshape(ci[I_NPROG], 5)
        mm = m * m
        fs = work[ci[I_WX] + 3 * mm + n : ci[I_WX] + 3 * mm + n + FIELD_SCRATCH]
        st = field_eval(fprog, cf, y, v, Jv, fs)
        if st != 0:
            return 10 + st
    G = work[ci[I_WG] : ci[I_WG] + m * m].reshape(m, m)
    um = work[ci[I_WUM] : ci[I_WUM] + m]
    V = work[ci[I_WV] : ci[I_WV] + m * m].reshape(m, m)
    X = work[ci[I_WX] : ci[I_WX] + 3 * m * m]
    sigma, lam2, coef, st = _gram(J, G, um, work, V, m, cf[C_EPS], cf[C_LAM], X)
    work[W_SIGMA] = sigma
    work[W_LAM2] = lam2
    work[W_COEF] = coef
    if st != 0:
        return st
    u = work[ci[I_WU] : ci[I_WU] + m]
    w0 = work[ci[I_WW0] : ci[I_WW0] + n]
    for i in range(m):
        acc = 0.0
        for k in range(m):
            acc += G[i, k] * v[k]
        u[i] = acc
    for j in range(n):
        acc = 0.0
        for r in range(m):
            acc += J[r, j] * u[r]
        w0[j] = acc
        wd[j] = acc
    if ci[I_POSTURE]:
        # omega_d += z - J^T G J z, z = K_z (q_z - q): the posture term and the joint-limit
        # avoidance in one diagonal gain (VelocityFieldController._null_space_terms)
        z = work[ci[I_WZ] : ci[I_WZ] + n]
        kz = ci[I_KZ]
        po = ci[I_POST]
        for j in range(n):
            z[j] = cf[kz + j] * (cf[po + j] - q[j])
        t = _mv(G, _mv(J, z))
        for j in range(n):
            acc = 0.0
            for r in range(m):
                acc += J[r, j] * t[r]
            wd[j] = wd[j] + z[j] - acc
    # joint velocity limit (pvfc.limits.VelocityLimit): omega_s = s(omega_d) omega_d; the
    # unscaled omega_d is kept (work[I_WWF]) with ds/d omega_d (after it) for accelerate
    work[W_SCALE] = 1.0
    work[W_SCALED] = 0.0
    if ci[I_LIMIT]:
        wf = work[ci[I_WWF] : ci[I_WWF] + n]
        gs = work[ci[I_WWF] + n : ci[I_WWF] + 2 * n]
        for j in range(n):
            wf[j] = wd[j]
        sc = _velocity_scale(cf[ci[I_VLIM] : ci[I_VLIM] + 2 * n], wd, gs, n)
        if sc < 1.0:
            work[W_SCALE] = sc
            work[W_SCALED] = 1.0
            for j in range(n):
                wd[j] = sc * wd[j]
    return 0


@_jit
def _velocity_scale(par, w, grad, n):
    """pvfc.limits.VelocityLimit.scale: s(omega) (1: unscaled) and ds/d omega into grad.

    par = (1 / omega_max (0 where no limit), the pass speeds) (2 n).
    """
    fast = True
    for j in range(n):  # every joint below its pass speed: r <= r_0 surely
        p = par[n + j]
        if w[j] > p or w[j] < -p:
            fast = False
            break
    if fast:
        return 1.0
    mx = 0.0
    for j in range(n):
        x = abs(w[j] * par[j])
        if x > mx:
            mx = x
    if mx == 0.0:
        return 1.0
    acc = 0.0
    for j in range(n):
        xn = w[j] * par[j] / mx
        xp = xn ** (P_NORM - 1.0)
        grad[j] = xp
        acc += xp * xn
    r = mx * acc ** (1.0 / P_NORM)
    if r <= R_ONSET:
        return 1.0
    k = (mx / r) ** (P_NORM - 1.0)
    wid = CEILING - R_ONSET
    th = math.tanh((r - R_ONSET) / wid)
    sig = R_ONSET + wid * th
    dsig = 1.0 - th * th
    c = (dsig * r - sig) / (r * r)
    for j in range(n):
        grad[j] = c * (k * grad[j] * par[j])
    return sig / r


@_jit
def _implicit_root(z, b, c, tol):
    """pvfc.estimators.filter._implicit_root: z + c tanh(z) = b by safeguarded Newton."""
    lo = b / (1.0 + c)
    if lo > b:
        lo, hi = b, lo
    else:
        hi = b
    t = math.tanh(z)
    s = 1.0 - t * t
    z = (b - c * (t - s * z)) / (1.0 + c * s)
    left = 60
    while left:
        left -= 1
        z = lo if z < lo else hi if z > hi else z
        t = math.tanh(z)
        dz = (z + c * t - b) / (1.0 + c * (1.0 - t * t))
        z -= dz
        if abs(dz) <= tol * (1.0 + abs(z)):
            break
    return lo if z < lo else hi if z > hi else z


@_jit
def _estimator_update(code, par, st, q, wd, dt, xi, n):
    """The discrete updates of the kernel-capable estimators (pvfc.estimators)."""
    # PositionFilter: st = xi (n), q_prev (n), T_prev, a T (n)
    if code == EST_FILTER_IMPLICIT or code == EST_FILTER_EULER:
        if dt > 0.0:
            if code == EST_FILTER_EULER:
                for i in range(n):
                    z = st[i]
                    st[i] = z - par[i] * (dt * (math.tanh(z) - wd[i]) + (q[i] - st[n + i]))
            else:
                if dt != st[2 * n]:
                    st[2 * n] = dt
                    for i in range(n):
                        st[2 * n + 1 + i] = par[i] * dt
                tol = par[n]
                for i in range(n):
                    z = st[i]
                    st[i] = _implicit_root(z, z + par[i] * (dt * wd[i] - (q[i] - st[n + i])),
                                           st[2 * n + 1 + i], tol)
            for i in range(n):
                st[n + i] = q[i]
        for i in range(n):
            xi[i] = st[i]
    elif code == EST_DIFFERENCE:  # BackwardDifference: st = q_prev (n), vartheta (n)
        if dt > 0.0:
            for i in range(n):
                st[n + i] = (q[i] - st[i]) / dt
                st[i] = q[i]
        for i in range(n):
            xi[i] = wd[i] - st[n + i]
    elif code == EST_DIRTY_DERIVATIVE:  # DirtyDerivative: st = z (n), T_prev, a T (n), 1 + a T (n)
        if dt > 0.0:
            if dt != st[n]:
                st[n] = dt
                for i in range(n):
                    st[n + 1 + i] = par[i] * dt
                    st[2 * n + 1 + i] = 1.0 + st[n + 1 + i]
            for i in range(n):
                st[i] = (st[i] + st[n + 1 + i] * q[i]) / st[2 * n + 1 + i]
        for i in range(n):
            xi[i] = wd[i] - par[i] * (q[i] - st[i])


@_jit
def accelerate(ci, buf, q, Jd6, io, dt):
    """The estimator's xi (20), then omega_d*' (``desired_acceleration``, analytic J'^+).

    omega_d*' = r + J^T G (Jv ydot_d - Jdot w0 - J r - lambda2' u), r = Jdot^T u, plus the
    posture term's derivative; reads omega_d from ``io``, writes xi and omega_d*' there. With
    ``ci[I_EST] == 0`` xi was computed in Python (and is in ``io`` already).
    """
    n, m = ci[I_N], ci[I_M]
    b = m + ci[I_NY]
    wd = io[b : b + n]
    acc = io[b + n : b + 2 * n]
    xi = io[b + 2 * n : b + 3 * n]
    cf = buf[: ci[I_CFLEN]]
    work = buf[ci[I_CFLEN] :]
    code = ci[I_EST]
    if code != 0:
        ne = ci[I_WEST]
        _estimator_update(code, cf[ci[I_EPAR] :], work[ne:], q, wd, dt, xi, n)
    J = work[ci[I_WJ] : ci[I_WJ] + m * n].reshape(m, n)
    G = work[ci[I_WG] : ci[I_WG] + m * m].reshape(m, m)
    u = work[ci[I_WU] : ci[I_WU] + m]
    Jv = work[ci[I_WJV] : ci[I_WJV] + m * m].reshape(m, m)
    um = work[ci[I_WUM] : ci[I_WUM] + m]
    w0 = work[ci[I_WW0] : ci[I_WW0] + n]
    Jd = work[ci[I_WJD] : ci[I_WJD] + m * n].reshape(m, n)
    for r in range(m):
        row = ci[I_ROWS + r]
        for j in range(n):
            Jd[r, j] = Jd6[row, j]
    scaled = work[W_SCALED] != 0.0
    if scaled:
        # the unscaled command's derivative (Jd6 along it), then pvfc.limits.Limit.apply
        wd = work[ci[I_WWF] : ci[I_WWF] + n]
    S = work[ci[I_WS] : ci[I_WS] + 3 * m + n]
    ydot, t, sv, r = S[:m], S[m : 2 * m], S[2 * m : 3 * m], S[3 * m :]
    for i in range(m):
        acc_ = 0.0
        for j in range(n):
            acc_ += J[i, j] * wd[j]
        ydot[i] = acc_
    lam2dot = 0.0
    coef = work[W_COEF]
    if coef != 0.0:
        e = _mtv(J, um)
        de = _mv(Jd, e)
        acc2 = 0.0
        for i in range(m):
            acc2 += um[i] * de[i]
        lam2dot = coef * acc2
    work[W_LAM2DOT] = lam2dot
    for j in range(n):  # r = Jdot^T u
        acc_ = 0.0
        for i in range(m):
            acc_ += Jd[i, j] * u[i]
        r[j] = acc_
    for i in range(m):  # s = Jv ydot - Jdot w0 - J r (- lambda2' u)
        a1 = 0.0
        for k in range(m):
            a1 += Jv[i, k] * ydot[k]
        a2 = 0.0
        a3 = 0.0
        for j in range(n):
            a2 += Jd[i, j] * w0[j]
            a3 += J[i, j] * r[j]
        sv[i] = a1 - a2 - a3
        if lam2dot != 0.0:
            sv[i] -= lam2dot * u[i]
    for i in range(m):  # t = G s
        acc_ = 0.0
        for k in range(m):
            acc_ += G[i, k] * sv[k]
        t[i] = acc_
    a = work[ci[I_WX] + 3 * m * m : ci[I_WX] + 3 * m * m + n]  # scratch (omega_d*' unscaled)
    for j in range(n):  # a = r + J^T t
        acc_ = 0.0
        for i in range(m):
            acc_ += J[i, j] * t[i]
        a[j] = r[j] + acc_
    if ci[I_POSTURE]:
        # d/dt[(I - J^+ J) z] = -(Jdot^+ J + J^+ Jdot) z + (I - J^+ J) zdot, zdot = -k_N wd;
        # Jdot^+ p = Jdot^T g - J^T G (Jdot J^T g + J Jdot^T g + lambda2' g), g = G p
        z = work[ci[I_WZ] : ci[I_WZ] + n]
        kz = ci[I_KZ]
        zdot = np.empty(n)
        for j in range(n):
            zdot[j] = -cf[kz + j] * wd[j]
        g = _mv(G, _mv(J, z))
        rz = _mtv(Jd, g)
        h1 = _mv(Jd, _mtv(J, g))
        h2 = _mv(J, rz)
        for i in range(m):
            h1[i] = h1[i] + h2[i] + lam2dot * g[i]
        pz2 = _mtv(J, _mv(G, h1))
        t1 = _mtv(J, _mv(G, _mv(Jd, z)))
        t2 = _mtv(J, _mv(G, _mv(J, zdot)))
        for j in range(n):
            pz = rz[j] - pz2[j]
            a[j] = a[j] - pz - t1[j] + zdot[j] - t2[j]
    if scaled:  # omega_s*' = s^2 a + s (grad s . a) omega_d (pvfc.limits.Limit.apply)
        sc = work[W_SCALE]
        gs = work[ci[I_WWF] + n : ci[I_WWF] + 2 * n]
        ga = 0.0
        for j in range(n):
            ga += gs[j] * a[j]
        for j in range(n):
            acc[j] = (sc * sc) * a[j] + (sc * ga) * wd[j]
    else:
        for j in range(n):
            acc[j] = a[j]
    return 0


@_jit
def torque(ci, buf, io, tau_ff):
    """tau = K_v tanh(xi) + tau_ff + F_v omega_d (19), saturated; 1 if clipped, -1 if not finite.

    Reads omega_d and xi from ``io``, writes tau there.
    """
    n = ci[I_N]
    b = ci[I_M] + ci[I_NY]
    wd = io[b : b + n]
    xi = io[b + 2 * n : b + 3 * n]
    tau = io[b + 3 * n : b + 4 * n]
    cf = buf
    kv, fv, lim = ci[I_KV], ci[I_FV], ci[I_LIM]
    fric = ci[I_FRICTION]
    total = 0.0
    for i in range(n):
        t = math.tanh(xi[i]) * cf[kv + i] + tau_ff[i]
        if fric:
            t += cf[fv + i] * wd[i]
        tau[i] = t
    sat = 0
    if ci[I_SATURATE]:
        for i in range(n):
            if abs(tau[i]) > cf[lim + i]:
                sat = 1
        if sat:
            for i in range(n):
                tau[i] = min(max(tau[i], -cf[lim + i]), cf[lim + i])
    for i in range(n):
        total += tau[i]
    if not math.isfinite(total):
        return -1
    return sat

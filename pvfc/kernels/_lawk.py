"""Compiled kernels of the control law: damped pseudoinverse, omega_d, omega_d*', torque, xi.

The same formulas as :mod:`pvfc.dls` and :class:`pvfc.controller.VelocityFieldController`
(cited beside each kernel), on the flat arrays laid out by :mod:`pvfc.kernels.step`:

* ``buf`` (float64), one array (every array argument costs the call ~50 ns to unbox):
  its first block ``ci`` holds integers as floats (exact below 2^53; read as
  ``int(buf[I_*])``, no int64 view to reference-count in each kernel): sizes, flags and offsets
  (the ``I_*`` indices below), then the task rows and the field program's rows (``ci[I_PROG]``,
  ``ci[I_NPROG]`` rows of 5); then ``cf = buf[ci[I_CF0]:ci[I_CFLEN]]``, the constants (damping,
  gains, limits, the estimator's and the field's parameters; their offsets in ``ci`` are
  indices into ``buf``); then ``work = buf[ci[I_CFLEN]:]``: J, G, u, dv/dy, q, ... of the
  current step, the scratch, the estimator's state, the eigenvectors of J J^T kept from the
  previous step (the warm start of the m >= 4 solver), and the io block (``ci[I_WIO]``): the
  step's products ``v (m) | y (ny) | omega_d (n) | omega_d*' (n) | xi (n) | tau (n)``
  (:func:`io_layout`), whose omega_d and omega_d*' Pinocchio's calls read in place;
* ``io`` (float64): where ``torque`` copies that block at the end: a fresh array per call of
  the step (its outputs are views of it), one persistent array in the fused simulation loop
  (:mod:`pvfc.kernels.period`).

The kernels index these arrays flat (``buf[o + i * n + j]``), with no array views or reshapes:
in compiled code each view costs a reference count and each reshape a library call, which on
these few-element problems cost more than the arithmetic (the step's kernels went from ~1.9 to
~0.9 us of work on an 8-joint chain).

Status codes: 0 ok; 3 non-finite q; 2 singular J with damping off (SingularityError); 10 + s
a field status s (the caller re-runs the reference, which raises the typed error).
"""

from __future__ import annotations

import math

from pvfc.kernels._fieldk import SCRATCH as FIELD_SCRATCH
from pvfc.kernels._fieldk import field_buf
from pvfc.kernels._numba import decorators
from pvfc.kernels.codes import (
    EST_DIFFERENCE,
    EST_DIRTY_DERIVATIVE,
    EST_FILTER_EULER,
    EST_FILTER_IMPLICIT,
)

_jit, _jit_inline = decorators()

# ---- ci layout (pvfc.kernels.step builds it)
I_N, I_M, I_NY, I_POSE, I_POSTURE, I_EST, I_FIELD, I_LIMIT = 0, 1, 2, 3, 4, 5, 6, 7
I_FRICTION, I_SATURATE = 8, 9
I_KV, I_FV, I_LIM, I_EPAR, I_POST = 10, 11, 12, 13, 14  # offsets into cf
I_WJ, I_WG, I_WU, I_WJV, I_WUM, I_WW0, I_WZ, I_WJD, I_WV, I_WS, I_WEST = (
    15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25)  # offsets into work
I_CFLEN, I_PROG, I_NPROG = 26, 27, 28  # length of cf in buf; the field program in ci
I_KZ, I_VLIM, I_WWF = 29, 30, 31  # null-space gains K_z and velocity limit (cf); omega_free (work)
I_WX = 32  # scratch (work): J J^T, V^T A V's two factors, omega_d*' before scaling, the field's
I_WQ, I_CF0 = 33, 34  # q of the step (work, kept by resolve for accelerate); where cf starts
I_WTH = 35  # tanh(xi) from the torque kernel (work), the filter's first Newton step reuses it
I_WIO = 36  # the step's products (io_layout) in the work; torque copies them out
I_COULOMB, I_FC = 37, 38  # Coulomb compensation on (1) / off (0); F_c (n) then eps (cf)
I_ROWS = 39
# ---- cf scalars (at buf[ci[I_CF0] + C_*])
C_EPS, C_LAM = 0, 1
# ---- work scalars
W_SIGMA, W_LAM2, W_COEF, W_LAM2DOT, W_WARM, W_SCALE, W_SCALED = 0, 1, 2, 3, 4, 5, 6
W_TANH = 7  # 1: work[I_WTH] holds tanh of the filter's state (= xi; its update or torque)
# pvfc.limits.velocity_limit: P_NORM, R_ONSET, CEILING (the step checks they agree)
P_NORM = 16
R_ONSET = 0.8
CEILING = 0.95

SINGULAR_RTOL = 1e-14  # pvfc.dls.SINGULAR_RTOL
_TWO_PI_3 = 2.0 * math.pi / 3.0


@_jit_inline
def _mvf(A, oa, r, c, x, ox, out, oo):
    """out[oo:oo+r] = A x, A row-major (r, c) at A[oa:], x at x[ox:] (plain loops, no views)."""
    for i in range(r):
        acc = 0.0
        for j in range(c):
            acc += A[oa + i * c + j] * x[ox + j]
        out[oo + i] = acc


@_jit_inline
def _mtvf(A, oa, r, c, x, ox, out, oo):
    """out[oo:oo+c] = A^T x, A row-major (r, c) at A[oa:], x at x[ox:]."""
    for j in range(c):
        out[oo + j] = 0.0
    for i in range(r):
        xi = x[ox + i]
        for j in range(c):
            out[oo + j] += A[oa + i * c + j] * xi


@_jit_inline
def _schedule(s2, sigma, trace, eps, lam_max):
    """pvfc.dls._schedule: (lambda^2, dlambda2_coef, status)."""
    if sigma >= eps:
        if eps == 0.0 and s2 <= SINGULAR_RTOL * max(trace, 1e-300):
            return 0.0, 0.0, 2
        return 0.0, 0.0, 0
    r = 1.0 - s2 / (eps * eps)
    return lam_max * lam_max * r * r, -4.0 * lam_max * lam_max * r / (eps * eps), 0


@_jit
def _jacobi(w, oa, ov, m):
    """Cyclic Jacobi on the symmetric a = w[oa:] (m, m) in place (-> diagonal).

    The rotations are accumulated into V = w[ov:] (both row-major).
    """
    for _ in range(60):
        off = 0.0
        dg = 0.0
        for p in range(m):
            dg += w[oa + p * m + p] * w[oa + p * m + p]
            for q in range(p + 1, m):
                off += w[oa + p * m + q] * w[oa + p * m + q]
        if off <= 1e-34 * dg or off == 0.0:
            return
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = w[oa + p * m + q]
                if apq == 0.0:
                    continue
                theta = (w[oa + q * m + q] - w[oa + p * m + p]) / (2.0 * apq)
                if abs(theta) > 1e150:
                    t = 0.5 / theta
                else:
                    t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):
                    kp, kq = oa + k * m + p, oa + k * m + q
                    akp, akq = w[kp], w[kq]
                    w[kp] = c * akp - s * akq
                    w[kq] = s * akp + c * akq
                for k in range(m):
                    pk, qk = oa + p * m + k, oa + q * m + k
                    apk, aqk = w[pk], w[qk]
                    w[pk] = c * apk - s * aqk
                    w[qk] = s * apk + c * aqk
                for k in range(m):
                    kp, kq = ov + k * m + p, ov + k * m + q
                    vkp, vkq = w[kp], w[kq]
                    w[kp] = c * vkp - s * vkq
                    w[kq] = s * vkp + c * vkq


@_jit
def _gram_eig(w, ojj, og, oum, ov, ox, owork, m, eps, lam_max):
    """m >= 4 case of pvfc.dls.damped_gram (eigen-decomposition of J J^T = w[ojj:]).

    Jacobi sweeps on V^T (J J^T) V with V = w[ov:] the previous step's eigenvectors (1-2
    sweeps in steady operation); from scratch (V = I) on the first call. Scratch: w[ox:] (2
    m^2: V^T A V's factors).
    """
    if w[owork + W_WARM] == 0.0:
        for i in range(m):
            for j in range(m):
                w[ov + i * m + j] = 1.0 if i == j else 0.0
        w[owork + W_WARM] = 1.0
    mm = m * m
    ot, ob = ox, ox + mm
    for i in range(m):  # T = A V
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += w[ojj + i * m + k] * w[ov + k * m + j]
            w[ot + i * m + j] = acc
    for i in range(m):  # B = V^T T
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += w[ov + k * m + i] * w[ot + k * m + j]
            w[ob + i * m + j] = acc
    for i in range(m):  # exact symmetry for the sweeps
        for j in range(i + 1, m):
            x = 0.5 * (w[ob + i * m + j] + w[ob + j * m + i])
            w[ob + i * m + j] = x
            w[ob + j * m + i] = x
    _jacobi(w, ob, ov, m)
    imin = 0
    for i in range(1, m):
        if w[ob + i * m + i] < w[ob + imin * m + imin]:
            imin = i
    trace = 0.0
    for i in range(m):
        trace += w[ojj + i * m + i]
    s2 = max(w[ob + imin * m + imin], 0.0)
    sigma = math.sqrt(s2)
    lam2, coef, st = _schedule(s2, sigma, trace, eps, lam_max)
    if st != 0:
        return sigma, lam2, coef, st
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += w[ov + i * m + k] * (1.0 / (w[ob + k * m + k] + lam2)) * w[ov + j * m + k]
            w[og + i * m + j] = acc
    for i in range(m):
        w[oum + i] = w[ov + i * m + imin]
    return sigma, lam2, coef, 0


@_jit_inline
def _gram(w, oj, og, oum, ov, ox, owork, n, m, eps, lam_max):
    """pvfc.dls.damped_gram of J = w[oj:] (m, n): returns (sigma, lambda2, coef, status).

    Writes G = w[og:] (m, m) and um = w[oum:] (m,). ox: scratch of 3 m^2 floats (J J^T, then
    the eigen-solver's products); ov: the m >= 4 solver's eigenvectors (kept between steps).
    """
    for i in range(m):  # J J^T into the scratch
        for k in range(i, m):
            acc = 0.0
            for j in range(n):
                acc += w[oj + i * n + j] * w[oj + k * n + j]
            w[ox + i * m + k] = acc
            w[ox + k * m + i] = acc
    if m == 2:  # pvfc.dls.gram2_scalar
        a, b, c = w[ox], w[ox + 1], w[ox + 3]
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
        w[oum] = 0.0
        w[oum + 1] = 0.0
        if coef != 0.0:
            if abs(s2 - a) + abs(b) > abs(s2 - c):
                v1, v2 = b, s2 - a
            else:
                v1, v2 = s2 - c, b
            nv = math.hypot(v1, v2)
            if nv > 0:
                w[oum], w[oum + 1] = v1 / nv, v2 / nv
            else:
                w[oum], w[oum + 1] = 1.0, 0.0
        w[og] = c2 / det
        w[og + 1] = -b / det
        w[og + 2] = -b / det
        w[og + 3] = a2 / det
        return sigma, lam2, coef, 0
    if m == 1:
        s2 = w[ox]
        sigma = math.sqrt(max(s2, 0.0))
        lam2, coef, st = _schedule(s2, sigma, s2, eps, lam_max)
        w[og] = 1.0 / (s2 + lam2)
        w[oum] = 1.0
        return sigma, lam2, coef, st
    if m == 3:  # pvfc.dls._gram3_undamped
        a, d, e = w[ox], w[ox + 1], w[ox + 2]
        b, f, c = w[ox + 4], w[ox + 5], w[ox + 8]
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
            w[og], w[og + 1], w[og + 2] = c00 * k, c01 * k, c02 * k
            w[og + 3], w[og + 4], w[og + 5] = c01 * k, c11 * k, c12 * k
            w[og + 6], w[og + 7], w[og + 8] = c02 * k, c12 * k, c22 * k
            return sigma, 0.0, 0.0, 0
    return _gram_eig(w, ox, og, oum, ov, ox + m * m, owork, m, eps, lam_max)


def scratch_size(n: int, m: int) -> int:
    """Floats of the work's scratch (``ci[I_WX]``).

    3 m^2 (Gram), n (omega_d*'), the field's, then the posture terms' (4 n + 10 m).
    """
    return 3 * m * m + n + FIELD_SCRATCH + 4 * n + 10 * m


def io_layout(n: int, m: int, ny: int) -> dict[str, slice]:
    """The slices of ``io`` (see the module docstring) for n joints, m task and ny y entries."""
    o = {"v": (0, m), "y": (m, m + ny)}
    b = m + ny
    for i, name in enumerate(("omega_d", "omega_d_dot", "xi", "tau")):
        o[name] = (b + i * n, b + (i + 1) * n)
    return {k: slice(*v) for k, v in o.items()}


@_jit
def resolve(buf, q, J6, P):
    """Kinematic control (15): J rows, y, field, G, omega_d (+ posture); returns a status.

    q (n,) [rad]; J6 the frame Jacobian (6, n); P (12,) the frame's placement in the world
    frame as Pinocchio stores it, the rotation R column-major then the translation T [m]
    (R[i, j] = P[3 j + i], T[i] = P[9 + i]).

    ``VelocityFieldController.resolve``; writes v, y and omega_d into the work's io block. With
    ``ci[I_FIELD] == 0`` the field was evaluated in Python: v holds v(y) and the work's dv/dy
    block holds its Jacobian. Flat indices only (no array views: a view costs a reference
    count, a reshape a library call).
    """
    n, m = int(buf[I_N]), int(buf[I_M])
    ny = int(buf[I_NY])
    c0 = int(buf[I_CFLEN])  # cf = buf[int(buf[I_CF0]):c0], work = buf[c0:]
    oio = c0 + int(buf[I_WIO])  # the step's products (io_layout) in the work
    owd = oio + m + ny  # omega_d
    total = 0.0
    oq = c0 + int(buf[I_WQ])
    for j in range(n):
        total += q[j]
        buf[oq + j] = q[j]
    if not math.isfinite(total):
        return 3
    oj = c0 + int(buf[I_WJ])
    for r in range(m):
        row = int(buf[I_ROWS + r])
        for j in range(n):
            buf[oj + r * n + j] = J6[row, j]
    if int(buf[I_POSE]):
        for i in range(3):
            buf[oio + m + i] = P[9 + i]
        for i in range(3):
            for j in range(3):
                buf[oio + m + 3 + 3 * i + j] = P[3 * j + i]
    else:
        for r in range(m):
            buf[oio + m + r] = P[9 + int(buf[I_ROWS + r])]
    mm = m * m
    ox = c0 + int(buf[I_WX])
    if int(buf[I_FIELD]):
        st = field_buf(buf, int(buf[I_PROG]), int(buf[I_NPROG]), oio + m, oio,
                       c0 + int(buf[I_WJV]), m, ox + 3 * mm + n)
        if st != 0:
            return 10 + st
    og, oum = c0 + int(buf[I_WG]), c0 + int(buf[I_WUM])
    sigma, lam2, coef, st = _gram(buf, oj, og, oum, c0 + int(buf[I_WV]), ox, c0, n, m,
                                  buf[int(buf[I_CF0]) + C_EPS], buf[int(buf[I_CF0]) + C_LAM])
    buf[c0 + W_SIGMA] = sigma
    buf[c0 + W_LAM2] = lam2
    buf[c0 + W_COEF] = coef
    if st != 0:
        return st
    ou, ow0 = c0 + int(buf[I_WU]), c0 + int(buf[I_WW0])
    for i in range(m):
        acc = 0.0
        for k in range(m):
            acc += buf[og + i * m + k] * buf[oio + k]
        buf[ou + i] = acc
    for j in range(n):
        acc = 0.0
        for r in range(m):
            acc += buf[oj + r * n + j] * buf[ou + r]
        buf[ow0 + j] = acc
        buf[owd + j] = acc
    if int(buf[I_POSTURE]):
        # omega_d += z - J^T G J z, z = K_z (q_z - q): the posture term and the joint-limit
        # avoidance in one diagonal gain (VelocityFieldController._null_space_terms)
        oz = c0 + int(buf[I_WZ])
        kz = int(buf[I_KZ])
        po = int(buf[I_POST])
        for j in range(n):
            buf[oz + j] = buf[kz + j] * (buf[po + j] - buf[oq + j])
        op = ox + 3 * mm + n + FIELD_SCRATCH  # the posture scratch
        _mvf(buf, oj, m, n, buf, oz, buf, op)
        _mvf(buf, og, m, m, buf, op, buf, op + m)
        for j in range(n):
            acc = 0.0
            for r in range(m):
                acc += buf[oj + r * n + j] * buf[op + m + r]
            buf[owd + j] = buf[owd + j] + buf[oz + j] - acc
    # joint velocity limit (pvfc.limits.VelocityLimit): omega_s = s(omega_d) omega_d; the
    # unscaled omega_d is kept (work[I_WWF]) with ds/d omega_d (after it) for accelerate
    buf[c0 + W_SCALE] = 1.0
    buf[c0 + W_SCALED] = 0.0
    if int(buf[I_LIMIT]):
        owf = c0 + int(buf[I_WWF])
        for j in range(n):
            buf[owf + j] = buf[owd + j]
        sc = _velocity_scale(buf, int(buf[I_VLIM]), buf, owd, owf + n, n)
        if sc < 1.0:
            buf[c0 + W_SCALE] = sc
            buf[c0 + W_SCALED] = 1.0
            for j in range(n):
                buf[owd + j] = sc * buf[owd + j]
    return 0


@_jit_inline
def _velocity_scale(buf, pp, w, ow, og, n):
    """pvfc.limits.VelocityLimit.scale: s(omega) (1: unscaled) and ds/d omega into buf[og:].

    buf[pp:pp + 2 n] = (1 / omega_max (0 where no limit), the pass speeds); omega = w[ow:].
    """
    fast = True
    for j in range(n):  # every joint below its pass speed: r <= r_0 surely
        p = buf[pp + n + j]
        wj = w[ow + j]
        if wj > p or wj < -p:
            fast = False
            break
    if fast:
        return 1.0
    mx = 0.0
    for j in range(n):
        x = abs(w[ow + j] * buf[pp + j])
        if x > mx:
            mx = x
    if mx == 0.0:
        return 1.0
    acc = 0.0
    for j in range(n):
        xn = w[ow + j] * buf[pp + j] / mx
        xp = xn ** (P_NORM - 1.0)
        buf[og + j] = xp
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
        buf[og + j] = c * (k * buf[og + j] * buf[pp + j])
    return sig / r


@_jit_inline
def _implicit_root(z, t, b, c, tol):
    """pvfc.estimators.filter._implicit_root: z + c tanh(z) = b by safeguarded Newton.

    t = tanh(z) at the start z (the torque kernel computed it: the same value). Returns the
    root and its tanh: from the last Newton evaluation, to third order in the last correction
    (|dz| <= tol (1 + |z|): the remainder is below rounding), or evaluated where the iterate was
    clamped or the iteration did not converge.
    """
    lo = b / (1.0 + c)
    if lo > b:
        lo, hi = b, lo
    else:
        hi = b
    s = 1.0 - t * t
    z = (b - c * (t - s * z)) / (1.0 + c * s)
    left = 60
    ze = z
    done = False
    while left:
        left -= 1
        z = lo if z < lo else hi if z > hi else z
        t = math.tanh(z)
        dz = (z + c * t - b) / (1.0 + c * (1.0 - t * t))
        ze = z
        z -= dz
        if abs(dz) <= tol * (1.0 + abs(z)):
            done = True
            break
    zc = lo if z < lo else hi if z > hi else z
    if done and zc == z:
        d = zc - ze  # tanh(ze + d) = t + (1 - t^2) d (1 - t d) + O(d^3)
        return zc, t + (1.0 - t * t) * d * (1.0 - t * d)
    return zc, math.tanh(zc)


@_jit_inline
def _estimator_update(code, buf, pe, se, qa, oq, io, owd, oxi, dt, n, oth, cached):
    """The discrete updates of the kernel-capable estimators (pvfc.estimators).

    Parameters at buf[pe:], state at buf[se:], q at qa[oq:]; tanh of the filter's state at
    buf[oth:] where ``cached`` (from this state); omega_d at io[owd:], xi into io[oxi:]. The
    implicit filter leaves the new state's tanh there (returns 1); -1: the state did not move.
    """
    # PositionFilter: st = xi (n), q_prev (n), T_prev, a T (n)
    fresh = 0  # returned: 1 buf[oth:] is tanh of the new state, -1 the state did not move
    if code == EST_FILTER_IMPLICIT or code == EST_FILTER_EULER:
        fresh = -1
        if dt > 0.0:
            fresh = 0
            if code == EST_FILTER_EULER:
                for i in range(n):
                    z = buf[se + i]
                    tz = buf[oth + i] if cached else math.tanh(z)
                    buf[se + i] = z - buf[pe + i] * (dt * (tz - io[owd + i])
                                                     + (qa[oq + i] - buf[se + n + i]))
            else:
                if dt != buf[se + 2 * n]:
                    buf[se + 2 * n] = dt
                    for i in range(n):
                        buf[se + 2 * n + 1 + i] = buf[pe + i] * dt
                tol = buf[pe + n]
                for i in range(n):
                    z = buf[se + i]
                    tz = buf[oth + i] if cached else math.tanh(z)
                    rhs = z + buf[pe + i] * (dt * io[owd + i] - (qa[oq + i] - buf[se + n + i]))
                    zn, tn = _implicit_root(z, tz, rhs, buf[se + 2 * n + 1 + i], tol)
                    buf[se + i] = zn
                    buf[oth + i] = tn
                fresh = 1
            for i in range(n):
                buf[se + n + i] = qa[oq + i]
        for i in range(n):
            io[oxi + i] = buf[se + i]
    elif code == EST_DIFFERENCE:  # BackwardDifference: st = q_prev (n), vartheta (n)
        if dt > 0.0:
            for i in range(n):
                buf[se + n + i] = (qa[oq + i] - buf[se + i]) / dt
                buf[se + i] = qa[oq + i]
        for i in range(n):
            io[oxi + i] = io[owd + i] - buf[se + n + i]
    elif code == EST_DIRTY_DERIVATIVE:  # DirtyDerivative: st = z (n), T_prev, a T (n), 1 + a T (n)
        if dt > 0.0:
            if dt != buf[se + n]:
                buf[se + n] = dt
                for i in range(n):
                    buf[se + n + 1 + i] = buf[pe + i] * dt
                    buf[se + 2 * n + 1 + i] = 1.0 + buf[se + n + 1 + i]
            for i in range(n):
                buf[se + i] = ((buf[se + i] + buf[se + n + 1 + i] * qa[oq + i])
                               / buf[se + 2 * n + 1 + i])
        for i in range(n):
            io[oxi + i] = io[owd + i] - buf[pe + i] * (qa[oq + i] - buf[se + i])
    return fresh


@_jit
def accelerate(buf, Jd6, dt):
    """The estimator's xi (20), then omega_d*' (``desired_acceleration``, analytic J'^+).

    omega_d*' = r + J^T G (Jv ydot_d - Jdot w0 - J r - lambda2' u), r = Jdot^T u, plus the
    posture term's derivative; reads omega_d from the work's io block, writes xi and omega_d*'
    there. With ``ci[I_EST] == 0`` xi was computed in Python (and is in the block already).
    Jd6: the frame Jacobian's time variation along omega_d (6, n); dt [s] the period; q is the
    one resolve kept.
    """
    n, m = int(buf[I_N]), int(buf[I_M])
    c0 = int(buf[I_CFLEN])
    b = c0 + int(buf[I_WIO]) + m + int(buf[I_NY])
    owd, oac, oxi = b, b + n, b + 2 * n  # omega_d, omega_d*', xi (the work's io block)
    code = int(buf[I_EST])
    if code != 0:
        fresh = _estimator_update(code, buf, int(buf[I_EPAR]), c0 + int(buf[I_WEST]), buf,
                                  c0 + int(buf[I_WQ]), buf, owd, oxi, dt, n, c0 + int(buf[I_WTH]),
                                  buf[c0 + W_TANH] != 0.0)
        if fresh >= 0:  # 1: the new state's tanh is there; 0: torque evaluates it
            buf[c0 + W_TANH] = float(fresh)
    oj, og, ou = c0 + int(buf[I_WJ]), c0 + int(buf[I_WG]), c0 + int(buf[I_WU])
    ojv, oum, ow0 = c0 + int(buf[I_WJV]), c0 + int(buf[I_WUM]), c0 + int(buf[I_WW0])
    ojd = c0 + int(buf[I_WJD])
    for r in range(m):
        row = int(buf[I_ROWS + r])
        for j in range(n):
            buf[ojd + r * n + j] = Jd6[row, j]
    scaled = buf[c0 + W_SCALED] != 0.0
    # the omega_d J' was formed along: the unscaled command where the limit acts (then
    # pvfc.limits.Limit.apply below), else omega_d itself
    ow = c0 + int(buf[I_WWF]) if scaled else owd
    os_ = c0 + int(buf[I_WS])
    oyd, ot, osv, orr = os_, os_ + m, os_ + 2 * m, os_ + 3 * m
    for i in range(m):
        acc_ = 0.0
        for j in range(n):
            acc_ += buf[oj + i * n + j] * buf[ow + j]
        buf[oyd + i] = acc_
    mm = m * m
    ox = c0 + int(buf[I_WX])
    op = ox + 3 * mm + n + FIELD_SCRATCH  # the posture scratch (4 n + 10 m)
    lam2dot = 0.0
    coef = buf[c0 + W_COEF]
    if coef != 0.0:
        _mtvf(buf, oj, m, n, buf, oum, buf, op)  # e = J^T um
        _mvf(buf, ojd, m, n, buf, op, buf, op + n)  # de = Jdot e
        acc2 = 0.0
        for i in range(m):
            acc2 += buf[oum + i] * buf[op + n + i]
        lam2dot = coef * acc2
    buf[c0 + W_LAM2DOT] = lam2dot
    for j in range(n):  # r = Jdot^T u
        acc_ = 0.0
        for i in range(m):
            acc_ += buf[ojd + i * n + j] * buf[ou + i]
        buf[orr + j] = acc_
    for i in range(m):  # s = Jv ydot - Jdot w0 - J r (- lambda2' u)
        a1 = 0.0
        for k in range(m):
            a1 += buf[ojv + i * m + k] * buf[oyd + k]
        a2 = 0.0
        a3 = 0.0
        for j in range(n):
            a2 += buf[ojd + i * n + j] * buf[ow0 + j]
            a3 += buf[oj + i * n + j] * buf[orr + j]
        buf[osv + i] = a1 - a2 - a3
        if lam2dot != 0.0:
            buf[osv + i] -= lam2dot * buf[ou + i]
    for i in range(m):  # t = G s
        acc_ = 0.0
        for k in range(m):
            acc_ += buf[og + i * m + k] * buf[osv + k]
        buf[ot + i] = acc_
    oa = ox + 3 * mm  # scratch: omega_d*' before the limit's scaling
    for j in range(n):  # a = r + J^T t
        acc_ = 0.0
        for i in range(m):
            acc_ += buf[oj + i * n + j] * buf[ot + i]
        buf[oa + j] = buf[orr + j] + acc_
    if int(buf[I_POSTURE]):
        # d/dt[(I - J^+ J) z] = -(Jdot^+ J + J^+ Jdot) z + (I - J^+ J) zdot, zdot = -k_N wd;
        # Jdot^+ p = Jdot^T g - J^T G (Jdot J^T g + J Jdot^T g + lambda2' g), g = G p.
        # Scratch at op: zdot (n), then n-vectors rz, s1, s2 and m-vectors g, h1, h2, t.
        oz = c0 + int(buf[I_WZ])
        kz = int(buf[I_KZ])
        ozd = op
        orz, os1, os2 = op + n, op + 2 * n, op + 3 * n
        om = op + 4 * n
        ojz, og_, oh1, oh2, ot1, ot2 = om, om + m, om + 2 * m, om + 3 * m, om + 4 * m, om + 5 * m
        for j in range(n):
            buf[ozd + j] = -buf[kz + j] * buf[ow + j]
        _mvf(buf, oj, m, n, buf, oz, buf, ojz)  # J z
        _mvf(buf, og, m, m, buf, ojz, buf, og_)  # g = G J z
        _mtvf(buf, ojd, m, n, buf, og_, buf, orz)  # rz = Jdot^T g
        _mtvf(buf, oj, m, n, buf, og_, buf, os1)  # J^T g
        _mvf(buf, ojd, m, n, buf, os1, buf, oh1)  # h1 = Jdot J^T g
        _mvf(buf, oj, m, n, buf, orz, buf, oh2)  # h2 = J rz
        for i in range(m):
            buf[oh1 + i] = buf[oh1 + i] + buf[oh2 + i] + lam2dot * buf[og_ + i]
        _mvf(buf, og, m, m, buf, oh1, buf, ot1)  # G h1
        _mtvf(buf, oj, m, n, buf, ot1, buf, os1)  # pz2 = J^T G h1
        _mvf(buf, ojd, m, n, buf, oz, buf, oh2)  # Jdot z
        _mvf(buf, og, m, m, buf, oh2, buf, ot2)  # G Jdot z
        _mtvf(buf, oj, m, n, buf, ot2, buf, os2)  # t1 = J^T G Jdot z
        for j in range(n):
            buf[oa + j] = buf[oa + j] - (buf[orz + j] - buf[os1 + j]) - buf[os2 + j]
        _mvf(buf, oj, m, n, buf, ozd, buf, oh2)  # J zdot
        _mvf(buf, og, m, m, buf, oh2, buf, ot2)  # G J zdot
        _mtvf(buf, oj, m, n, buf, ot2, buf, os2)  # t2 = J^T G J zdot
        for j in range(n):
            buf[oa + j] = buf[oa + j] + buf[ozd + j] - buf[os2 + j]
    if scaled:  # omega_s*' = s^2 a + s (grad s . a) omega_d (pvfc.limits.Limit.apply)
        sc = buf[c0 + W_SCALE]
        ogs = c0 + int(buf[I_WWF]) + n
        ga = 0.0
        for j in range(n):
            ga += buf[ogs + j] * buf[oa + j]
        for j in range(n):
            buf[oac + j] = (sc * sc) * buf[oa + j] + (sc * ga) * buf[ow + j]
    else:
        for j in range(n):
            buf[oac + j] = buf[oa + j]
    return 0


@_jit
def torque(buf, tau_ff, io):
    """tau = K_v tanh(xi) + tau_ff + F_v omega_d (19) + F_c tanh(omega_d / eps), saturated.

    Returns (status, sigma_min [m], lambda^2 [m^2], velocity scale): status 1.0 if a torque was
    clipped, -1.0 if one is not finite, else 0.0 (what the step's output needs, in one tuple).

    Reads omega_d and xi from the work's ``io`` block and writes tau there; tau_ff [N m] (n,)
    from RNEA; then copies the block (:func:`io_layout`) into ``io``, the step's fresh outputs.
    """
    n = int(buf[I_N])
    c0 = int(buf[I_CFLEN])
    oio = c0 + int(buf[I_WIO])
    width = int(buf[I_M]) + int(buf[I_NY]) + 4 * n
    b = oio + int(buf[I_M]) + int(buf[I_NY])
    owd, oxi, otau = b, b + 2 * n, b + 3 * n
    kv, fv, lim = int(buf[I_KV]), int(buf[I_FV]), int(buf[I_LIM])
    fric = int(buf[I_FRICTION])
    coul = int(buf[I_COULOMB])
    fc = int(buf[I_FC])
    eps = buf[fc + n]
    oth = c0 + int(buf[I_WTH])
    total = 0.0
    filt = int(buf[I_EST]) == EST_FILTER_IMPLICIT or int(buf[I_EST]) == EST_FILTER_EULER
    known = filt and buf[c0 + W_TANH] != 0.0  # the filter's update left tanh(xi) there
    for i in range(n):
        th = buf[oth + i] if known else math.tanh(buf[oxi + i])
        buf[oth + i] = th  # xi is the filter's state: its next update starts from this tanh
        t = th * buf[kv + i] + tau_ff[i]
        if fric:
            t += buf[fv + i] * buf[owd + i]
        if coul:
            t += buf[fc + i] * math.tanh(buf[owd + i] / eps)
        buf[otau + i] = t
    sat = 0
    if int(buf[I_SATURATE]):
        for i in range(n):
            if abs(buf[otau + i]) > buf[lim + i]:
                sat = 1
        if sat:
            for i in range(n):
                buf[otau + i] = min(max(buf[otau + i], -buf[lim + i]), buf[lim + i])
    for i in range(n):
        total += buf[otau + i]
    for i in range(width):
        io[i] = buf[oio + i]
    buf[c0 + W_TANH] = 1.0 if filt else 0.0
    st = -1.0 if not math.isfinite(total) else float(sat)
    return st, buf[c0 + W_SIGMA], buf[c0 + W_LAM2], buf[c0 + W_SCALE]

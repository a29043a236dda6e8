"""Compiled forms of the built-in fields: one interpreter over a flat field program.

A field program (built by :func:`pvfc.kernels.programs.field_program`) is a list of *leaves*:
``prog[i] = (code, p, yo, vo, sub)`` with the leaf's parameters at ``par[p:]`` (``par[p]`` is
its weight w), reading the task position at ``y[yo:]`` and adding w v_leaf, w dv_leaf/dy into
``v[vo:]`` and ``Jv[vo:, vo:]``. A plain field is one leaf; ``sum`` and ``scale`` concatenate
and weight their terms' leaves; ``pose`` is its position field's leaves (yo = vo = 0) plus a
rotation leaf (yo = 3, vo = 3). Each leaf function repeats the formulas of its NumPy class
(cited beside it) in the same order, on plain floats, with flat indices into the arrays it
is handed (``y[ya + i]``, ``v[va + i]``, ``jv[ja + i m + j]``, scratch ``sc[sb + i]``): in a
compiled function every array view costs a reference count and every reshape a library call,
which on these few-element problems cost more than the arithmetic.

Status: 0 ok; 1 the field is undefined at y (the caller re-runs the reference, which raises
:class:`~pvfc.exceptions.FieldDomainError`).
"""

from __future__ import annotations

import math

import numpy as np

from pvfc.kernels._numba import decorators
from pvfc.kernels.codes import (
    ATTRACTOR,
    CONIC3D,
    IMPLICIT2D,
    PAPER_CIRCLE,
    ROTATION,
    SHAPE_CIRCLE,
    SHAPE_ELLIPSE,
    SHAPE_SUPERELLIPSE,
    SPLINE,
)

_jit, _jit_inline = decorators()


_TWO_GOLD = (math.sqrt(5.0) - 1.0) / 2.0


#: scratch floats field_eval's leaves need (the rotation leaf's 33 is the most)
SCRATCH = 36


@_jit_inline
def _tanh_ratio(r, amp, width):
    """pvfc.fields._math.tanh_ratio."""
    x = r / width
    if x < 1e-2:
        x2 = x * x
        s = amp / width * (1.0 - x2 / 3.0 + 2.0 * x2 * x2 / 15.0)
        s_r = amp / width**3 * (-2.0 / 3.0 + 8.0 * x2 / 15.0 - 34.0 * x2 * x2 / 105.0)
        return s, s_r
    th = math.tanh(x)
    s = amp * th / r
    s_r = amp / width**3 * (x * (1.0 - th * th) - th) / (x * x * x)
    return s, s_r


@_jit_inline
def _profile(d, A, B, W, Wc):
    """ContourField._profile: a, da/dd, b, db/dd."""
    th = math.tanh(d / W)
    q = d / Wc
    b = B * math.exp(-q * q)
    return A * th, A * (1.0 - th * th) / W, b, -2.0 * q / Wc * b


@_jit_inline
def _leaf_paper_circle(par, p, y, ya, v, va, jv, ja, m, w):
    """PaperCircleField._eval_floats."""
    yc1, yc2, r0, k0, v0, C, eps, sg = (
        par[p + 1], par[p + 2], par[p + 3], par[p + 4], par[p + 5], par[p + 6], par[p + 7],
        par[p + 8])
    e1 = y[ya] - yc1
    e2 = y[ya + 1] - yc2
    r2 = e1 * e1 + e2 * e2
    rr = math.sqrt(r2)
    if rr <= 1e-9 * r0:
        return 1
    g = 2.0 * rr
    gx, gy = 2.0 * e1, 2.0 * e2
    f = r2 - r0 * r0
    s = 1.0 if f >= 0.0 else -1.0
    af = s * f
    den = af * g + eps
    k = k0 / den
    ex = math.exp(-C * af)
    c = v0 * ex / g
    kf = k * f
    sc = sg * c
    v1 = -kf * gx - sc * gy
    v2 = -kf * gy + sc * gx
    dgx, dgy = gx / rr, gy / rr
    kd = -k / den
    dkx = kd * (g * s * gx + af * dgx)
    dky = kd * (g * s * gy + af * dgy)
    dcx = c * (-C * s * gx - dgx / g)
    dcy = c * (-C * s * gy - dgy / g)
    ax = f * dkx + k * gx
    ay = f * dky + k * gy
    v[va] += w * v1
    v[va + 1] += w * v2
    jv[ja] += w * (-(gx * ax + 2.0 * kf) + sg * (-gy * dcx))
    jv[ja + 1] += w * (-(gx * ay) + sg * (-gy * dcy - 2.0 * c))
    jv[ja + m] += w * (-(gy * ax) + sg * (gx * dcx + 2.0 * c))
    jv[ja + m + 1] += w * (-(gy * ay + 2.0 * kf) + sg * (gx * dcy))
    return 0


@_jit_inline
def _local2d(sub, par, p, u, v):
    """The _local of CircleField, EllipseField, SuperellipseField, CassiniField."""
    if sub == SHAPE_CIRCLE:
        r = par[p]
        return u * u + v * v - r * r, 2.0 * u, 2.0 * v, 2.0, 0.0, 2.0
    if sub == SHAPE_ELLIPSE:
        a, b = par[p], par[p + 1]
        ia2, ib2 = 1.0 / (a * a), 1.0 / (b * b)
        return u * u * ia2 + v * v * ib2 - 1.0, 2.0 * u * ia2, 2.0 * v * ib2, 2.0 * ia2, 0.0, (
            2.0 * ib2)
    if sub == SHAPE_SUPERELLIPSE:
        pe, a, b = par[p], par[p + 1], par[p + 2]
        su, sv = u / a, v / b
        pu, pv = abs(su) ** (pe - 2.0), abs(sv) ** (pe - 2.0)
        f = pu * su * su + pv * sv * sv - 1.0
        return (f, pe / a * su * pu, pe / b * sv * pv, pe * (pe - 1.0) / (a * a) * pu, 0.0,
                pe * (pe - 1.0) / (b * b) * pv)
    # SHAPE_CASSINI: par = (a, b^4)
    a, b4 = par[p], par[p + 1]
    a2 = a * a
    q = u * u + v * v
    f = q * q - 2.0 * a2 * (u * u - v * v) + a2 * a2 - b4
    return (f, 4.0 * u * (q - a2), 4.0 * v * (q + a2), 12.0 * u * u + 4.0 * v * v - 4.0 * a2,
            8.0 * u * v, 4.0 * u * u + 12.0 * v * v + 4.0 * a2)


@_jit_inline
def _leaf_implicit2d(par, p, sub, y, ya, v, va, jv, ja, m, w):
    """ImplicitContourField._eval (with _world, _to_local and ContourField._profile)."""
    c0, c1, ca, sa, g_tiny = par[p + 1], par[p + 2], par[p + 3], par[p + 4], par[p + 5]
    A, B, W, Wc, sg = par[p + 6], par[p + 7], par[p + 8], par[p + 9], par[p + 10]
    x0, x1 = y[ya], y[ya + 1]
    dx, dy = x0 - c0, x1 - c1
    u, vv = ca * dx + sa * dy, -sa * dx + ca * dy
    f, fu, fv, fuu, fuv, fvv = _local2d(sub, par, p + 11, u, vv)
    c, s = ca, sa
    gx = c * fu - s * fv
    gy = s * fu + c * fv
    hxx = c * c * fuu - 2.0 * c * s * fuv + s * s * fvv
    hyy = s * s * fuu + 2.0 * c * s * fuv + c * c * fvv
    hxy = c * s * (fuu - fvv) + (c * c - s * s) * fuv
    g = math.hypot(gx, gy)
    if not g > g_tiny:
        return 1
    nx, ny = gx / g, gy / g
    d = f / g
    a, da, b, db = _profile(d, A, B, W, Wc)
    tx, ty = -sg * ny, sg * nx
    v[va] += w * (-a * nx + b * tx)
    v[va + 1] += w * (-a * ny + b * ty)
    hnx = hxx * nx + hxy * ny
    hny = hxy * nx + hyy * ny
    rdg = d / g
    ddx, ddy = nx - rdg * hnx, ny - rdg * hny
    n11 = (hxx - nx * hnx) / g
    n12 = (hxy - nx * hny) / g
    n21 = (hxy - ny * hnx) / g
    n22 = (hyy - ny * hny) / g
    t11, t12 = -sg * n21, -sg * n22
    t21, t22 = sg * n11, sg * n12
    cx = -da * nx + db * tx
    cy = -da * ny + db * ty
    jv[ja] += w * (cx * ddx - a * n11 + b * t11)
    jv[ja + 1] += w * (cx * ddy - a * n12 + b * t12)
    jv[ja + m] += w * (cy * ddx - a * n21 + b * t21)
    jv[ja + m + 1] += w * (cy * ddy - a * n22 + b * t22)
    return 0


@_jit_inline
def _leaf_conic3d(par, p, y, ya, v, va, jv, ja, m, w, sc, sb):
    """_PlanarConic3D._eval (circle3d, ellipse3d); par: c (3), Q (3x3 row-major), ..."""
    qo = p + 4  # Q = par[qo:qo + 9] row-major: local -> world, columns e1, e2, n
    ia2, ib2, gu_tiny = par[p + 13], par[p + 14], par[p + 15]
    A, W, B, Wc, sg = par[p + 16], par[p + 17], par[p + 18], par[p + 19], par[p + 20]
    p0 = y[ya] - par[p + 1]
    p1 = y[ya + 1] - par[p + 2]
    p2 = y[ya + 2] - par[p + 3]
    u = par[qo] * p0 + par[qo + 3] * p1 + par[qo + 6] * p2
    vl = par[qo + 1] * p0 + par[qo + 4] * p1 + par[qo + 7] * p2
    h = par[qo + 2] * p0 + par[qo + 5] * p1 + par[qo + 8] * p2
    f2 = u * u * ia2 + vl * vl * ib2 - 1.0
    gu_, gv_ = 2.0 * u * ia2, 2.0 * vl * ib2
    g2 = math.hypot(gu_, gv_)
    if not g2 > gu_tiny:
        return 1
    nu, nv = gu_ / g2, gv_ / g2
    d2 = f2 / g2
    wu, wv, wh = d2 * nu, d2 * nv, h
    r = math.sqrt(wu * wu + wv * wv + wh * wh)
    s, s_r = _tanh_ratio(r, A, W)
    qq = r / Wc
    b = B * math.exp(-qq * qq)
    thu, thv = -nv, nu
    tu, tv = sg * thu, sg * thv
    l0, l1, l2 = -s * wu + b * tu, -s * wv + b * tv, -s * wh
    hnu, hnv = 2.0 * ia2 * nu, 2.0 * ib2 * nv
    k = d2 / g2
    gdu, gdv = nu - k * hnu, nv - k * hnv
    D00 = nu * gdu + d2 * (2.0 * ia2 - nu * hnu) / g2
    D01 = nu * gdv - d2 * nu * hnv / g2
    D10 = nv * gdu - d2 * nv * hnu / g2
    D11 = nv * gdv + d2 * (2.0 * ib2 - nv * hnv) / g2
    wd0 = wu * D00 + wv * D10
    wd1 = wu * D01 + wv * D11
    wd2 = wh
    du01, du10 = -2.0 * ib2, 2.0 * ia2
    pp0 = thv * du10
    pp1 = thu * du01
    T00 = sg * (0.0 - thu * pp0) / g2
    T01 = sg * (du01 - thu * pp1) / g2
    T10 = sg * (du10 - thv * pp0) / g2
    T11 = sg * (0.0 - thv * pp1) / g2
    cb = -2.0 * b / (Wc * Wc)
    db0, db1, db2 = cb * wd0, cb * wd1, cb * wd2
    sc[sb] = -(s * D00 + s_r * wu * wd0) + tu * db0 + b * T00
    sc[sb + 1] = -(s * D01 + s_r * wu * wd1) + tu * db1 + b * T01
    sc[sb + 2] = -(s_r * wu * wd2) + tu * db2
    sc[sb + 3] = -(s * D10 + s_r * wv * wd0) + tv * db0 + b * T10
    sc[sb + 4] = -(s * D11 + s_r * wv * wd1) + tv * db1 + b * T11
    sc[sb + 5] = -(s_r * wv * wd2) + tv * db2
    sc[sb + 6] = -(s_r * wh * wd0)
    sc[sb + 7] = -(s_r * wh * wd1)
    sc[sb + 8] = -(s + s_r * wh * wd2)
    for i in range(3):
        qi = qo + 3 * i
        v[va + i] += w * (par[qi] * l0 + par[qi + 1] * l1 + par[qi + 2] * l2)
    # Q jl Q^T (jl at sc[sb:], t = Q jl at sc[sb + 9:], both row-major)
    for i in range(3):
        qi = qo + 3 * i
        for j in range(3):
            sc[sb + 9 + 3 * i + j] = (par[qi] * sc[sb + j] + par[qi + 1] * sc[sb + 3 + j]
                                      + par[qi + 2] * sc[sb + 6 + j])
    for i in range(3):
        ti = sb + 9 + 3 * i
        for j in range(3):
            qj = qo + 3 * j
            jv[ja + i * m + j] += w * (sc[ti] * par[qj] + sc[ti + 1] * par[qj + 1]
                                       + sc[ti + 2] * par[qj + 2])
    return 0


@_jit_inline
def _leaf_attractor(par, p, y, ya, v, va, jv, ja, m, w, sc, sb):
    """AttractorField.velocity_and_jacobian; par: dim, target (dim), vmax, width."""
    dim = int(par[p + 1])
    t0 = p + 2
    vmax, width = par[t0 + dim], par[t0 + dim + 1]
    rr = 0.0
    for i in range(dim):
        sc[sb + i] = y[ya + i] - par[t0 + i]
        rr += sc[sb + i] * sc[sb + i]
    r = math.sqrt(rr)
    s, s_r = _tanh_ratio(r, vmax, width)
    for i in range(dim):
        v[va + i] += w * (-s * sc[sb + i])
        for j in range(dim):
            jij = -s_r * sc[sb + i] * sc[sb + j]
            if i == j:
                jij -= s
            jv[ja + i * m + j] += w * jij
    return 0


@_jit_inline
def _spline_eval_s(par, p, s):
    """SplineField._eval_s: c(s), c'(s), c''(s) (s wraps around the loop)."""
    L = par[p + 1]
    nseg = int(par[p + 2])
    k0 = p + 11
    c0 = k0 + nseg
    s = s % L
    lo, hi = 0, nseg  # bisect_right(knots, s)
    while lo < hi:
        mid = (lo + hi) // 2
        if s < par[k0 + mid]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    if i < 0:
        i = 0
    if i > nseg - 1:
        i = nseg - 1
    t = s - par[k0 + i]
    o = c0 + 8 * i
    a0, a1, a2, a3 = par[o], par[o + 1], par[o + 2], par[o + 3]
    b0, b1, b2, b3 = par[o + 4], par[o + 5], par[o + 6], par[o + 7]
    return (((a0 * t + a1) * t + a2) * t + a3, ((b0 * t + b1) * t + b2) * t + b3,
            (3.0 * a0 * t + 2.0 * a1) * t + a2, (3.0 * b0 * t + 2.0 * b1) * t + b2,
            6.0 * a0 * t + 2.0 * a1, 6.0 * b0 * t + 2.0 * b1)


@_jit
def _spline_closest(par, p, y0, y1):
    """SplineField._closest (dense argmin, clamped Newton, golden-section fallback)."""
    L = par[p + 1]
    nseg = int(par[p + 2])
    m = int(par[p + 3])
    ds = par[p + 4]
    s_off = p + 11 + 9 * nseg
    d_off = s_off + m
    best = np.inf
    ib = 0
    for i in range(m):
        a = par[d_off + 2 * i] - y0
        b = par[d_off + 2 * i + 1] - y1
        dd = a * a + b * b
        if dd < best:
            best = dd
            ib = i
    s0 = par[s_off + ib]
    s = s0
    tol = 1e-13 * L
    for _ in range(30):
        px, py, p1x, p1y, p2x, p2y = _spline_eval_s(par, p, s)
        ex, ey = px - y0, py - y1
        g = ex * p1x + ey * p1y
        h = p1x * p1x + p1y * p1y + ex * p2x + ey * p2y
        if not h > 0.0:
            break
        step = -g / h
        step = max(-ds, min(ds, step))
        s += step
        if abs(step) < tol:
            if abs(s - s0) <= 2.0 * ds:
                return s % L
            break
    # golden-section search on [s0 - ds, s0 + ds] (pvfc.fields._math.golden_section_min, 80)
    lo, hi = s0 - ds, s0 + ds
    gr = _TWO_GOLD
    c = hi - gr * (hi - lo)
    d = lo + gr * (hi - lo)
    px, py, _, _, _, _ = _spline_eval_s(par, p, c)
    fc = (px - y0) ** 2 + (py - y1) ** 2
    px, py, _, _, _, _ = _spline_eval_s(par, p, d)
    fd = (px - y0) ** 2 + (py - y1) ** 2
    for _ in range(80):
        if fc < fd:
            hi, d, fd = d, c, fc
            c = hi - gr * (hi - lo)
            px, py, _, _, _, _ = _spline_eval_s(par, p, c)
            fc = (px - y0) ** 2 + (py - y1) ** 2
        else:
            lo, c, fc = c, d, fd
            d = lo + gr * (hi - lo)
            px, py, _, _, _, _ = _spline_eval_s(par, p, d)
            fd = (px - y0) ** 2 + (py - y1) ** 2
    s = c if fc < fd else d
    return s % L


@_jit_inline
def _leaf_spline(par, p, y, ya, v, va, jv, ja, m, w):
    """SplineField._eval; par: L, nseg, m, ds, orient, A, B, W, Wc, sigma, knots, coef, S, dense."""
    o, A, B, W, Wc, sgm = par[p + 5], par[p + 6], par[p + 7], par[p + 8], par[p + 9], par[p + 10]
    y0, y1 = y[ya], y[ya + 1]
    s = _spline_closest(par, p, y0, y1)
    px, py, p1x, p1y, p2x, p2y = _spline_eval_s(par, p, s)
    mt = math.hypot(p1x, p1y)
    tx, ty = p1x / mt, p1y / mt
    nx, ny = o * ty, -o * tx
    ex, ey = y0 - px, y1 - py
    d = ex * nx + ey * ny
    a, da, b, db = _profile(d, A, B, W, Wc)
    so = sgm * o
    taux, tauy = so * tx, so * ty
    den = mt * mt - (ex * p2x + ey * p2y)
    if not den > 1e-9 * mt * mt:
        return 1
    v[va] += w * (-a * nx + b * taux)
    v[va + 1] += w * (-a * ny + b * tauy)
    sx, sy = p1x / den, p1y / den
    tp = tx * p2x + ty * p2y
    dtx, dty = (p2x - tx * tp) / mt, (p2y - ty * tp) / mt
    dnx, dny = o * dty, -o * dtx
    cx = -da * nx + db * taux
    cy = -da * ny + db * tauy
    gx = -a * dnx + b * so * dtx
    gy = -a * dny + b * so * dty
    jv[ja] += w * (cx * nx + gx * sx)
    jv[ja + 1] += w * (cx * ny + gx * sy)
    jv[ja + m] += w * (cy * nx + gy * sx)
    jv[ja + m + 1] += w * (cy * ny + gy * sy)
    return 0


@_jit_inline
def _so3_log(sc, ro, oo, sb):
    """pvfc.fields._math.so3_log of the 3x3 r = sc[ro:ro + 9] (row-major) into sc[oo:oo + 3].

    sc[sb:sb + 12]: scratch (the near-pi branch).
    """
    cos_t = min(1.0, max(-1.0, 0.5 * (sc[ro] + sc[ro + 4] + sc[ro + 8] - 1.0)))
    th = math.acos(cos_t)
    vx, vy, vz = sc[ro + 7] - sc[ro + 5], sc[ro + 2] - sc[ro + 6], sc[ro + 3] - sc[ro + 1]
    if th < 1e-6:
        k = 0.5 + th * th / 12.0
        sc[oo], sc[oo + 1], sc[oo + 2] = k * vx, k * vy, k * vz
        return
    if th < math.pi - 1e-4:
        k = th / (2.0 * math.sin(th))
        sc[oo], sc[oo + 1], sc[oo + 2] = k * vx, k * vy, k * vz
        return
    # near pi: (R + R^T)/2 - cos(th) I = (1 - cos th) a a^T (scalar loops: no array
    # expressions, which numba compiles slowly); b at sc[sb:], the axis at sc[sb + 9:]
    for j in range(3):
        for k in range(3):
            sc[sb + 3 * j + k] = (0.5 * (sc[ro + 3 * j + k] + sc[ro + 3 * k + j])
                                  - (cos_t if j == k else 0.0))
    i = 0
    for j in range(1, 3):
        if sc[sb + 4 * j] > sc[sb + 4 * i]:
            i = j
    ax = sb + 9
    d0 = math.sqrt(max(sc[sb + 4 * i], 1e-300))
    for j in range(3):
        sc[ax + j] = sc[sb + 3 * j + i] / d0
    nrm = math.sqrt(sc[ax] * sc[ax] + sc[ax + 1] * sc[ax + 1] + sc[ax + 2] * sc[ax + 2])
    for j in range(3):
        sc[ax + j] = sc[ax + j] / nrm
    s = sc[ax] * vx + sc[ax + 1] * vy + sc[ax + 2] * vz
    if s < 0.0 or (s == 0.0 and sc[ax + i] < 0.0):
        for j in range(3):
            sc[ax + j] = -sc[ax + j]
    sc[oo], sc[oo + 1], sc[oo + 2] = th * sc[ax], th * sc[ax + 1], th * sc[ax + 2]


@_jit_inline
def _leaf_rotation(par, p, y, ya, v, va, jv, ja, m, w, sc, sb):
    """PoseField's orientation part: -k log3(R R_t^T) and -k Jl^-1(phi); par: k, R_t (9).

    Scratch: R R_t^T at sc[sb:], phi at sc[sb + 9:], Jl^-1 at sc[sb + 12:], the log's at
    sc[sb + 21:] (33 floats).
    """
    k = par[p + 1]
    rt = p + 2  # R_t = par[rt:rt + 9] row-major
    for i in range(3):
        for j in range(3):
            sc[sb + 3 * i + j] = (y[ya + 3 * i] * par[rt + 3 * j]
                                  + y[ya + 3 * i + 1] * par[rt + 3 * j + 1]
                                  + y[ya + 3 * i + 2] * par[rt + 3 * j + 2])
    ph = sb + 9
    _so3_log(sc, sb, ph, sb + 21)
    x, yy, z = sc[ph], sc[ph + 1], sc[ph + 2]
    t2 = x * x + yy * yy + z * z
    th = math.sqrt(t2)
    if th < 1e-4:
        c = 1.0 / 12.0 + t2 / 720.0
    else:
        c = 1.0 / t2 - 1.0 / (2.0 * th * math.tan(0.5 * th))
    d = 1.0 - c * t2
    jl = sb + 12
    sc[jl], sc[jl + 1], sc[jl + 2] = d + c * x * x, 0.5 * z + c * x * yy, -0.5 * yy + c * x * z
    sc[jl + 3], sc[jl + 4] = -0.5 * z + c * x * yy, d + c * yy * yy
    sc[jl + 5] = 0.5 * x + c * yy * z
    sc[jl + 6], sc[jl + 7], sc[jl + 8] = 0.5 * yy + c * x * z, -0.5 * x + c * yy * z, d + c * z * z
    for i in range(3):
        v[va + i] += w * (-k * sc[ph + i])
        for j in range(3):
            jv[ja + i * m + j] += w * (-k * sc[jl + 3 * i + j])
    return 0


@_jit_inline
def field_flat(pi, pb, npr, par, y, yb, v, vb, jv, jb, m, sc, sb):
    """Evaluate a field program at y = y[yb:]: v [m/s] and dv/dy [1/s] into v and jv; status.

    v into v[vb:vb + m], dv/dy into jv[jb:jb + m^2] (row-major); 0: ok. Flat indices only
    (no array views). The program's rows at pi[pb:pb + 5 npr] (integers, or integers held as
    floats); its parameters in par;
    sc[sb:sb + SCRATCH]: the leaves' temporaries (no allocation).
    """
    for i in range(m):
        v[vb + i] = 0.0
    for i in range(m * m):
        jv[jb + i] = 0.0
    for i in range(npr):
        r = pb + 5 * i
        code, p, yo = int(pi[r]), int(pi[r + 1]), int(pi[r + 2])
        vo, sub = int(pi[r + 3]), int(pi[r + 4])
        w = par[p]
        ya, va, ja = yb + yo, vb + vo, jb + vo * m + vo
        if code == PAPER_CIRCLE:
            st = _leaf_paper_circle(par, p, y, ya, v, va, jv, ja, m, w)
        elif code == IMPLICIT2D:
            st = _leaf_implicit2d(par, p, sub, y, ya, v, va, jv, ja, m, w)
        elif code == CONIC3D:
            st = _leaf_conic3d(par, p, y, ya, v, va, jv, ja, m, w, sc, sb)
        elif code == ATTRACTOR:
            st = _leaf_attractor(par, p, y, ya, v, va, jv, ja, m, w, sc, sb)
        elif code == SPLINE:
            st = _leaf_spline(par, p, y, ya, v, va, jv, ja, m, w)
        elif code == ROTATION:
            st = _leaf_rotation(par, p, y, ya, v, va, jv, ja, m, w, sc, sb)
        else:
            st = 3
        if st != 0:
            return st
    return 0


@_jit
def field_buf(buf, pb, npr, yb, vb, jb, m, sb):
    """:func:`field_flat` on one buffer (the controller's kernel calls this).

    The program's rows (integers held as floats), the parameters, y, v, dv/dy and the scratch
    in ``buf``: one array argument to pass instead of seven, each of which a call would
    reference-count.
    """
    return field_flat(buf, pb, npr, buf, buf, yb, buf, vb, buf, jb, m, buf, sb)


@_jit
def field_eval(prog, par, y, v, Jv, sc):
    """Evaluate a field program at y: v (m,) [m/s] and dv/dy (m, m) [1/s]; status (0: ok).

    ``prog``: its rows (n_leaves, 5); ``sc``: scratch of :data:`SCRATCH` floats. The batch and
    test entry point of :func:`field_flat` (which the controller's kernel calls on its flat
    buffers).
    """
    m = v.shape[0]
    return field_flat(prog.reshape(prog.size), 0, prog.shape[0], par, y, 0, v, 0,
                      Jv.reshape(m * m), 0, m, sc, 0)

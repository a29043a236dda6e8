"""Small numerical helpers shared by the field families (no public API).

Rotations follow Pinocchio's conventions: ``rpy = (roll, pitch, yaw)`` means
``R = Rz(yaw) Ry(pitch) Rx(roll)``, quaternions are ``(x, y, z, w)`` (Hamilton).
"""

from __future__ import annotations

import math

import numpy as np

CBRT_EPS = float(np.finfo(float).eps) ** (1.0 / 3.0)
"""Cube root of machine epsilon: the relative step that balances truncation and rounding
errors of a central difference."""


def tanh_ratio(r: float, amp: float, width: float) -> tuple[float, float]:
    """Return ``s = amp tanh(r / width) / r`` and ``s_r = (ds/dr) / r``, smooth at r = 0.

    ``-s(|w|) w`` is a convergence velocity of magnitude ``amp tanh(|w|/width)`` (bounded by
    ``amp``) and slope ``amp / width`` at w = 0; its Jacobian is
    ``-(s I + s_r w w^T)``. Both functions are even and analytic in r, so they are computed
    from their Taylor series for ``r / width < 1e-2`` (error O(x^6) ~ 1e-12 relative, below
    the rounding error of the closed form there).

    Args:
        r: the norm |w| >= 0 [m].
        amp: the saturation speed [m/s].
        width: the transition length [m] (> 0).
    """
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


# ------------------------------------------------------------------------------- rotations
def golden_section_min(f, lo: float, hi: float, iterations: int) -> tuple[float, float]:
    """Minimise a unimodal scalar function on [lo, hi] by golden-section search.

    Args:
        f: the function (float -> float).
        lo: lower end of the bracket.
        hi: upper end of the bracket.
        iterations: number of bracket reductions (each by 0.618).

    Returns:
        (x, f(x)) at the better of the two final interior points.
    """
    gr = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = hi - gr * (hi - lo), lo + gr * (hi - lo)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if fc < fd:
            hi, d, fd = d, c, fc
            c = hi - gr * (hi - lo)
            fc = f(c)
        else:
            lo, c, fc = c, d, fd
            d = lo + gr * (hi - lo)
            fd = f(d)
    return (c, fc) if fc < fd else (d, fd)


def skew(w: np.ndarray) -> np.ndarray:
    """Return the cross-product matrix [w]x, shape (3, 3)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation matrix exp([phi]x), shape (3, 3).

    Args:
        phi: rotation vector (axis times angle) [rad].
    """
    th = float(np.linalg.norm(phi))
    k = skew(phi)
    if th < 1e-8:
        return np.eye(3) + k + 0.5 * k @ k
    return np.eye(3) + math.sin(th) / th * k + (1.0 - math.cos(th)) / th**2 * (k @ k)


def so3_log(r: np.ndarray) -> np.ndarray:
    """Return the rotation vector phi with exp([phi]x) = r (angle in [0, pi]) [rad].

    At an angle of exactly pi the axis sign is not determined by r; the axis is then taken
    with a non-negative largest component (a documented, deterministic choice).

    Args:
        r: a rotation matrix, shape (3, 3).
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r.tolist()
    cos_t = min(1.0, max(-1.0, 0.5 * (r00 + r11 + r22 - 1.0)))
    th = math.acos(cos_t)
    vx, vy, vz = r21 - r12, r02 - r20, r10 - r01
    if th < 1e-6:
        k = 0.5 + th * th / 12.0  # th / (2 sin th) = 1/2 + th^2 / 12 + ...
        return np.array([k * vx, k * vy, k * vz])
    if th < math.pi - 1e-4:
        k = th / (2.0 * math.sin(th))
        return np.array([k * vx, k * vy, k * vz])
    # near pi: (R + R^T)/2 - cos(th) I = (1 - cos th) a a^T
    b = 0.5 * (r + r.T) - cos_t * np.eye(3)
    i = int(np.argmax(np.diag(b)))
    axis = b[:, i] / math.sqrt(max(b[i, i], 1e-300))
    axis /= np.linalg.norm(axis)
    s = float(axis @ np.array([vx, vy, vz]))
    if s < 0.0 or (s == 0.0 and axis[i] < 0.0):
        axis = -axis
    return th * axis


def so3_left_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    """Inverse left Jacobian of SO(3), shape (3, 3).

    ``log(exp([d]x) exp([phi]x)) = phi + Jl^-1(phi) d + O(d^2)``, i.e. for a rotation
    R = exp([phi]x) moving as R' = [omega]x R (omega in the world frame),
    ``d(phi)/dt = Jl^-1(phi) omega``. ``Jl^-1 = I - [phi]x/2 + c(th) [phi]x^2`` with
    ``c = 1/th^2 - cot(th/2) / (2 th)`` (-> 1/12 at th = 0, 1/pi^2 at th = pi); it is
    evaluated as ``(1 - c th^2) I - [phi]x / 2 + c phi phi^T`` ([phi]x^2 = phi phi^T - th^2 I).

    Args:
        phi: rotation vector [rad], angle <= pi.
    """
    x, y, z = (float(c) for c in phi)
    t2 = x * x + y * y + z * z
    th = math.sqrt(t2)
    if th < 1e-4:
        c = 1.0 / 12.0 + t2 / 720.0
    else:
        c = 1.0 / t2 - 1.0 / (2.0 * th * math.tan(0.5 * th))
    d = 1.0 - c * t2
    return np.array(
        [
            [d + c * x * x, 0.5 * z + c * x * y, -0.5 * y + c * x * z],
            [-0.5 * z + c * x * y, d + c * y * y, 0.5 * x + c * y * z],
            [0.5 * y + c * x * z, -0.5 * x + c * y * z, d + c * z * z],
        ]
    )


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrix Rz(yaw) Ry(pitch) Rx(roll) (Pinocchio's ``rpyToMatrix``).

    Args:
        rpy: (roll, pitch, yaw) [rad].
    """
    cr, sr = math.cos(rpy[0]), math.sin(rpy[0])
    cp, sp = math.cos(rpy[1]), math.sin(rpy[1])
    cy, sy = math.cos(rpy[2]), math.sin(rpy[2])
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w) (Hamilton convention).

    Args:
        q: the quaternion (x, y, z, w), normalised by the caller.
    """
    x, y, z, w = (float(c) for c in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def plane_basis(normal: np.ndarray, angle: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Return an orthonormal in-plane basis (e1, e2) with e1 x e2 = normal.

    e1 is the world x axis projected onto the plane (the world y axis if x is within ~25 deg
    of the normal), then turned by ``angle`` about the normal (right-hand rule).

    Args:
        normal: unit plane normal (world frame).
        angle: rotation of e1 about the normal [rad].
    """
    ref = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - (ref @ normal) * normal
    e1 /= math.hypot(*e1.tolist())
    e2 = np.cross(normal, e1)
    c, s = math.cos(angle), math.sin(angle)
    return c * e1 + s * e2, -s * e1 + c * e2


# ------------------------------------------------------------------------------- polylines
def polyline_distance(points: np.ndarray, y: np.ndarray, closed: bool = True) -> float:
    """Distance from y to a polyline through ``points`` (closed: last joins first) [m].

    Args:
        points: vertices, shape (k, d).
        y: query point, shape (d,).
        closed: whether the polyline is a loop.
    """
    a = points
    b = np.roll(points, -1, axis=0) if closed else points[1:]
    if not closed:
        a = points[:-1]
    if len(a) == 0:
        return float(np.linalg.norm(points[0] - y))
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    t = np.einsum("ij,ij->i", y - a, ab) / np.where(den > 0.0, den, 1.0)
    t = np.clip(t, 0.0, 1.0)
    proj = a + t[:, None] * ab
    return float(np.sqrt(np.min(np.einsum("ij,ij->i", proj - y, proj - y))))


def polyline_self_intersects(p: np.ndarray) -> bool:
    """Whether a closed 2-D polyline crosses itself (non-adjacent segments intersect).

    Args:
        p: vertices of the closed polyline, shape (k, 2).
    """
    a = p
    b = np.roll(p, -1, axis=0)
    k = len(p)

    def orient(o, q, r):
        return (q[..., 0] - o[..., 0]) * (r[..., 1] - o[..., 1]) - (q[..., 1] - o[..., 1]) * (
            r[..., 0] - o[..., 0]
        )

    A, B = a[:, None, :], b[:, None, :]
    C, D = a[None, :, :], b[None, :, :]
    d1 = orient(A, B, C)
    d2 = orient(A, B, D)
    d3 = orient(C, D, A)
    d4 = orient(C, D, B)
    cross = (d1 * d2 < 0.0) & (d3 * d4 < 0.0)
    i, j = np.nonzero(np.triu(cross, k=2))
    adjacent = (i == 0) & (j == k - 1)
    return bool(np.any(~adjacent))

"""pvfc.dls.damped_gram against numpy.linalg (an oracle that shares none of its code).

The closed forms (m = 1, 2, 3), the eigh path (m > 3) and the damping schedule of the module
docstring: sigma_min from ``numpy.linalg.svd``, G from ``numpy.linalg.inv``, the eigenvector
from ``numpy.linalg.eigh``, and d(lambda^2)/dt by a finite difference of the schedule along a
Jacobian path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pvfc.dls import Damping, damped_gram, gram2_scalar, pinv
from pvfc.exceptions import SingularityError


def schedule(sigma: float, eps: float, lam_max: float) -> float:
    """lambda^2(sigma), written from the module docstring."""
    if sigma >= eps:
        return 0.0
    return lam_max**2 * (1.0 - (sigma / eps) ** 2) ** 2


def jacobians(m: int, count: int, seed: int):
    """Random m x n Jacobians, n = m + 2, with sigma_min spread over [1e-3, 1] (log)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        n = m + 2
        U, _ = np.linalg.qr(rng.normal(size=(m, m)))
        V, _ = np.linalg.qr(rng.normal(size=(n, n)))
        s = np.sort(10.0 ** rng.uniform(-3, 0, m))[::-1]
        yield (U * s) @ V[:m, :]


@pytest.mark.parametrize("m", [1, 2, 3, 4, 6])
@pytest.mark.parametrize("damping", [Damping(0.0, 0.0), Damping(0.02, 0.02), Damping(0.5, 0.1)],
                         ids=["undamped", "default", "wide"])
def test_damped_gram_matches_numpy_linalg(m, damping):
    eps, lam_max = damping
    damped_seen = 0
    for J in jacobians(m, 60, seed=10 * m + int(100 * eps)):
        sv = np.linalg.svd(J, compute_uv=False)
        sigma = float(sv.min())
        JJt = J @ J.T
        g = damped_gram(J, damping)
        # the closed forms lose ~eps * sigma_max^2 / sigma in sigma (the eigenvalue formula
        # resolves sigma^2 to ~1e-16 of the largest, sigma_max <= 1 here)
        assert g.sigma_min == pytest.approx(sigma, rel=1e-9, abs=1e-13 / sigma)
        lam2 = schedule(sigma, eps, lam_max)
        assert g.lambda2 == pytest.approx(lam2, rel=1e-8, abs=1e-18)
        G = np.linalg.inv(JJt + lam2 * np.eye(m))
        # G's condition number is up to 1e6 here: rounding ~1e-16 * cond relative
        np.testing.assert_allclose(g.G, G, rtol=1e-8, atol=1e-8 * np.abs(G).max())
        np.testing.assert_allclose(pinv(J, damping), J.T @ G, rtol=1e-8,
                                   atol=1e-8 * np.abs(J.T @ G).max())
        if lam2 > 0.0:
            damped_seen += 1
            w, U = np.linalg.eigh(JJt)
            u = U[:, 0]
            assert abs(float(g.u_min @ u)) == pytest.approx(1.0, abs=1e-8)  # up to sign
            # dlambda2/dt = coef * u^T Jdot J^T u: finite difference of lambda^2(sigma(J + t Jd))
            Jd = np.random.default_rng(1).normal(size=J.shape)
            h = 1e-5  # sigma moves by ~|Jd| h ~ 3e-5, below its gaps to the others

            def lam2_at(t, J=J, Jd=Jd):
                return schedule(float(np.linalg.svd(J + t * Jd, compute_uv=False).min()),
                                eps, lam_max)

            # five-point central difference: truncation ~h^4 |Jd|^5 / sigma^4 <~ 1e-5 of the
            # derivative's scale |coef| |Jd| |J|, rounding ~1e-16 / h relative
            fd = (8 * (lam2_at(h) - lam2_at(-h)) - (lam2_at(2 * h) - lam2_at(-2 * h))) / (12 * h)
            got = g.dlambda2_coef * float(g.u_min @ (Jd @ (J.T @ g.u_min)))
            scale = abs(g.dlambda2_coef) * np.linalg.norm(Jd, 2) * np.linalg.norm(J, 2)
            assert got == pytest.approx(fd, rel=1e-6, abs=1e-5 * scale)
        else:
            assert g.dlambda2_coef == 0.0 and g.u_min is None
    if eps > 0.0 and m <= 4:
        assert damped_seen > 0  # the damped branch was exercised


def test_gram2_scalar_eigenvector_and_ordering():
    """gram2_scalar on diagonal and nearly diagonal J J^T (the eigenvector branches)."""
    for a, b, c in [(1e-4, 0.0, 1.0), (1.0, 0.0, 1e-4), (1e-4, 1e-9, 1e-4 + 1e-12),
                    (0.3, 0.2, 0.15)]:
        JJt = np.array([[a, b], [b, c]])
        w, U = np.linalg.eigh(JJt)
        g11, g12, g22, sigma, lam2, coef, u1, u2 = gram2_scalar(a, b, c, 1.0, 0.1)
        assert sigma == pytest.approx(math.sqrt(w[0]), rel=1e-9)
        assert lam2 == pytest.approx(schedule(math.sqrt(w[0]), 1.0, 0.1), rel=1e-9)
        np.testing.assert_allclose([[g11, g12], [g12, g22]],
                                   np.linalg.inv(JJt + lam2 * np.eye(2)), rtol=1e-9)
        assert abs(u1 * U[0, 0] + u2 * U[1, 0]) == pytest.approx(1.0, abs=1e-6)


def test_undamped_singular_jacobian_raises():
    J = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0]])  # rank 1
    with pytest.raises(SingularityError):
        damped_gram(J, Damping(0.0, 0.0))
    g = damped_gram(J, Damping(0.02, 0.02))
    assert g.sigma_min == pytest.approx(0.0, abs=1e-7) and g.lambda2 == pytest.approx(0.02**2)

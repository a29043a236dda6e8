r"""Gaussian mixture regression (GMR) of velocity on position: the fit and the evaluation.

The joint density of position and velocity :math:`\xi = (x, \dot x) \in R^{2d}` is a
Gaussian mixture :math:`p(\xi) = \sum_k \pi_k N(\xi; \mu_k, \Sigma_k)`, fitted by
expectation-maximisation (Dempster, Laird & Rubin 1977) from a seeded k-means++ start
(Arthur & Vassilvitskii 2007). The regression is the conditional mean (Cohn, Ghahramani &
Jordan 1996; Calinon 2007, the form used by SEDS):

.. math::

    f(x) = \sum_k h_k(x)\,\big(\mu_{\dot x,k} + A_k (x - \mu_{x,k})\big), \qquad
    A_k = \Sigma_{\dot x x,k} \Sigma_{xx,k}^{-1}, \qquad
    h_k(x) = \frac{\pi_k N(x; \mu_{x,k}, \Sigma_{xx,k})}
                  {\sum_j \pi_j N(x; \mu_{x,j}, \Sigma_{xx,j})}.

Its Jacobian is analytic: with :math:`g_k = -\Sigma_{xx,k}^{-1}(x - \mu_{x,k})` and
:math:`\bar g = \sum_j h_j g_j`, :math:`\partial h_k/\partial x = h_k (g_k - \bar g)` and

.. math::

    \partial f/\partial x = \sum_k h_k A_k + \sum_k h_k f_k (g_k - \bar g)^T .

Everything here is a pure function of NumPy arrays (batched over points; no Python objects in
the evaluation), so it can be compiled later. Units: positions [m], velocities [m/s].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["GMRParams", "fit_gmm", "gmr_eval", "gmr_params", "outlyingness"]


class GMRParams(NamedTuple):
    """The arrays the regression needs (derived once from the mixture).

    Attributes:
        log_prior: log pi_k plus the Gaussian's normaliser, shape (K,).
        log_pi: log pi_k, shape (K,).
        mu_x: position means, shape (K, d) [m].
        mu_v: velocity means, shape (K, d) [m/s].
        inv_xx: inverses of Sigma_xx,k, shape (K, d, d) [1/m^2].
        A: regression matrices Sigma_vx,k Sigma_xx,k^-1, shape (K, d, d) [1/s].
    """

    log_prior: np.ndarray
    log_pi: np.ndarray
    mu_x: np.ndarray
    mu_v: np.ndarray
    inv_xx: np.ndarray
    A: np.ndarray


def gmr_params(priors: np.ndarray, means: np.ndarray, covs: np.ndarray) -> GMRParams:
    """Derive the regression arrays from a mixture over (x, xdot).

    Args:
        priors: mixture weights, shape (K,), positive, summing to 1.
        means: means, shape (K, 2d): position [m] then velocity [m/s].
        covs: covariances, shape (K, 2d, 2d), symmetric positive definite.

    Returns:
        The :class:`GMRParams`.
    """
    d = means.shape[1] // 2
    sxx = covs[:, :d, :d]
    svx = covs[:, d:, :d]
    inv_xx = np.linalg.inv(sxx)
    inv_xx = 0.5 * (inv_xx + np.transpose(inv_xx, (0, 2, 1)))
    _, logdet = np.linalg.slogdet(sxx)
    log_prior = np.log(priors) - 0.5 * logdet - 0.5 * d * math.log(2.0 * math.pi)
    A = svx @ inv_xx
    return GMRParams(log_prior, np.log(priors), means[:, :d].copy(), means[:, d:].copy(), inv_xx, A)


def gmr_eval(
    x: np.ndarray, p: GMRParams, want_jac: bool = True, want_q: bool = False
) -> tuple[np.ndarray, ...]:
    """Evaluate the regression f(x) and its Jacobian at many points.

    Args:
        x: positions, shape (n, d) [m].
        p: the regression arrays.
        want_jac: whether to compute df/dx.
        want_q: whether to append the outlyingness q and dq/dx (see :func:`outlyingness`),
            sharing the Mahalanobis distances.

    Returns:
        f of shape (n, d) [m/s] and df/dx of shape (n, d, d) [1/s] (None if not wanted),
        then (if ``want_q``) q (n,) and dq/dx (n, d) [1/m].
    """
    e = x[:, None, :] - p.mu_x[None, :, :]  # (n, K, d)
    se = np.einsum("kij,nkj->nki", p.inv_xx, e)  # Sigma^-1 (x - mu)
    m2 = np.einsum("nki,nki->nk", e, se)
    extra: tuple[np.ndarray, ...] = ()
    if want_q:
        extra = _outlying(m2, se, p)
    logw = p.log_prior[None, :] - 0.5 * m2
    logw -= logw.max(axis=1, keepdims=True)
    w = np.exp(logw)
    h = w / w.sum(axis=1, keepdims=True)  # (n, K)
    fk = p.mu_v[None, :, :] + np.einsum("kij,nkj->nki", p.A, e)  # (n, K, d)
    f = np.einsum("nk,nki->ni", h, fk)
    if not want_jac:
        return (f, None, *extra)
    g = -se
    gbar = np.einsum("nk,nki->ni", h, g)
    jac = np.einsum("nk,kij->nij", h, p.A) + np.einsum(
        "nk,nki,nkj->nij", h, fk, g - gbar[:, None, :]
    )
    return (f, jac, *extra)


def outlyingness(x: np.ndarray, p: GMRParams) -> tuple[np.ndarray, np.ndarray]:
    r"""How far points lie from the data: q = -log sum_k pi_k exp(-m_k^2 / 2), and dq/dx.

    m_k is the Mahalanobis distance to component k's position marginal; q >= 0, q ~ m^2/2
    far from every component. Its gradient is :math:`\sum_k u_k \Sigma_{xx,k}^{-1}(x -
    \mu_{x,k})` with u the softmax of log pi_k - m_k^2 / 2.

    Args:
        x: positions, shape (n, d) [m].
        p: the regression arrays.

    Returns:
        q of shape (n,) and dq/dx of shape (n, d) [1/m].
    """
    e = x[:, None, :] - p.mu_x[None, :, :]
    se = np.einsum("kij,nkj->nki", p.inv_xx, e)
    return _outlying(np.einsum("nki,nki->nk", e, se), se, p)


def _outlying(m2: np.ndarray, se: np.ndarray, p: GMRParams) -> tuple[np.ndarray, np.ndarray]:
    logu = p.log_pi[None, :] - 0.5 * m2
    mx = logu.max(axis=1, keepdims=True)
    w = np.exp(logu - mx)
    tot = w.sum(axis=1, keepdims=True)
    q = -(mx[:, 0] + np.log(tot[:, 0]))
    u = w / tot
    return q, np.einsum("nk,nki->ni", u, se)


# ------------------------------------------------------------------------------ fitting
def _kmeanspp(z: np.ndarray, k: int, rng: np.random.Generator, iters: int = 30) -> np.ndarray:
    """Seeded k-means++ then Lloyd iterations on standardised data; return labels (n,)."""
    n = z.shape[0]
    centers = [z[int(rng.integers(n))]]
    d2 = np.sum((z - centers[0]) ** 2, axis=1)
    for _ in range(1, k):
        tot = float(d2.sum())
        idx = int(rng.choice(n, p=d2 / tot)) if tot > 0 else int(rng.integers(n))
        centers.append(z[idx])
        d2 = np.minimum(d2, np.sum((z - z[idx]) ** 2, axis=1))
    c = np.array(centers)
    labels = np.zeros(n, dtype=int)
    for _ in range(iters):
        dist = np.sum((z[:, None, :] - c[None, :, :]) ** 2, axis=2)
        new = np.argmin(dist, axis=1)
        for j in range(k):
            if np.any(new == j):
                c[j] = z[new == j].mean(axis=0)
        if np.array_equal(new, labels):
            break
        labels = new
    return labels


def _log_gauss(data: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """log N(data_n; mu_k, Sigma_k), shape (n, K)."""
    dim = data.shape[1]
    chol = np.linalg.cholesky(covs)
    out = np.empty((data.shape[0], means.shape[0]))
    for k in range(means.shape[0]):
        sol = np.linalg.solve(chol[k], (data - means[k]).T)
        out[:, k] = (
            -0.5 * np.sum(sol * sol, axis=0)
            - np.sum(np.log(np.diag(chol[k])))
            - 0.5 * dim * math.log(2.0 * math.pi)
        )
    return out


def fit_gmm(
    data: np.ndarray,
    n_components: int,
    seed: int,
    *,
    reg: float = 1e-4,
    max_iter: int = 500,
    tol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, float]]:
    """Fit a Gaussian mixture by EM from a seeded k-means++ start.

    Deterministic: the same data, seed and library versions give the same mixture (the only
    random draws are the k-means++ seeds, from ``numpy.random.default_rng(seed)``).

    Args:
        data: samples, shape (n, D) (here D = 2d: position [m] then velocity [m/s]).
        n_components: number of Gaussians K (1 <= K <= n / 10).
        seed: the seed of the k-means++ initialisation.
        reg: covariance regulariser, as a fraction of each coordinate's variance (added to
            the diagonal at every M-step so no component collapses).
        max_iter: largest number of EM iterations.
        tol: stop when the mean log-likelihood improves by less than this.

    Returns:
        priors (K,), means (K, D), covariances (K, D, D) and ``{"log_likelihood", "iterations"}``.
    """
    n, dim = data.shape
    scale = data.std(axis=0)
    scale[scale <= 0] = 1.0
    rng = np.random.default_rng(seed)
    labels = _kmeanspp((data - data.mean(axis=0)) / scale, n_components, rng)
    ridge = np.diag(reg * scale**2)
    resp = np.zeros((n, n_components))
    resp[np.arange(n), labels] = 1.0
    prev = -math.inf
    it = 0
    ll = -math.inf
    for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
        # M-step
        nk = resp.sum(axis=0) + 1e-12
        priors = nk / n
        means = (resp.T @ data) / nk[:, None]
        covs = np.empty((n_components, dim, dim))
        for k in range(n_components):
            e = data - means[k]
            covs[k] = (resp[:, k, None] * e).T @ e / nk[k] + ridge
            covs[k] = 0.5 * (covs[k] + covs[k].T)
        # E-step
        logp = _log_gauss(data, means, covs) + np.log(priors)[None, :]
        mx = logp.max(axis=1, keepdims=True)
        lse = mx[:, 0] + np.log(np.exp(logp - mx).sum(axis=1))
        resp = np.exp(logp - lse[:, None])
        ll = float(lse.mean())
        if ll - prev < tol:
            break
        prev = ll
    return priors, means, covs, {"log_likelihood": ll, "iterations": float(it)}

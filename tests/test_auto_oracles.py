"""Issue 29: the automatic gains' two sampled-loop guards, each in a case where it binds, checked
against the sampled loop's eigenvalues computed here from M(q0), T and K_v.

The oracle is the loop itself, not pvfc.auto: with the torque K_v xi held over a period and an
ideal velocity measurement, e_{k+1} = (I - T M^-1 K_v) e_k (pvfc/auto.py's docstring, "Why
mu < 2"); each joint alone (M_ii) has the eigenvalue 1 - T K_v,i / M_ii, which the per-joint
guard K_v,i T / M_ii <= 0.5 keeps at >= 0.5; the coupled loop's eigenvalues 1 - mu (numpy's
general eigvals of the non-symmetric T M^-1 K_v) must keep mu <= 4/3, and the loop with the
implicit filter (gain a = A T) must have a spectral radius below 1. The documented constants
(kappa = 25 1/s, the inertia floor 0.01, 0.5, 4/3) are written as literals.
"""

from __future__ import annotations

import numpy as np
import pytest

from pvfc import auto
from pvfc.robot import load_robot


def sampled_mu(M: np.ndarray, Kv: np.ndarray, T: float) -> np.ndarray:
    """The eigenvalues mu of T M^-1 K_v (real: similar to a symmetric positive definite)."""
    mu = np.linalg.eigvals(T * np.linalg.solve(M, np.diag(Kv)))
    assert np.max(np.abs(mu.imag)) < 1e-9 * np.max(np.abs(mu.real))
    return np.sort(mu.real)


def filter_loop_radius(M: np.ndarray, Kv: np.ndarray, T: float, a: float) -> float:
    """Spectral radius of the sampled loop with the implicit filter (auto.py's docstring):
    (e, xi)_k = [[I, -B], [a/(1+a) I, (I - a B / 2) / (1 + a)]] (e, xi)_{k-1}, B = T M^-1 K_v."""
    n = M.shape[0]
    B = T * np.linalg.solve(M, np.diag(Kv))
    eye = np.eye(n)
    F = np.block([[eye, -B], [a / (1 + a) * eye, (eye - 0.5 * a * B) / (1 + a)]])
    return float(np.max(np.abs(np.linalg.eigvals(F))))


def test_the_per_joint_guard_binds_on_the_paper_arm_at_40_ms():
    """T = 40 ms: kappa T = 1 > 0.5, so K_v,i = 0.5 M_ii / T on both joints, each joint's
    sampled loop keeps its eigenvalue 1 - T K_v,i / M_ii = 0.5 (the kappa gains would put it
    at 0), and the coupled mu (0.56) stays under 4/3, so nothing else lowers them."""
    r = load_robot("paper_2link")
    q0 = np.asarray(r.q_ref, dtype=float)
    T = 0.04
    Kv, _ = auto.auto_gains(r, q0, "sampled", T, None)
    M = r.mass(q0)
    d = np.diag(M)
    kappa_gains = 25.0 * np.maximum(d, 0.01 * d.max())
    assert np.all(1 - T * kappa_gains / d < 0.5)  # the guard must bind in this case
    want = np.minimum(kappa_gains, 0.5 * d / T)
    assert sampled_mu(M, want, T)[-1] < 4 / 3  # so the eigenvalue bound does not move them
    np.testing.assert_allclose(Kv, want, rtol=1e-9)
    assert np.all(1 - T * Kv / d >= 0.5 - 1e-12)
    assert filter_loop_radius(M, Kv, T, 0.3) < 1


@pytest.mark.parametrize("name, T", [("xarm7", 0.004), ("xarm7", 0.01)])
def test_the_eigenvalue_bound_binds_on_a_coupled_arm(name, T):
    """The per-joint gains alone leave a coupled mode with mu > 2 (the sampled loop with the
    filter unstable, spectral radius >= 1); the automatic gains bring every mu at q0 to at most
    4/3 (the loop's eigenvalues 1 - mu in [-1/3, 1)) and the loop with the filter stable."""
    r = load_robot(name)
    q0 = np.asarray(r.q_ref, dtype=float)
    M = r.mass(q0)
    d = np.diag(M)
    per_joint = np.minimum(25.0 * np.maximum(d, 0.01 * d.max()), 0.5 * d / T)
    assert sampled_mu(M, per_joint, T)[-1] > 2.0  # the bound must bind in this case
    assert filter_loop_radius(M, per_joint, T, 0.3) >= 1.0
    Kv, A = auto.auto_gains(r, q0, "sampled", T, None)
    mu = sampled_mu(M, Kv, T)
    assert mu[0] > 0 and mu[-1] <= 4 / 3 * (1 + 1e-9)
    assert filter_loop_radius(M, Kv, T, A * T) < 1.0
    assert np.all(Kv <= per_joint * (1 + 1e-12))  # the bound only lowers gains


def test_a_light_joint_gets_the_inertia_floor_gain():
    """so101 at T = 1 ms: the gripper's M_ii (4e-5 kg m^2) is below 0.01 x the heaviest joint's
    (8e-3): its gain is 25 x 0.01 x max M_ii, the others 25 M_ii (neither the per-joint guard
    nor the coupled bound binds: mu = 0.22 here)."""
    r = load_robot("so101")
    q0 = np.asarray(r.q_ref, dtype=float)
    T = 1e-3
    M = r.mass(q0)
    d = np.diag(M)
    light = d < 0.01 * d.max()
    assert light.any() and not light.all()  # the floor must bind on some joint, not all
    want = 25.0 * np.where(light, 0.01 * d.max(), d)
    assert np.all(T * want / d <= 0.5) and sampled_mu(M, want, T)[-1] < 4 / 3
    Kv, _ = auto.auto_gains(r, q0, "sampled", T, None)
    np.testing.assert_allclose(Kv, want, rtol=1e-9)

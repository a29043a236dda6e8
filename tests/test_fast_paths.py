"""The hot-path specialisations checked against the general code they replace.

The scalar 2 x 2 controller step (now the compiled step, ``pvfc.kernels``), the row-slice
selection of the workspace and the blocked torque statistics of the simulation loop must equal
the general NumPy formulas to rounding; the plant's RK4 (its plain-float, NumPy and compiled
paths) must equal an independent RK4 (Butcher tableau on the CRBA dynamics) to rounding and
converge at fourth order against SciPy's DOP853 (the compiled controller step in general:
``test_kernels.py``).
"""

from __future__ import annotations

from itertools import combinations, permutations

import numpy as np
import pytest


def test_workspace_row_slices_select_the_task_rows():
    from pvfc.robot.model import _as_slice

    J6 = np.arange(6 * 4, dtype=float).reshape(6, 4)
    for k in (1, 2, 3, 6):
        for rows in permutations(range(6), k):
            if k > 3 and rows != tuple(range(6)):
                continue
            np.testing.assert_array_equal(J6[_as_slice(rows)], J6[list(rows)])
    for rows in combinations(range(6), 3):
        np.testing.assert_array_equal(J6[_as_slice(rows)], J6[list(rows)])


@pytest.mark.parametrize("samples,start", [(10, 3), (2500, 1300), (3000, 0), (1025, 1024)])
def test_blocked_torque_stats_equal_per_sample_reference(samples, start):
    from pvfc.sim.loop import _TorqueStats

    class Out:
        def __init__(self, tau, sat):
            self.tau, self.saturated = tau, sat

    rng = np.random.default_rng(5)
    taus = rng.normal(size=(samples, 3)) * [1.0, 10.0, 0.1]
    stats = _TorqueStats(3, start)
    for k, tau in enumerate(taus):
        stats.add(k, Out(tau, k % 7 == 0))
    stats.flush()
    d = np.diff(taus[start:], axis=0)
    assert stats.count == d.shape[0]
    np.testing.assert_allclose(stats.peak, np.abs(taus).max(axis=0), rtol=0, atol=0)
    if d.shape[0] >= 2:
        # population std of the differences; the running-sum formula loses ~1e-12 relative
        np.testing.assert_allclose(stats.chatter(), d.std(axis=0), rtol=1e-9)
    assert stats.saturated == len(range(0, samples, 7)) and stats.samples == samples


@pytest.mark.parametrize("name", ["paper_2link", "double_pendulum", "panda"])
def test_plant_rk4_fast_paths_equal_the_array_formula(name):
    from conftest import robot

    from pvfc.sim import Plant

    r = robot(name)
    rng = np.random.default_rng(3)
    q = np.asarray(r.q_ref) + rng.uniform(-0.2, 0.2, r.n)
    qd, tau = rng.normal(size=r.n), rng.normal(size=r.n)
    for coulomb, compiled in ((None, True), (0.3, True), (None, False), (0.3, False)):
        p = Plant(r, friction_coulomb=coulomb)
        if not compiled:  # the NumPy reference (what PVFC_NO_JIT=1 runs)
            p._compiled_rk4 = None
        ref_q, ref_qd = q, qd
        for _ in range(3):  # the NumPy formula, written as the module's fallback
            a1 = p.acceleration(ref_q, ref_qd, tau)
            v2 = ref_qd + 5e-4 * a1
            a2 = p.acceleration(ref_q + 5e-4 * ref_qd, v2, tau)
            v3 = ref_qd + 5e-4 * a2
            a3 = p.acceleration(ref_q + 5e-4 * v2, v3, tau)
            v4 = ref_qd + 1e-3 * a3
            a4 = p.acceleration(ref_q + 1e-3 * v3, v4, tau)
            ref_q = ref_q + (1e-3 / 6) * (ref_qd + 2.0 * (v2 + v3) + v4)
            ref_qd = ref_qd + (1e-3 / 6) * (a1 + 2.0 * (a2 + a3) + a4)
        got_q, got_qd = p.rk4(q, qd, tau, 1e-3, 3)
        # same operations in the same order on IEEE doubles; only np.tanh vs math.tanh in the
        # Coulomb term may differ in the last bit
        np.testing.assert_allclose(got_q, ref_q, rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(got_qd, ref_qd, rtol=1e-13, atol=1e-13)


def _acceleration_crba(r, fv, fc, v_eps):
    """qddot of (2) by M(q)^-1 (tau - C(q, qd) qd - g(q) - friction): CRBA + Coriolis matrix,
    independent of the plant's ABA path."""

    def acc(q, qd, tau):
        t = tau - fv * qd - fc * np.tanh(qd / v_eps)
        return np.linalg.solve(r.mass(q), t - r.coriolis(q, qd) @ qd - r.gravity(q))

    return acc


def _rk4_tableau(f, x, h, steps):
    """Classical RK4 from its Butcher tableau on the stacked state x = (q, qd)."""
    A = [[], [0.5], [0.0, 0.5], [0.0, 0.0, 1.0]]
    b = [1 / 6, 1 / 3, 1 / 3, 1 / 6]
    for _ in range(steps):
        ks = []
        for row in A:
            ks.append(f(x + h * sum((a * k for a, k in zip(row, ks, strict=False)),
                                    np.zeros_like(x))))
        x = x + h * sum(bi * k for bi, k in zip(b, ks, strict=True))
    return x


@pytest.mark.parametrize("name", ["paper_2link", "double_pendulum", "z1", "ur5", "panda"])
def test_plant_rk4_equals_an_independent_rk4(name):
    """Plant.rk4 (compiled, and the NumPy reference) against RK4 from the
    Butcher tableau on M^-1 (tau - C qd - g - friction)."""
    from conftest import robot

    from pvfc.sim import Plant

    r = robot(name)
    n = r.n
    rng = np.random.default_rng(3)
    q = np.asarray(r.q_ref) + rng.uniform(-0.2, 0.2, n)
    qd, tau = rng.normal(size=n), rng.normal(size=n)
    for coulomb, compiled in ((None, True), (0.3, True), (None, False), (0.3, False)):
        p = Plant(r, friction_coulomb=coulomb)
        if not compiled:  # the NumPy reference (what PVFC_NO_JIT=1 runs)
            p._compiled_rk4 = None
        acc = _acceleration_crba(r, p.F_v, p.F_c, p.v_eps)

        def f(x, acc=acc):
            return np.concatenate([x[n:], acc(x[:n], x[n:], tau)])

        ref = _rk4_tableau(f, np.concatenate([q, qd]), 1e-3, 3)
        got_q, got_qd = p.rk4(q, qd, tau, 1e-3, 3)
        # ABA against a CRBA solve: rounding ~1e-13 relative on the accelerations (the
        # light wrist links of an arm make M ill-conditioned, cond ~1e4), times h
        np.testing.assert_allclose(got_q, ref[:n], rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(got_qd, ref[n:], rtol=1e-9, atol=1e-10)


def test_plant_rk4_converges_at_fourth_order_on_a_7_joint_arm():
    """n > 4 (the NumPy path) against SciPy's DOP853 at tight tolerance: error ~ h^4."""
    from conftest import robot
    from scipy.integrate import solve_ivp

    from pvfc.sim import Plant

    r = robot("panda")
    n = r.n
    rng = np.random.default_rng(4)
    q, qd = np.asarray(r.q_ref) + rng.uniform(-0.2, 0.2, n), rng.normal(size=n)
    tau = rng.normal(size=n)
    # viscous friction only: the smoothed Coulomb term (rate F_c / v_eps) is stiff at this h
    p = Plant(r, friction_coulomb=0.0)
    acc = _acceleration_crba(r, p.F_v, p.F_c, p.v_eps)
    span = 0.02
    sol = solve_ivp(lambda t, x: np.concatenate([x[n:], acc(x[:n], x[n:], tau)]),
                    (0.0, span), np.concatenate([q, qd]), method="DOP853", rtol=1e-12,
                    atol=1e-12)
    exact = sol.y[:, -1]
    errs = []
    for steps in (10, 20):  # errors ~1e-10 and ~7e-12, far above DOP853's ~1e-15 here
        got_q, got_qd = p.rk4(q, qd, tau, span / steps, steps)
        errs.append(np.abs(np.concatenate([got_q, got_qd]) - exact).max())
    # halving h divides the global error by ~2^4 = 16 (12-20 allows for the next order term)
    assert 12.0 < errs[0] / errs[1] < 20.0, errs
    assert errs[1] < 1e-10


def test_plant_subclass_overriding_acceleration_takes_the_numpy_rk4():
    """The compiled RK4 stands for Plant.acceleration (declared ``kernel``): an override
    without the declaration integrates in NumPy, so the override is honoured."""
    from conftest import robot

    from pvfc import kernels
    from pvfc.sim import Plant

    class Braked(Plant):
        def acceleration(self, q, qd, tau):
            return super().acceleration(q, qd, tau) - 3.0 * qd

    r = robot("panda")
    q, qd, tau = np.asarray(r.q_ref, float), np.full(r.n, 0.2), np.zeros(r.n)
    plain, braked = Plant(r), Braked(r)
    assert braked._compiled_rk4 is None
    assert (plain._compiled_rk4 is not None) == kernels.jit_enabled()
    _, v_plain = plain.rk4(q, qd, tau, 1e-3, 5)
    _, v_braked = braked.rk4(q, qd, tau, 1e-3, 5)
    h = 1e-3
    ref_q, ref_qd = q, qd
    for _ in range(5):  # the RK4 formula on the override
        a1 = braked.acceleration(ref_q, ref_qd, tau)
        v2 = ref_qd + 0.5 * h * a1
        a2 = braked.acceleration(ref_q + 0.5 * h * ref_qd, v2, tau)
        v3 = ref_qd + 0.5 * h * a2
        a3 = braked.acceleration(ref_q + 0.5 * h * v2, v3, tau)
        v4 = ref_qd + h * a3
        a4 = braked.acceleration(ref_q + h * v3, v4, tau)
        ref_q = ref_q + (h / 6) * (ref_qd + 2.0 * (v2 + v3) + v4)
        ref_qd = ref_qd + (h / 6) * (a1 + 2.0 * (a2 + a3) + a4)
    np.testing.assert_allclose(v_braked, ref_qd, rtol=1e-15, atol=1e-15)
    # and the brake changed the run (~3 * 0.2 * 5e-3 = 3e-3 rad/s on the joints' speeds)
    assert np.abs(v_plain - v_braked).max() > 1e-3

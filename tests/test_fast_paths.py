"""The hot-path specialisations checked against the general code they replace.

The row-slice selection of the workspace, the blocked torque statistics of the simulation loop
and the plant's plain-float and compiled RK4 must equal the general NumPy formulas to rounding
(the compiled controller step: ``test_kernels.py``).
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
        if not compiled:  # the plain-float / NumPy forms (what PVFC_NO_JIT=1 runs)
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

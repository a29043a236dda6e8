"""Issue 29: the joint velocity limit's scaling against its closed form, along many directions.

The oracle is the class docstring's formula evaluated here with numpy alone:
x_i = omega_i / omega_max,i, r = ||x||_16 (``np.linalg.norm(x, 16)``), s = sigma(r) / r with
sigma(r) = r for r <= 0.8 and 0.8 + 0.15 tanh((r - 0.8) / 0.15) above (c = 0.95). The scaling
must equal it everywhere, in particular just below max |x_i| = 0.8 where several joints at
nearly the same ratio put r above 0.8 (the fast path's threshold 0.8 / k^(1/16) is what keeps
s continuous there), and be C^1 across that line by finite differences.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pvfc.limits.velocity_limit import VelocityLimit

LIMITS = np.array([2.0, 1.5, 3.0, 0.8, 2.5, 1.2, np.inf])  # rad/s; the last joint unlimited


def s_closed_form(omega: np.ndarray) -> float:
    """s(omega) from the docstring's formula (module docstring above)."""
    fin = np.isfinite(LIMITS)
    x = omega[fin] / LIMITS[fin]
    r = float(np.linalg.norm(x, 16))
    if r <= 0.8:
        return 1.0
    return (0.8 + 0.15 * math.tanh((r - 0.8) / 0.15)) / r


def directions() -> list[np.ndarray]:
    """Unit ratio directions: one joint, two, all six equal, all with signs, and random ones."""
    rng = np.random.default_rng(29)
    out = [np.eye(7)[0], np.array([1, 1, 0, 0, 0, 0, 0.0]), np.array([1, -1, 1, -1, 1, 1, 5.0]),
           np.array([1, 0.999, -0.998, 0.997, 0, 0, 0.0])]
    for _ in range(6):
        d = rng.uniform(0.7, 1.0, 7) * rng.choice([-1.0, 1.0], 7)
        d[rng.integers(0, 6)] = 1.0
        out.append(d)
    return [d / np.max(np.abs(d[:6])) for d in out]  # max |x_i| = 1 over the limited joints


@pytest.mark.parametrize("k", range(10))
def test_scaling_equals_its_closed_form_across_the_onset(k):
    """Along t -> omega = t d omega_max (max |x_i| = t), t from 0.6 to 1.0: s equals the
    closed form to 1e-12 (one formula evaluated two ways: rounding only)."""
    d = directions()[k]
    vl = VelocityLimit(LIMITS)
    lim = np.where(np.isfinite(LIMITS), LIMITS, 1.0)
    for t in np.concatenate([np.linspace(0.6, 1.0, 81), [0.8 - 1e-9, 0.8, 0.8 + 1e-9]]):
        w = t * d * lim
        assert vl.scale(w).s == pytest.approx(s_closed_form(w), rel=1e-12, abs=0.0), t


@pytest.mark.parametrize("k", range(10))
def test_scaling_is_c1_across_max_ratio_0_8_by_finite_differences(k):
    """At max |x_i| = 0.8 +- 1e-6 (both sides of the fast path's old threshold): s is
    continuous (the jump over 2e-6 is O(h), below 1e-5) and its returned gradient matches the
    central difference along the direction and along a random one (h = 1e-6: truncation
    ~h^2 s''' ~ 1e-11, rounding ~1e-16 / h = 1e-10; tolerance 1e-7)."""
    d = directions()[k]
    vl = VelocityLimit(LIMITS)
    lim = np.where(np.isfinite(LIMITS), LIMITS, 1.0)
    rng = np.random.default_rng(k)
    h = 1e-6
    lo, hi = vl.scale(0.8 * (1 - 1e-6) * d * lim).s, vl.scale(0.8 * (1 + 1e-6) * d * lim).s
    assert abs(hi - lo) < 1e-5
    for t in (0.8 - 1e-6, 0.8 + 1e-6):
        w = t * d * lim
        sc = vl.scale(w)
        grad = np.zeros(7) if sc.grad is None else sc.grad
        for u in (d * lim, rng.standard_normal(7)):
            u = u / np.linalg.norm(u)
            fd = (vl.scale(w + h * u).s - vl.scale(w - h * u).s) / (2 * h)
            ref = (s_closed_form(w + h * u) - s_closed_form(w - h * u)) / (2 * h)
            assert grad @ u == pytest.approx(fd, abs=1e-7)
            assert fd == pytest.approx(ref, abs=1e-7)

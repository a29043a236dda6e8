"""Issue 26, item 5: the wall-clock loop's warm-up, the watchdog's start-up grace, and a
``realtime`` block whose counts add up. Every run here is on a :class:`FakeClock` (no wall-clock
pacing): each test takes well under a second."""

from __future__ import annotations

import numpy as np
import pytest

from pvfc.config import load_scenario
from pvfc.runner import build, simulate_setup
from pvfc.safety import SafetyLayer, Watchdog
from pvfc.sim.realtime import FakeClock, RealtimeOptions
from pvfc.warmup import WARM_CALLS, warm

QUIET = ["output.plots=false", "output.animation=false", "simulation.mode=sampled"]
T = 1e-3


def _setup(*extra, duration=0.2, safety=True, clock=None):
    setup = build(load_scenario(None, [*QUIET, f"simulation.duration={duration}", *extra]))
    clock = clock or FakeClock()
    setup.realtime = RealtimeOptions(clock=clock)
    if safety:
        setup.safety = SafetyLayer.default(setup.controller, T, setup.scenario.safety)
    return setup, clock


def _adds_up(rt):
    """The block's identities (pvfc.sim.realtime docstring)."""
    assert rt["ticks"] == rt["samples"] + rt["ticks_lost"]
    assert rt["ticks_lost"] == (rt["ticks_lost_overrun"] + rt["ticks_lost_wakeup"]
                                + rt["ticks_lost_stop"])
    assert min(rt["ticks_lost_overrun"], rt["ticks_lost_wakeup"], rt["ticks_lost_stop"]) >= 0
    assert rt["ticks_lost_stop"] <= 1
    assert rt["overruns"] <= rt["ticks_lost_overrun"]
    assert rt["late_wakeups"] <= rt["ticks_lost_wakeup"]


# ----------------------------------------------------------------------------- the warm-up
def test_warm_leaves_the_controller_as_a_fresh_reset_leaves_it():
    """After warm(c, q, T), c's steps are exactly those of a controller only reset at q (same
    code path, so equal bit for bit): the warm-up's steps leave nothing behind."""
    a = build(load_scenario(None, QUIET)).controller
    b = build(load_scenario(None, QUIET)).controller
    q0 = np.array([0.5, 1.2])
    out_a = warm(a, q0, T)
    out_b = b.reset(q0)
    assert np.array_equal(out_a.tau, out_b.tau)
    q = q0.copy()
    for k in range(20):
        q = q + 1e-4 * np.array([1.0, -0.5]) * (k + 1)
        sa, sb = a.step(q, T), b.step(q, T)
        assert np.array_equal(sa.tau, sb.tau) and np.array_equal(sa.xi, sb.xi)


def test_warm_makes_the_first_calls_and_refuses_a_bad_period():
    c = build(load_scenario(None, QUIET)).controller
    calls = []
    real = c.step
    c.step = lambda q, dt, qd=None: calls.append(dt) or real(q, dt, qd)
    warm(c, np.array([0.5, 1.2]), 2e-3)
    assert calls == [2e-3] * WARM_CALLS
    for bad in (0.0, -1e-3, float("nan")):
        with pytest.raises(ValueError, match="dt"):
            warm(c, np.array([0.5, 1.2]), bad)


def test_a_first_call_stall_happens_before_the_clock_starts():
    """A one-time cost of 30 periods on the law's first step (a kernel compiled on first use)
    stopped the paced run by the watchdog before the warm-up (failed before the fix: the run
    was 'stopped by the safety layer: watchdog'); now it is paid before t0."""
    setup, clock = _setup("safety.watchdog_grace=0")  # no grace: only the warm-up helps here
    law = setup.safety
    real = law.step
    first = [True]

    def cold(q, dt, qd=None):
        if first[0]:
            first[0] = False
            clock.advance(30 * T)
        return real(q, dt, qd)

    law.step = cold
    r = simulate_setup(setup)
    rt = r.realtime
    assert not r.safety["finished"], r.message
    assert rt["overruns"] == 0 and rt["samples"] == 200 and rt["ticks"] == 200
    assert rt["warmup"] >= 0.0
    _adds_up(rt)


# --------------------------------------------------------------------- the watchdog's grace
def test_watchdog_grace_counts_but_does_not_stop_early_and_stops_after():
    el = Watchdog(T, late=2.5, stop=20.0, grace=0.1)
    el.reset(np.zeros(2), np.zeros(2))
    from pvfc.safety import Command

    early = el.apply(Command(0.05, 30 * T, np.zeros(2), None))  # 30 periods late, t = 0.05 s
    assert early.action == "run" and el.count == 1
    late = el.apply(Command(0.15, 30 * T, np.zeros(2), None))  # the same gap after the grace
    assert late.action == "stop" and "watchdog" in late.reason


def test_grace_stays_inside_the_soft_start():
    base = build(load_scenario(None, QUIET))
    sec = base.scenario.safety
    dog = next(e for e in SafetyLayer.default(base.controller, T, sec).elements
               if isinstance(e, Watchdog))
    assert dog.grace == pytest.approx(0.1)
    short = build(load_scenario(None, [*QUIET, "safety.soft_start=0.03"])).scenario.safety
    dog = next(e for e in SafetyLayer.default(base.controller, T, short).elements
               if isinstance(e, Watchdog))
    assert dog.grace == pytest.approx(0.03)
    off = build(load_scenario(None, [*QUIET, "safety.soft_start=null"])).scenario.safety
    dog = next(e for e in SafetyLayer.default(base.controller, T, off).elements
               if isinstance(e, Watchdog))
    assert dog.grace == 0.0


def test_an_early_stall_inside_the_grace_does_not_stop_the_paced_run():
    """A 30-period stall at sample 10 (t = 0.01 s): counted as a late sample, the run goes on
    (failed before: the watchdog stopped it at t = 0.04 s)."""
    setup, clock = _setup()
    law = setup.safety
    real = law.step
    k = [0]

    def stall(q, dt, qd=None):
        k[0] += 1
        if k[0] == WARM_CALLS + 10:
            clock.advance(30 * T)
        return real(q, dt, qd)

    law.step = stall
    r = simulate_setup(setup)
    assert not r.safety["finished"], r.message
    assert r.safety["counts"]["Watchdog"] >= 1
    assert r.realtime["overruns"] == 1 and r.realtime["ticks_lost_overrun"] == 30
    _adds_up(r.realtime)


# ------------------------------------------------------------------- the counts add up
class LateClock(FakeClock):
    """A fake clock whose wake-up is late by ``late`` [s] every ``every``-th sleep."""

    def __init__(self, late: float, every: int) -> None:
        super().__init__()
        self.late, self.every, self.k = late, every, 0

    def sleep_until(self, t: float) -> None:
        self.k += 1
        super().sleep_until(t + (self.late if self.k % self.every == 0 else 0.0))


def test_realtime_counts_add_up_with_late_wakeups_and_overruns():
    """Late wake-ups (3.4 periods every 7th tick) and an overrun: before the fix the block's
    ticks exceeded samples + ticks_lost by the ticks slept through (a run reported 946 samples,
    2000 ticks, 58 lost)."""
    clock = LateClock(3.4 * T, 7)
    setup, _ = _setup(clock=clock, safety=False)
    real = setup.controller.step
    k = [0]

    def slow(q, dt, qd=None):
        k[0] += 1
        if k[0] == WARM_CALLS + 40:
            clock.advance(2.5 * T)
        return real(q, dt, qd)

    setup.controller.step = slow
    rt = simulate_setup(setup).realtime
    assert rt["ticks"] == 200
    assert rt["late_wakeups"] > 0 and rt["ticks_lost_wakeup"] >= 2 * rt["late_wakeups"]
    assert rt["overruns"] >= 1 and rt["ticks_lost_overrun"] >= 2
    _adds_up(rt)


def test_realtime_counts_add_up_when_the_run_stops_before_its_sample():
    """The step raises on the 60th sample: that tick advanced the plant and brought no
    sample (ticks_lost_stop = 1)."""
    from pvfc.exceptions import FieldError

    setup, clock = _setup(safety=False)
    real = setup.controller.step
    k = [0]

    def failing(q, dt, qd=None):
        k[0] += 1
        if k[0] == WARM_CALLS + 60:
            raise FieldError("test: undefined here")
        return real(q, dt, qd)

    setup.controller.step = failing
    r = simulate_setup(setup)
    rt = r.realtime
    assert r.diverged and rt["samples"] == 59 and rt["ticks"] == 60
    assert rt["ticks_lost_stop"] == 1
    _adds_up(rt)

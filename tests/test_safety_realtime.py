"""Issue 15: the safety layer's elements (property tests) and the clock-paced loop (fake clock)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pvfc.config import load_scenario
from pvfc.runner import build, run, simulate_setup
from pvfc.safety import (
    Command,
    GlitchFilter,
    SafetyConfigError,
    SafetyLayer,
    SoftStart,
    StopRequest,
    TorqueRateLimit,
    UndefinedField,
    Watchdog,
)
from pvfc.sim.realtime import FakeClock, RealtimeOptions
from pvfc.warmup import WARM_CALLS

QUIET = ["output.plots=false", "output.animation=false", "simulation.mode=sampled"]
vec = st.lists(st.floats(-200, 200, allow_nan=False), min_size=3, max_size=3).map(np.array)
pos_dt = st.floats(1e-5, 1e-2)


# ------------------------------------------------------------------------ torque-rate limit
@settings(max_examples=60, deadline=None, database=None)  # no .hypothesis/ in the tree
@given(last=vec, tau=vec, dt=pos_dt, rate=st.floats(1.0, 5000.0))
# found by the suite: tau - last = -s exactly in floats while tau < last - s (a denormal tau);
# the limiter clipped it to 0.0 (it compared t with last - s, not the change with s)
@example(last=np.array([0.0078125, 0.0, 0.0]), tau=np.array([-2.307209267484537e-176, 0.0, 0.0]),
         dt=0.0078125, rate=1.0)
def test_rate_limit_passes_a_command_within_and_bounds_every_other(last, tau, dt, rate):
    el = TorqueRateLimit(3, rate)
    el.reset(np.zeros(3), last)
    out = el.apply(Command(0.0, dt, np.zeros(3), tau)).tau
    if np.all(np.abs(tau - last) <= rate * dt):
        assert np.array_equal(out, tau)
    assert np.all(np.abs(out - last) <= rate * dt * (1 + 1e-12) + 1e-12)
    # and it moves as far as allowed towards the command (no needless limiting)
    assert np.allclose(out, last + np.clip(tau - last, -rate * dt, rate * dt))


# ------------------------------------------------------------------------------ soft start
@settings(max_examples=60, deadline=None, database=None)  # no .hypothesis/ in the tree
@given(start=vec, tau=vec, t=st.floats(0.0, 1.0), duration=st.floats(0.01, 0.5))
def test_soft_start_stays_between_hold_and_command_and_passes_after_the_ramp(start, tau, t,
                                                                             duration):
    el = SoftStart(duration)
    el.reset(np.zeros(3), start)
    out = el.apply(Command(t, 1e-3, np.zeros(3), tau)).tau
    lo, hi = np.minimum(start, tau), np.maximum(start, tau)
    assert np.all(out >= lo - 1e-9) and np.all(out <= hi + 1e-9)
    if t >= duration:
        assert np.array_equal(out, tau)
    if t == 0.0:
        assert np.array_equal(out, start)


# ------------------------------------------------------------------------------- watchdog
@settings(max_examples=40, deadline=None, database=None)  # no .hypothesis/ in the tree
@given(dt_ratio=st.floats(0.0, 50.0))
def test_watchdog_passes_on_time_samples_and_stops_past_its_limit(dt_ratio):
    T = 1e-3
    el = Watchdog(T, late=2.5, stop=20.0)
    el.reset(np.zeros(2), np.zeros(2))
    cmd = Command(0.0, dt_ratio * T, np.zeros(2), None)
    out = el.apply(cmd)
    if dt_ratio <= 20.0:
        assert out == cmd  # used unchanged (a late one is counted)
        assert el.count == (1 if dt_ratio > 2.5 else 0)
    else:
        assert out.action == "stop" and "watchdog" in out.reason
    assert el.poll(dt_ratio * T) == ("stop" if dt_ratio > 20 else
                                      "hold" if dt_ratio > 2.5 else "run")


# ---------------------------------------------------------------------------------- glitch
@settings(max_examples=60, deadline=None, database=None)  # no .hypothesis/ in the tree
@given(step=st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2).map(np.array), dt=pos_dt)
def test_glitch_filter_passes_physical_motion_and_never_lets_a_jump_through(step, dt):
    vmax = np.array([6.0, 6.0])
    el = GlitchFilter(vmax, margin=1e-3)
    q0 = np.array([0.2, -0.4])
    el.reset(q0, np.zeros(2))
    q = q0 + step
    out = el.apply(Command(0.0, dt, q, None))
    physical = np.all(np.abs(step) <= vmax * dt + 1e-3)
    assert (out.action == "run") == physical
    if physical:
        assert out == Command(0.0, dt, q, None)
    else:
        assert out.action == "hold" and "glitch" in out.reason


def test_glitch_filter_stops_after_too_many_in_a_row():
    el = GlitchFilter(np.array([1.0]), max_consecutive=2)
    el.reset(np.zeros(1), np.zeros(1))
    acts = [el.apply(Command(0.0, 1e-3, np.array([5.0]), None)).action for _ in range(3)]
    assert acts == ["hold", "hold", "stop"]


@settings(max_examples=40, deadline=None, database=None)  # no .hypothesis/ in the tree
@given(q=vec, tau=vec, dt=pos_dt, asked=st.booleans())
def test_stop_request_passes_everything_until_asked_and_then_always_stops(q, tau, dt, asked):
    el = StopRequest()
    el.reset(q, tau)
    cmd = Command(0.1, dt, q, tau)
    if asked:
        el.request("operator")
    out = el.apply(cmd)
    assert (out == cmd) if not asked else (out.action == "stop" and out.reason == "operator")
    el.reset(q, tau)  # a new run starts clear
    assert el.apply(cmd) == cmd


@settings(max_examples=40, deadline=None, database=None)  # no .hypothesis/ in the tree
@given(q=vec, t0=st.floats(0.0, 5.0), since=st.floats(0.0, 0.2))
def test_undefined_field_sends_exactly_gravity_within_grace_then_stops(q, t0, since):
    def gravity(x):
        return 2.0 * x + 1.0

    el = UndefinedField(gravity, "gravity", grace=0.05)
    el.reset(q, q)
    first = el.apply(Command(t0, 1e-3, q, None, reason="undefined"))
    assert np.array_equal(first.tau, gravity(q)) and first.action == "run"
    later = el.apply(Command(t0 + since, 1e-3, q, None, reason="undefined"))
    if since <= 0.05:
        assert np.array_equal(later.tau, gravity(q)) and later.action == "run"
    else:
        assert later.action == "stop" and "field undefined" in later.reason
    el.defined()  # the field came back: a new grace period
    again = el.apply(Command(t0 + 1.0, 1e-3, q, None))
    assert again.action == "run"
    stop_now = UndefinedField(gravity, "stop")
    stop_now.reset(q, q)
    assert stop_now.apply(Command(t0, 1e-3, q, None)).action == "stop"


def test_element_parameters_are_checked():
    with pytest.raises(SafetyConfigError):
        TorqueRateLimit(2, 0.0)
    with pytest.raises(SafetyConfigError):
        SoftStart(0.0)
    with pytest.raises(SafetyConfigError):
        Watchdog(1e-3, late=5, stop=2)
    with pytest.raises(SafetyConfigError):
        UndefinedField(lambda q: q, action="explode")


# ------------------------------------------------------------------------- the whole layer
def _layer_setup(*extra):
    return build(load_scenario(None, [*QUIET, "safety.enabled=true", *extra]))


def test_layer_starts_at_gravity_and_limits_the_torque_rate_in_a_run():
    setup = _layer_setup("simulation.duration=2.0")
    r = simulate_setup(setup)
    g0 = setup.robot.gravity(setup.q0)
    assert np.allclose(r.tau[0], g0)  # the first torque holds the arm
    d = np.abs(np.diff(r.tau, axis=0)) / 1e-3
    assert np.max(d) <= 5000.0 * (1 + 1e-9)
    assert not r.diverged and r.safety["counts"]["SoftStart"] > 0
    # after the ramp the law's torque is let through: the arm converges as without the layer
    plain = run(load_scenario(None, [*QUIET, "simulation.duration=2.0"])).result.metrics
    assert r.metrics.contour_error_rms < 1.5 * plain.contour_error_rms


def test_stop_request_finishes_the_run_cleanly():
    setup = _layer_setup("simulation.duration=0.3")
    step = setup.safety.step
    calls = []

    def requesting(q, dt, qd=None):
        calls.append(1)
        if len(calls) == 100:
            setup.safety.request_stop("operator pressed stop")
        return step(q, dt, qd)

    setup.safety.step = requesting
    r = simulate_setup(setup)
    assert setup.safety.finished and not r.diverged
    assert "operator pressed stop" in r.message
    assert r.t[-1] == pytest.approx(0.1)  # the sample at which it was asked


def test_encoder_glitch_is_held_not_given_to_the_law():
    setup = _layer_setup("simulation.duration=0.2")
    read = setup.sensor.read
    k = [0]

    def glitchy(q):
        k[0] += 1
        z = read(q)
        return z + np.array([0.5, 0.0]) if k[0] == 50 else z

    setup.sensor.read = glitchy
    law_q = []
    step = setup.controller.step
    setup.controller.step = lambda q, dt, qd=None: (law_q.append(q.copy()), step(q, dt, qd))[1]
    r = simulate_setup(setup)
    assert r.safety["counts"]["GlitchFilter"] == 1 and not r.diverged
    assert len(law_q) == 199  # the glitched sample never reached the law
    assert np.max(np.abs(np.diff(np.array(law_q), axis=0))) < 0.05


def test_undefined_field_sends_gravity_then_stops():
    setup = _layer_setup("simulation.duration=0.4")
    from pvfc.exceptions import FieldDomainError

    step = setup.controller.step
    k = [0]

    def failing(q, dt, qd=None):
        k[0] += 1
        if k[0] >= 250:
            raise FieldDomainError("field undefined at its centre")
        return step(q, dt, qd)

    setup.controller.step = failing
    r = simulate_setup(setup)
    assert setup.safety.finished and "field undefined" in r.message
    g = np.array([setup.robot.gravity(q) for q in r.q_meas[250:]])
    assert np.allclose(r.tau[252:-1], g[2:-1], rtol=0, atol=1e-12)  # after the rate-limited switch
    assert r.t[-1] - r.t[249] == pytest.approx(0.051, abs=2e-3)  # 0.05 s grace, then stop


def test_layer_default_has_every_element_on():
    setup = build(load_scenario(None, QUIET))
    layer = SafetyLayer.default(setup.controller, 1e-3)
    kinds = {type(e) for e in layer.elements}
    assert kinds == {StopRequest, Watchdog, GlitchFilter, UndefinedField, SoftStart,
                     TorqueRateLimit}
    assert setup.safety is None  # auto: off offline (the paper's figures are the law's)


# ------------------------------------------------------------------------ real-time loop
def _rt_setup(policy="hold", *extra):
    setup = build(load_scenario(None, [*QUIET, "simulation.duration=0.2", *extra]))
    clock = FakeClock()
    setup.realtime = RealtimeOptions(policy=policy, clock=clock)
    return setup, clock


def test_fake_clock_run_on_time_equals_the_offline_run():
    setup, _ = _rt_setup()
    r = simulate_setup(setup)
    ref = run(load_scenario(None, [*QUIET, "simulation.duration=0.2"])).result
    assert r.realtime["overruns"] == 0 and r.realtime["samples"] == 200
    # the paced general loop against the offline fused period: equal by construction (the
    # same kernels in the same order, tests/test_fused_loop.py)
    assert np.array_equal(r.q, ref.q) and np.array_equal(r.tau, ref.tau)


@pytest.mark.parametrize("policy", ["hold", "skip"])
def test_injected_slow_step_triggers_the_policy_and_is_counted(policy):
    T = 1e-3
    setup, clock = _rt_setup(policy)
    step = setup.controller.step
    k = [0]
    seen_dt = []

    def slow(q, dt, qd=None):
        k[0] += 1
        if k[0] > WARM_CALLS:  # the warm-up's calls (pvfc.warmup) come first
            seen_dt.append(dt)
        out = step(q, dt, qd)
        if k[0] == WARM_CALLS + 50:
            clock.advance(2.5 * T)  # this step takes 2.5 periods
        return out

    setup.controller.step = slow
    r = simulate_setup(setup)
    rt = r.realtime
    assert rt["overruns"] == 1 and rt["ticks_lost"] == 2
    assert rt["samples"] == 200 - 2 and rt["ticks"] == 200
    assert seen_dt[50] == pytest.approx(3 * T)  # the next sample is 3 ticks later
    assert rt["compute"]["max"] == pytest.approx(2.5 * T)
    # the late sample is logged at the tick its torque would apply from, with that torque
    # under 'hold' and with the previous one under 'skip'
    i = int(np.searchsorted(r.t, 0.052 - 1e-9))
    assert r.t[i] == pytest.approx(0.052) and r.t[i - 1] == pytest.approx(0.049)
    same = np.array_equal(r.tau[i], r.tau[i - 1])
    assert same == (policy == "skip")
    assert not r.diverged


def test_policies_differ_only_in_the_late_torque():
    """Same injected overrun: 'hold' applies the late torque, 'skip' keeps the old one, so the
    runs agree up to the late step and differ after it."""
    T = 1e-3
    res = {}
    for policy in ("hold", "skip"):
        setup, clock = _rt_setup(policy)
        step = setup.controller.step
        k = [0]

        def slow(q, dt, qd=None, _k=k, _step=step, _clock=clock):
            _k[0] += 1
            out = _step(q, dt, qd)
            if _k[0] == WARM_CALLS + 50:
                _clock.advance(1.5 * T)
            return out

        setup.controller.step = slow
        res[policy] = simulate_setup(setup)
    a, b = res["hold"], res["skip"]
    j = int(np.searchsorted(a.t, 0.050 - 1e-9))
    assert np.array_equal(a.q[: j + 1], b.q[: j + 1])
    assert not np.array_equal(a.q[-1], b.q[-1])
    assert a.realtime["overruns"] == b.realtime["overruns"] == 1


def test_ctrl_c_in_a_realtime_run_writes_outputs_and_exits_130(tmp_path, monkeypatch):
    from pvfc import cli
    from pvfc.controller import VelocityFieldController

    real = VelocityFieldController.step
    k = [0]

    def interrupting(self, q, dt, qd=None):
        k[0] += 1
        if k[0] == 30:
            raise KeyboardInterrupt
        return real(self, q, dt, qd)

    monkeypatch.setattr(VelocityFieldController, "step", interrupting)
    import pvfc.sim.realtime as rtmod

    monkeypatch.setattr(rtmod, "WallClock", FakeClock)
    code = cli.main(["run", "--realtime", "--quiet", "--out", str(tmp_path / "o"), "--set",
                     "simulation.mode=sampled", "--set", "simulation.duration=0.2", "--set",
                     "output.plots=false", "--set", "output.animation=false"])
    assert code == 130
    import json

    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["realtime"]["interrupted"] and "interrupted" in s["message"]
    assert s["safety"]["counts"]["SoftStart"] > 0  # auto: the layer is on in real time


def test_ctrl_c_in_an_offline_sampled_run_writes_what_it_computed_and_exits_130(
        tmp_path, monkeypatch, capsys):
    from pvfc import cli
    from pvfc.controller import VelocityFieldController

    real = VelocityFieldController.step
    k = [0]

    def interrupting(self, q, dt, qd=None):
        k[0] += 1
        if k[0] == 40:
            raise KeyboardInterrupt
        return real(self, q, dt, qd)

    monkeypatch.setattr(VelocityFieldController, "step", interrupting)
    code = cli.main(["run", "--quiet", "--out", str(tmp_path / "o"), "--set",
                     "simulation.mode=sampled", "--set", "simulation.duration=0.2", "--set",
                     "output.plots=false", "--set", "output.animation=false"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 130 and len(err) == 1 and "interrupted" in err[0]
    import json

    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["interrupted"] is True and s["diverged"] is False
    assert "interrupted (Ctrl-C) at t = 0.04 s" in s["message"]
    # the samples up to the interrupt are kept: t = 0 .. 0.039 s at T = 1 ms
    rows = (tmp_path / "o" / "trajectory.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == 40


def test_a_run_the_safety_layer_stopped_exits_1_with_outputs(tmp_path, monkeypatch, capsys):
    from pvfc import cli

    real = StopRequest.apply

    def stop_late(self, cmd):
        if cmd.t >= 0.05:
            self.request("test stop")
        return real(self, cmd)

    monkeypatch.setattr(StopRequest, "apply", stop_late)
    code = cli.main(["run", "--quiet", "--out", str(tmp_path / "o"), "--set",
                     "simulation.mode=sampled", "--set", "safety.enabled=true", "--set",
                     "output.plots=false", "--set", "output.animation=false"])
    assert code == 1
    assert "run stopped" in capsys.readouterr().err
    assert (tmp_path / "o" / "summary.json").exists()

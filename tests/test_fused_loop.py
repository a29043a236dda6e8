"""The fused sampled period (pvfc.kernels.period) computes exactly what the general loop does.

Both paths call the same kernels and the same Pinocchio functions in the same order on IEEE
doubles, so every logged series, metric and message must be *equal* (not close). The general
loop is forced by making ``pvfc.kernels.fused_loop`` decline.

Equal by construction on any CPU (issue 24's audit): both paths run in one process on one
machine, the kernels are compiled without fast-math (so LLVM neither reorders sums nor
contracts a * b + c into an FMA), and neither path hands these numbers to NumPy's BLAS, whose
kernels differ by CPU; ``.ci/run`` runs this file under ``OPENBLAS_CORETYPE=Prescott`` too.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from pvfc import kernels

pytestmark = pytest.mark.skipif(not kernels.jit_enabled(), reason="PVFC_NO_JIT: no fused path")

SERIES = ("t", "q", "qd", "q_meas", "y", "ydot", "v", "omega_d", "xi", "tau", "distance",
          "p_world")
SAMPLED = ["simulation.mode=sampled", "simulation.control_period=0.001"]


def _panda() -> list[str]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from bench_simulate import panda_overrides

    return panda_overrides()


def _setup(overrides):
    from pvfc.config import load_scenario
    from pvfc.runner import build

    return build(load_scenario(None, [*SAMPLED, *overrides]))


def _run(overrides, monkeypatch, fused: bool, progress=None):
    """Simulate the scenario; with ``fused`` False the general loop (and check which ran)."""
    from pvfc.sim import simulate

    made = []
    real = kernels.fused_loop

    def spy(*args):
        loop = real(*args) if fused else None
        made.append(loop)
        return loop

    monkeypatch.setattr(kernels, "fused_loop", spy)
    s = _setup(overrides)
    res = simulate(s.controller, s.plant, s.q0, s.qdot0, s.sim, sensor=s.sensor,
                   progress=progress)
    monkeypatch.setattr(kernels, "fused_loop", real)
    assert len(made) == 1 and (made[0] is not None) == fused
    return res


def _assert_same(a, b):
    for name in SERIES:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=True), f"{name}: max |diff| {np.nanmax(abs(x - y))}"
    ma, mb = dataclasses.asdict(a.metrics), dataclasses.asdict(b.metrics)
    for key in ("wall_time", "real_time_factor"):
        ma.pop(key), mb.pop(key)
    assert ma == mb
    assert (a.message, a.diverged, a.interrupted) == (b.message, b.diverged, b.interrupted)


@pytest.mark.parametrize("case", [
    # the paper example on a 4096-count encoder; the velocity limit (robot's, on by default)
    ["simulation.duration=0.3", "sensor.encoder_counts=4096"],
    # two plant steps per period, the ideal sensor
    ["simulation.duration=0.2", "simulation.substeps=2"],
    # a tight joint-speed limit: the velocity scaling acts (and its omega_d'* term)
    ["simulation.duration=0.2", "controller.velocity_limit=[0.8, 0.8]"],
    # the joint speed check stops the run (a finite speed above the limit: last row logged)
    ["simulation.duration=0.5", "simulation.max_joint_speed=1.5"],
    # a 7-joint arm with a 3-D field
    "panda",
])
def test_fused_period_equals_the_general_loop(case, monkeypatch):
    overrides = [*SAMPLED, "simulation.duration=0.2", *_panda()] if case == "panda" else case
    fused = _run(overrides, monkeypatch, True)
    general = _run(overrides, monkeypatch, False)
    _assert_same(fused, general)
    if "controller.velocity_limit=[0.8, 0.8]" in case:
        assert fused.metrics.velocity_scaled_fraction > 0.1  # the scaling really acted
    if "simulation.max_joint_speed=1.5" in case:
        assert fused.diverged and "joint speed" in fused.message


def test_fused_period_stops_on_ctrl_c_like_the_general_loop(monkeypatch):
    def progress(fraction):
        if fraction >= 0.5:
            raise KeyboardInterrupt

    overrides = ["simulation.duration=0.2"]
    fused = _run(overrides, monkeypatch, True, progress)
    general = _run(overrides, monkeypatch, False, progress)
    assert fused.interrupted and "interrupted" in fused.message
    _assert_same(fused, general)


def test_fused_period_hands_the_state_back():
    """After a fused run the plant's state and clock are the run's last sample's."""
    from pvfc.sim import simulate

    s = _setup(["simulation.duration=0.05"])
    res = simulate(s.controller, s.plant, s.q0, s.qdot0, s.sim, sensor=s.sensor)
    q, qd = s.plant.state
    assert np.array_equal(q, res.q[-1]) and np.array_equal(qd, res.qd[-1])
    assert s.plant.time == pytest.approx(0.05, rel=1e-12)


@pytest.mark.parametrize("override", [
    "sensor.noise_std=1e-5",          # the noise comes from NumPy's generator
    "sensor.delay=1",                 # a delay line
    "output.log_every=2",             # decimated log (the error trace)
    "plant.disturbance.type=constant",
    "controller.torque_path=explicit",
])
def test_the_fused_period_declines_what_it_does_not_stand_for(override):
    s = _setup(["simulation.duration=0.05", override])
    s.controller.reset(s.q0)
    assert kernels.fused_loop(s.controller, s.plant, s.sensor, s.sim.log_every) is None


def test_the_fused_period_declines_overrides():
    from pvfc.controller import VelocityFieldController
    from pvfc.sim import Plant

    s = _setup(["simulation.duration=0.05"])
    s.controller.reset(s.q0)
    assert kernels.fused_loop(s.controller, s.plant, s.sensor, 1) is not None

    class Spied(VelocityFieldController):
        def step(self, q, dt, qdot=None):
            return super().step(q, dt, qdot)

    s.controller.__class__ = Spied
    assert kernels.fused_loop(s.controller, s.plant, s.sensor, 1) is None
    s.controller.__class__ = VelocityFieldController

    class Braked(Plant):
        def integrate(self, q, qd, tau, h, steps):
            return super().integrate(q, qd, 0.9 * tau, h, steps)

    s.plant.__class__ = Braked
    assert kernels.fused_loop(s.controller, s.plant, s.sensor, 1) is None
    s.plant.__class__ = Plant
    s.sensor.read = lambda q: q  # an instance attribute stands in for the method
    assert kernels.fused_loop(s.controller, s.plant, s.sensor, 1) is None


def test_fused_period_stops_on_a_kernel_status_like_the_general_loop(monkeypatch):
    """A status from resolve mid-run (here injected at the 80th call): both paths re-run the
    reference, stop with the same message and keep the same samples."""
    from pvfc.kernels.step import CompiledStep

    real = CompiledStep._entries

    def entries(self):
        resolve, accelerate, torque = real(self)
        calls = [0]

        def failing(*args):
            calls[0] += 1
            return 3 if calls[0] == 80 else resolve(*args)  # 3: "q not finite"

        return failing, accelerate, torque

    monkeypatch.setattr(CompiledStep, "_entries", entries)
    overrides = ["simulation.duration=0.2"]
    fused = _run(overrides, monkeypatch, True)
    general = _run(overrides, monkeypatch, False)
    assert fused.message.startswith("stopped at t = 0.08 s") and fused.t.size == 80
    _assert_same(fused, general)

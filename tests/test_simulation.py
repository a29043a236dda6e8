"""Closing the loop (issue: simulation): plant accuracy, the paper's example reproduced, the
estimator comparison under encoder quantization, divergence handling, sensor."""

from __future__ import annotations

import numpy as np
import pytest

from pvfc.config import load_scenario
from pvfc.exceptions import ConfigError
from pvfc.runner import run
from pvfc.sim import Encoder

QUIET = ["output.plots=false", "output.animation=false"]


def result_of(*overrides):
    return run(load_scenario(None, [*QUIET, *overrides]), None).result


def test_plant_integration_is_converged():
    """Same controller and period; the plant's RK4 step 10x finer changes q by < 1e-6 rad."""
    base = ["simulation.mode=sampled", "simulation.duration=2.0"]
    a = result_of(*base)
    b = result_of(*base, "simulation.substeps=10")
    assert not a.diverged and a.t[-1] == pytest.approx(2.0)
    assert np.max(np.abs(a.q - b.q)) < 1e-6


def test_continuous_and_sampled_modes_agree_as_T_shrinks():
    """Sampled mode approaches the continuous one at first order in T (ZOH of the torque and
    the filter's discretization): halving T halves the gap, and at T = 0.1 ms the paths differ
    by < 0.01 rad after 1 s (most of it a small phase shift along the circle)."""
    cont = result_of("simulation.mode=continuous", "simulation.duration=1.0",
                     "simulation.control_period=0.0001")
    gaps = []
    for T in (2e-4, 1e-4):
        s = result_of("simulation.mode=sampled", "simulation.duration=1.0",
                      f"simulation.control_period={T}")
        idx = np.searchsorted(s.t, cont.t - 1e-12)
        gaps.append(np.max(np.abs(s.q[idx] - cont.q)))
    assert gaps[1] < 1e-2
    assert 1.6 < gaps[0] / gaps[1] < 2.5


def test_paper_example_converges_in_continuous_mode():
    r = result_of()  # fields/paper_circle.yaml: continuous, K_v = 5, A = 1000, 3 s
    m = r.metrics
    assert not r.diverged
    assert m.field_error_rms < m.field_error_initial / 100
    assert m.contour_error_rms < 0.5e-3
    assert m.convergence_time is not None and m.convergence_time < 1.0


def test_estimator_comparison_with_quantized_encoder():
    """T = 0.25 ms, 4096 counts/rev: the position filter stays within 2x of an ideal
    tachometer's contour error; the backward difference is at least 10x worse than the filter."""
    base = ["simulation.mode=sampled", "simulation.control_period=0.00025",
            "sensor.encoder_counts=4096", "simulation.duration=3.0", "output.log_every=4"]
    err = {est: result_of(*base, f"estimator.type={est}").metrics.contour_error_rms
           for est in ("filter", "velocity", "difference")}
    assert err["filter"] <= 2.0 * err["velocity"]
    assert err["difference"] >= 10.0 * err["filter"]


def test_unstable_gains_are_reported_as_diverged_with_data_kept():
    r = result_of("simulation.mode=sampled", "controller.Kv=100", "simulation.control_period=0.005")
    assert r.diverged and "diverged at t =" in r.message
    assert r.metrics.diverged and r.metrics.convergence_time is None
    # the samples up to the blow-up are all there, finite, and end where the monitor fired
    assert r.t.size > 10
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.tau))
    assert np.max(np.abs(r.qd[-1])) > 200.0
    assert np.all(np.diff(r.t) > 0)


def test_continuous_mode_divergence_is_reported():
    r = result_of("simulation.mode=continuous", "controller.Kv=100000", "simulation.duration=0.5")
    assert r.diverged and "max_joint_speed" in r.message


def test_log_decimation_keeps_metrics_consistent():
    a = result_of("simulation.mode=sampled", "simulation.duration=1.0")
    b = result_of("simulation.mode=sampled", "simulation.duration=1.0", "output.log_every=10")
    assert b.t.size == (a.t.size - 1) // 10 + 1
    np.testing.assert_allclose(b.q, a.q[::10])
    # torque figures are accumulated over every control sample, not the logged ones
    assert b.metrics.torque_peak == a.metrics.torque_peak
    assert b.metrics.torque_chatter == a.metrics.torque_chatter


def test_encoder_quantizes_adds_seeded_noise_and_delays():
    e = Encoder(2, counts=4096)
    res = 2 * np.pi / 4096
    q = np.array([0.1234567, -2.5])
    z = e.read(q)
    np.testing.assert_allclose(z / res, np.round(z / res), atol=1e-9)
    assert np.all(np.abs(z - q) <= res / 2 + 1e-15)
    noisy = Encoder(2, noise_std=1e-3, seed=3)
    a = [noisy.read(q) for _ in range(3)]
    noisy.reset()
    b = [noisy.read(q) for _ in range(3)]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[0], a[1])
    d = Encoder(2, delay=1)
    assert np.allclose(d.read(q), q) and np.allclose(d.read(q + 1), q)


def test_sensor_settings_rejected_in_continuous_mode():
    from pvfc.exceptions import ConfigError

    with pytest.raises(ConfigError, match="sampled"):
        result_of("simulation.mode=continuous", "sensor.encoder_counts=4096")


def test_payload_plant_is_a_model_mismatch_the_loop_tolerates():
    from conftest import robot

    r = robot("paper_2link")
    p = r.with_payload(0.5, [0.0, 0.0, 0.0])  # 0.5 kg at the tip
    q = np.array([0.3, 0.7])
    # the payload's gravity torque is m g (dz_tip/dq): J's second row is d(z)/dq
    np.testing.assert_allclose(p.gravity(q) - r.gravity(q), 0.5 * 9.81 * r.jacobian(q)[1],
                               rtol=1e-12)
    np.testing.assert_allclose(r.gravity(q), robot("paper_2link").gravity(q))  # original intact
    err = {}
    for kv in (5, 50):
        res = result_of("simulation.mode=sampled", "simulation.duration=2.0",
                        "plant.payload_mass=0.5", "plant.friction_coulomb=[0.05, 0.02]",
                        f"controller.Kv={kv}")
        assert not res.diverged
        err[kv] = res.metrics.contour_error_rms
    # (19) has no integral action: the unmodelled 1.5 N m of payload gravity is met by
    # K_v tanh(xi) alone, so K_v = 5 leaves a centimetre-level error and K_v = 50 a sub-mm one
    assert err[50] < 1e-3 < err[5] < 3e-2


def test_auto_substeps_follow_the_stiffest_friction_rate():
    from pvfc.runner import auto_substeps, build

    paper = build(load_scenario(None, ["simulation.mode=sampled"]))
    assert paper.sim.substeps == 1  # F_v / M ~ 14 1/s: h lambda = 0.014
    xarm = build(load_scenario("fields/xarm7_circle3d.yaml"))
    # joint 7: F_v / M77 = 2 / 1.4e-4 ~ 1.4e4 1/s -> h <= 1.5 / 1.4e4 s: ~10 substeps of 1 ms
    assert 8 <= xarm.sim.substeps <= 14
    assert auto_substeps(xarm.plant, xarm.q0, 1e-3) == xarm.sim.substeps
    # issue 28: Coulomb friction of 1 N m on every joint; on joint 7 (1.4e-4 kg m^2) its
    # tanh(q'/0.01) would need ~500 substeps: the plant widens v_eps there instead, to
    # F_c h / (1.5 M77) ~ 0.48 rad/s, and keeps 0.01 where the step allows it
    # (the gains given: the automatic ones cannot stand above 1 N m on that wrist at 1 kHz,
    # a refusal of tests/test_friction_gains.py's kind)
    kv = xarm.chosen["Kv"]["value"]
    xf = build(load_scenario("fields/xarm7_circle3d.yaml",
                             ["robot.friction_coulomb=1", f"controller.Kv={kv}"]))
    assert xf.sim.substeps == xarm.sim.substeps
    v = np.asarray(xf.plant.v_eps)
    assert 0.3 < v[6] < 0.7 and np.all(v[:4] == 0.01)


@pytest.mark.parametrize("duration, period, nearest", [
    (0.5, 0.3, "0.3 s or 0.6 s"), (0.25, 0.1, "0.2 s or 0.3 s"), (1.0005, 0.001, "1 s or 1.001 s"),
])
def test_duration_off_a_whole_number_of_periods_is_refused(duration, period, nearest, capsys):
    from pvfc import cli

    code = cli.main(["validate", "fields/attractor.yaml", "--set",
                     f"simulation.duration={duration}", "--set",
                     f"simulation.control_period={period}"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "simulation.duration" in err and f"nearest valid durations: {nearest}" in err


def test_durations_within_rounding_of_whole_periods_are_accepted():
    from pvfc.sim.loop import PERIODS_RTOL, check_whole_periods

    assert check_whole_periods(0.3, 0.001) == 300  # 0.3 / 0.001 = 299.99999999999994
    assert check_whole_periods(3.0, 1e-3 / 3) == 9000
    assert check_whole_periods(1.0 + 0.5 * PERIODS_RTOL, 0.001) == 1000
    with pytest.raises(ConfigError, match="nearest valid"):
        check_whole_periods(1.0 + 3 * PERIODS_RTOL, 0.001)

"""The driver protocol, the hardware profile and ``pvfc drive`` on the fake driver (issue 27).

The fake driver is pvfc's own plant behind the protocol; it makes the error paths testable that
neither simulator can produce (a robot in a wrong mode or with errors, a fault at cycle k, a
late cycle, a signal). The oracle for what is sent is Pinocchio's own gravity, called here.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from pvfc.config import load_scenario
from pvfc.drive import drive
from pvfc.drivers import DriverError, HardwareProfile, ProfileSettings, RobotLimits
from pvfc.drivers.fake import FakeDriver
from pvfc.drivers.franka import FCI_LIMITS, FrankaDriver, check_address, fci_limits
from tests.conftest import REPO, robot

SCENARIO = REPO / "fields" / "panda_circle3d.yaml"
# compute_stop 10 s: a machine shared by other work stalls a step now and then (108 ms seen);
# the fake's clock waits for the loop, so nothing else notices
QUICK = ["simulation.duration=0.3", "output.plots=false", "output.animation=false",
         "driver.profile.compute_stop=10.0"]
T = 1e-3


def scenario(*extra):
    return load_scenario(SCENARIO, QUICK + list(extra))


def panda_q0():
    return np.array(scenario().robot.q0)


def gravity(r, q):
    """g(q) from Pinocchio directly (the oracle)."""
    return pin.computeGeneralizedGravity(r.model, r.model.createData(), np.asarray(q, float))


def test_closed_loop_sends_tau_minus_g_within_the_profile(tmp_path):
    """A robot that adds its own gravity gets tau - g(q) of pvfc's model; first command zero;
    |d sent| <= 500 N m/s x T on every cycle, the first included; outputs of a simulated run."""
    r = robot("panda")
    d = FakeDriver(r, panda_q0(), adds_gravity=True)
    o = drive(scenario(), d, tmp_path / "out")
    assert o.code in (0, 3), o.message
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["plant"] == "fake" and s["driver"]["mode"] == "closed-loop"
    assert s["driver"]["cycles"] == 300 and not s["driver"]["fault"]
    assert {"p50", "p99", "p99.9", "max"} <= set(s["realtime"]["compute"])
    sent = np.array(d.sent)
    assert np.array_equal(sent[0], np.zeros(7))  # the first command: zero torque
    steps = np.abs(np.diff(np.vstack([np.zeros(7), sent]), axis=0))
    assert steps.max() <= 500.0 * T * (1 + 1e-12)
    # the loop's record: applied tau = sent + g(q) at the measured q (trajectory.csv)
    traj = np.loadtxt(tmp_path / "out" / "trajectory.csv", delimiter=",", skiprows=1)
    names = (tmp_path / "out" / "trajectory.csv").read_text().splitlines()[0].split(",")
    qcols = [i for i, c in enumerate(names) if c.startswith("q[")]
    tcols = [i for i, c in enumerate(names) if c.startswith("tau[")]
    for k in (0, 1, 150, 299):
        q, tau = traj[k, qcols], traj[k, tcols]
        # atol: trajectory.csv keeps 10 significant digits (tau ~ 20 N m -> ~1e-8 N m)
        assert np.allclose(tau - gravity(r, q), sent[k], rtol=0, atol=1e-7)
    # effort within limits; robot stopped and torque control finished
    assert np.all(np.abs(traj[:, tcols]) <= np.asarray(r.effort_limit) + 1e-9)
    assert d.calls.index("start") < d.calls.index("finish") < d.calls.index("stop")
    assert s["driver"]["torque_rate_peak"] <= 500.0 + 1e-6


def test_robot_without_gravity_gets_g_q0_first():
    """A robot that does not add gravity: the first command is g(q0) (pvfc's tau = g(q0))."""
    r = robot("panda")
    q0 = panda_q0()
    d = FakeDriver(r, q0, adds_gravity=False)
    o = drive(scenario(), d, None, write=False)
    assert o.code in (0, 3)
    assert np.allclose(d.sent[0], gravity(r, q0), atol=1e-9)
    assert np.abs(np.diff(np.array(d.sent), axis=0)).max() <= 500.0 * T * (1 + 1e-12)


def test_driver_fault_stops_with_outputs(tmp_path):
    d = FakeDriver(robot("panda"), panda_q0(), fail_at=50)
    o = drive(scenario(), d, tmp_path / "o")
    assert o.code == 1 and "fake fault" in o.message
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["driver"]["fault"] and s["driver"]["cycles"] == 50
    assert "stop" in d.calls and "finish" not in d.calls


def test_late_cycle_stops_and_brakes(tmp_path):
    """The robot's clock jumps by 30 ms (> 20 periods): the profile stops, brakes, finishes."""
    d = FakeDriver(robot("panda"), panda_q0(), late={100: 0.03})
    o = drive(scenario(), d, tmp_path / "o")
    assert o.code == 1 and "clock jumped" in o.message
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["driver"]["brake_cycles"] >= 1 and s["driver"]["profile"]["counts"]["late_cycles"]
    assert "finish" in d.calls


def test_velocity_margin_stops():
    d = FakeDriver(robot("panda"), panda_q0())
    o = drive(scenario("driver.profile.velocity_fraction=0.0001"), d, None, write=False)
    assert o.code == 1 and "rad/s" in o.message and "velocity_fraction" in o.message


@pytest.mark.parametrize("kw, words", [
    ({"mode": "reflex"}, "mode 'reflex'"), ({"mode": "user stopped"}, "user stop"),
    ({"errors": ("joint_reflex",)}, "joint_reflex"), ({"unreachable": True}, "no robot"),
])
def test_refused_before_start_nothing_moves(tmp_path, kw, words):
    d = FakeDriver(robot("panda"), panda_q0(), **kw)
    with pytest.raises(DriverError, match=words):
        drive(scenario(), d, tmp_path / "o")
    assert "start" not in d.calls and not d.sent and not (tmp_path / "o").exists()


def test_field_out_of_reach_is_refused(tmp_path):
    d = FakeDriver(robot("panda"), panda_q0())
    with pytest.raises(Exception) as err:
        drive(scenario("field.center=[2.0, 0.0, 0.5]"), d, tmp_path / "o")
    from pvfc.exceptions import PvfcError

    assert isinstance(err.value, PvfcError)
    assert "start" not in d.calls and not (tmp_path / "o").exists()


def test_move_to_q0_needs_confirmation():
    r = robot("panda")
    start = panda_q0() + np.array([0.1, 0, 0, 0, 0, 0, 0])
    d = FakeDriver(r, start)
    with pytest.raises(DriverError, match="not confirmed"):
        drive(scenario(), d, None, write=False, confirm=lambda q: False)
    assert d.moved_to is None and "start" not in d.calls
    d = FakeDriver(r, start)
    o = drive(scenario(), d, None, write=False, yes=True)
    assert np.allclose(d.moved_to, panda_q0()) and o.summary["driver"]["moved_to_q0"]


def test_dry_run_is_open_loop():
    d = FakeDriver(robot("panda"), panda_q0())
    o = drive(scenario("driver.dry_run_duration=0.05"), d, None, write=False, dry_run=True)
    assert o.code == 0 and "start" not in d.calls and not d.sent
    assert o.summary["driver"]["mode"] == "open-loop" and o.summary["driver"]["cycles"] == 50


def test_dry_run_says_it_would_move_the_arm_to_a_far_q0(tmp_path, capsys, monkeypatch):
    # failed before: a dry run with robot.q0 0.8 rad away exited 0 and said nothing of the
    # move a run would make first (issue 27)
    from pvfc import cli
    from pvfc.drivers.base import quintic_move_time

    r = robot("panda")
    delta = np.array([0.8, 0.0, -0.3, 0.0, 0.0, 0.1, 0.0])
    start = panda_q0() - delta  # robot.q0 is start + delta
    d = FakeDriver(r, start)
    o = drive(scenario("driver.dry_run_duration=0.05", "driver.move_speed=0.2"), d, None,
              write=False, dry_run=True)
    assert o.code == 0 and d.moved_to is None and "start" not in d.calls and not d.sent
    plan = o.summary["driver"]["would_move_to_q0"]
    np.testing.assert_allclose(plan["delta"], delta, atol=1e-12)
    assert plan["largest"] == pytest.approx(0.8) and plan["largest_joint"] == "panda_joint1"
    # the quintic's duration: peak speed 1.875 x the average 0.2 rad/s over 0.8 rad
    assert plan["duration"] == pytest.approx(1.875 * 0.8 / 0.2)
    assert plan["duration"] == pytest.approx(quintic_move_time(start, panda_q0(), 0.2))
    assert "MOVE THE ARM" in o.message and "7.5 s" in o.message
    assert "panda_joint1 +0.800" in o.message and "panda_joint3 -0.300" in o.message
    # at the measured posture: nothing to say, nothing recorded
    d = FakeDriver(r, panda_q0())
    o = drive(scenario("driver.dry_run_duration=0.05"), d, None, write=False, dry_run=True)
    assert o.code == 0 and o.message == "" and o.summary["driver"]["would_move_to_q0"] is None
    # the command prints it as its last line, exit 0, nothing moved
    monkeypatch.setattr("pvfc.drivers.franka.FrankaDriver",
                        lambda ip: FakeDriver(r, start))
    code = cli.main(["drive", str(SCENARIO), "--franka", "127.0.0.1", "--dry-run", "--quiet",
                     "--out", str(tmp_path / "o"), *[f"--set={x}" for x in QUICK],
                     "--set=driver.dry_run_duration=0.05"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 0, err
    assert "would first MOVE THE ARM" in err[-1] and "panda_joint1 +0.800" in err[-1], err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["driver"]["would_move_to_q0"]["largest"] == pytest.approx(0.8)


@pytest.mark.parametrize("dry_run", [False, True])
def test_started_is_said_once_before_torque_control(dry_run):
    """``started`` (the CLI's "torque control starts" line) is called once, after the set-up and
    before the driver's start(): nothing of it comes from inside the loop."""
    d = FakeDriver(robot("panda"), panda_q0())
    said = []
    d_start = d.start
    d.start = lambda: (said.append(("start", len(said))), d_start())[1]
    o = drive(scenario("driver.dry_run_duration=0.05"), d, None, write=False, dry_run=dry_run,
              started=lambda line: said.append((line, len(d.sent))))
    assert o.code in (0, 3)
    lines = [x for x in said if x[0] != "start"]
    assert len(lines) == 1 and lines[0][1] == 0  # once, before any command was sent
    if dry_run:
        assert "nothing moves" in lines[0][0] and "start" not in d.calls
    else:
        assert "torque control starts" in lines[0][0] and said[1][0] == "start"


class _SignalAt(FakeDriver):
    def __init__(self, *a, at: int, sig: int, **k) -> None:
        super().__init__(*a, **k)
        self.at, self.sig = at, sig

    def cycle(self):
        if self.cycles + 1 == self.at:
            os.kill(os.getpid(), self.sig)
        return super().cycle()


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signals_finish_cleanly(tmp_path, sig, code):
    d = _SignalAt(robot("panda"), panda_q0(), at=80, sig=sig)
    o = drive(scenario(), d, tmp_path / "o")
    assert o.code == code
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["interrupted"] and s["driver"]["signal"] in ("SIGTERM", "SIGINT")
    assert "finish" in d.calls and 79 <= s["driver"]["cycles"] <= 82


def test_profile_numbers():
    """Soft start from g(q0), effort saturation counted, the rate clip exact."""
    r = robot("panda")
    q0 = panda_q0()
    lim = RobotLimits(np.full(7, -9.0), np.full(7, 9.0), np.full(7, 9.0), np.full(7, 5.0),
                      np.full(7, 1000.0), "test")
    p = HardwareProfile(r, lim, T, adds_gravity=True, settings=ProfileSettings(soft_start=0.1))
    assert np.array_equal(p.reset(q0), np.zeros(7))
    g0 = gravity(r, q0)
    sent, applied = p.command(q0, g0 + 100.0, 0.0)
    assert sent == [0.0] * 7
    sent, applied = p.command(q0, g0 + 100.0, 0.05)  # mid-ramp: s = 0.5, then clip
    want = np.sign(np.clip(g0 + 50.0, -5.0, 5.0) - g0) * 0.5  # effort 5 N m, then the rate
    assert np.allclose(sent, want, rtol=0, atol=1e-12)  # 500 N m/s x 1 ms from 0
    assert p.counts["soft_start"] == 1 and p.counts["rate_limited"] == 1
    assert np.allclose(applied, np.asarray(sent) + g0, rtol=0, atol=1e-12)
    assert p.counts["effort_saturated"] == 1  # g0 + 50 > 5 N m on every joint
    with pytest.raises(Exception, match="torque_rate"):
        ProfileSettings(torque_rate=0).validated()


def test_fci_limits_and_intersection():
    r = robot("panda")
    lim = fci_limits(r)
    assert np.allclose(lim.lower, FCI_LIMITS["panda"]["lower"])
    both = lim.intersect(r)
    assert np.all(both.lower >= r.position_lower - 1e-12)
    assert np.all(both.upper <= np.minimum(r.position_upper, lim.upper) + 1e-12)
    assert np.all(fci_limits(robot("paper_2link")).effort == np.inf)


@pytest.mark.parametrize("bad", ["300.1.2.3", "", "robot.local", "1.2.3.4; rm -rf /",
                                 "x" * 5000, "::g"])
def test_bad_address(bad):
    with pytest.raises(DriverError, match="not an IP address"):
        check_address(bad)


def test_missing_pylibfranka(monkeypatch):
    monkeypatch.setitem(sys.modules, "pylibfranka", None)
    with pytest.raises(DriverError, match=r"pvfc\[franka\]"):
        FrankaDriver("127.0.0.1").connect()


@pytest.mark.parametrize("ip, words", [("999.0.0.1", "not an IP address"),
                                       ("127.0.0.1", "no robot answers at 127.0.0.1:1337")])
def test_cli_refuses_before_anything_moves(tmp_path, ip, words):
    """Exit 2, one line, nothing written (port 1337 closed here: the probe says so fast)."""
    from pvfc.drivers.simulators import port_open

    if port_open():
        pytest.skip("something listens on port 1337 here (a simulator of another run)")
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "pvfc", "drive", str(SCENARIO), "--franka", ip,
                        "--out", str(out)], capture_output=True, text=True, cwd=REPO,
                       timeout=60)
    assert p.returncode == 2, p.stderr
    assert words in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("override, words", [
    ("driver.collision_torque=[1, 2, 3]", "7 numbers"),
    ("driver.collision_force=[0, 0, 0, 0, 0, 0]", "> 0"),
    ("driver.load_com=[0, 0]", "3 numbers"),
    ("driver.profile.torque_rate=-1", "greater than 0"),
    ("driver.profile.velocity_fraction=2", "less than or equal to 1"),
    ("driver.dry_run_duration=1e9", "less than or equal to 60"),
    ("driver.move_speed=true", "number"),
    ("driver.bogus=1", "bogus"),
])
def test_hostile_driver_keys(override, words):
    """Bad ``driver:`` values are refused when the scenario loads (exit 2), with the key."""
    from pvfc.exceptions import ConfigError

    with pytest.raises(ConfigError, match="driver") as err:
        load_scenario(SCENARIO, [override])
    assert words in str(err.value)

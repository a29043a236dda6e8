"""End to end with the real client library (pylibfranka, unmocked) against protocol simulators.

Marker ``hardware``: excluded from the main run, run after it by ``./run tests`` with ``-n 0``.
Each simulator runs in its own environment (``.ci/sims``), started by a module fixture as a
subprocess, one at a time (both take port 1337), stopped by PID (SIGINT, then SIGKILL after
5 s). ``PVFC_REQUIRE_SIMS=1`` (CI) makes a missing simulator a failure, not a skip.

The FR3 model is franky-sim's installed ``assets/fr3.urdf`` (read in place), ``ee_frame:
fr3_hand_tcp``, fingers locked, gains and limits by the automatic rules, the field placed from
the measured posture. The verdict is the model-error issue's: exit 0 or 3 both pass here.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
import pytest

from pvfc.drivers import simulators
from tests.conftest import REPO

pytestmark = pytest.mark.hardware
REQUIRE = os.environ.get("PVFC_REQUIRE_SIMS") == "1"
SCENARIO = REPO / "fields" / "panda_circle3d.yaml"
LOCK = "/tmp/pvfc-hardware-tests.lock"  # noqa: S108 - serialises runs sharing one machine
FINGERS = "robot.lock_joints=[fr3_finger_joint1, fr3_finger_joint2]"


def fr3_overrides():
    urdf = simulators.franky_assets() / "fr3.urdf"
    return ["--set", f"robot.urdf={urdf}", "--set", "robot.name=null",
            "--set", "robot.ee_frame=fr3_hand_tcp", "--set", FINGERS,
            "--set", "field.center=auto", "--set", "controller.Kv=null",
            "--set", "controller.A=null", "--set", "output.animation=false"]


@pytest.fixture(scope="module", params=["franky", "franka"])
def sim(request, tmp_path_factory):
    """One simulator at a time, under a machine-wide lock (other runs of this suite wait)."""
    name = request.param
    pytest.importorskip("pylibfranka") if not REQUIRE else None
    if not (simulators.available(name) and simulators.available("franky")):
        msg = f"{name}-sim is not installed under {simulators.sims_root()} (run .ci/sims)"
        if REQUIRE:
            pytest.fail(msg)
        pytest.skip(msg)
    with open(LOCK, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        log = tmp_path_factory.mktemp(f"{name}-sim") / "server.log"
        s = simulators.Simulator(name, log=log)
        s.start()
        try:
            yield s
        finally:
            s.stop()
            assert s.proc.poll() is not None  # gone: stopped by PID


def drive(tmp_path, *args, timeout=240):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "pvfc", "drive", str(SCENARIO), "--franka",
                        "127.0.0.1", "--out", str(out), "--quiet", *args],
                       capture_output=True, text=True, cwd=REPO, timeout=timeout)
    summary = json.loads((out / "summary.json").read_text()) if \
        (out / "summary.json").exists() else None
    return p, out, summary


def fr3_model():
    from pvfc.robot import load_robot

    return load_robot(urdf=simulators.franky_assets() / "fr3.urdf", ee_frame="fr3_hand_tcp",
                      lock_joints=["fr3_finger_joint1", "fr3_finger_joint2"], task="xyz")


def sent_torques(out, robot):
    """tau - g(q) at every cycle, from trajectory.csv and Pinocchio's own gravity (the oracle)."""
    path = out / "trajectory.csv"
    names = path.read_text().splitlines()[0].split(",")
    traj = np.loadtxt(path, delimiter=",", skiprows=1)
    q = traj[:, [i for i, c in enumerate(names) if c.startswith("q[")]]
    tau = traj[:, [i for i, c in enumerate(names) if c.startswith("tau[")]]
    data = robot.model.createData()
    g = np.array([pin.computeGeneralizedGravity(robot.model, data, qi) for qi in q])
    return tau, tau - g


def test_circle_end_to_end(sim, tmp_path):
    """The tilted circle for 5 s (franky-sim) / 3 s (franka-sim, after a move to robot.q0)."""
    extra = fr3_overrides()
    if sim.name == "franky":
        extra += ["--set", "robot.q0=null", "--set", "simulation.duration=5.0"]
    else:  # franka-sim: first a slow joint-position move to a nearby q0 (--yes); collision
        # thresholds and a load set from the scenario (set_collision_behavior, set_load)
        extra += ["--set", "robot.q0=[0.1, -0.1, 0.0, -1.7, 0.0, 1.6, 0.785]",
                  "--set", "simulation.duration=3.0", "--yes",
                  "--set", "driver.collision_torque=[60, 60, 60, 60, 40, 40, 40]",
                  "--set", "driver.collision_force=[80, 80, 80, 30, 30, 30]",
                  "--set", "driver.load_mass=0.0"]
    p, out, s = drive(tmp_path, *extra)
    assert p.returncode in (0, 3), p.stderr
    assert s is not None and s["plant"] == "franka"
    d = s["driver"]
    assert d["fault"] == "" and d["stop_reason"] == "", d  # no libfranka exception, no reflex
    assert d["final_mode"] == "idle"  # the robot idle at the end
    assert d["library"] == "pylibfranka" and d["mode"] == "closed-loop"
    assert d["moved_to_q0"] is (sim.name == "franka")
    assert d["cycles"] == int(round(s["simulation"]["duration"] / 1e-3))
    assert np.isfinite(s["contour_error_rms"])
    for name in ("summary.json", "trajectory.csv", "field_path.png", "torques.png"):
        assert (out / name).is_file()
    # the torque rate within the profile on every cycle, the start included (oracle: the
    # trajectory and Pinocchio's g); torques within the effort limits
    robot = fr3_model()
    tau, sent = sent_torques(out, robot)
    rate = np.abs(np.diff(np.vstack([np.zeros(7), sent]), axis=0)) / 1e-3
    # 1e-4 N m/s: trajectory.csv's 10 significant digits on ~20 N m, over 1 ms
    assert rate.max() <= 500.0 + 0.05, rate.max()
    assert np.allclose(sent[0], 0.0, atol=1e-7)  # the first command: zero torque
    assert np.all(np.abs(tau) <= np.asarray(robot.effort_limit) + 1e-6)
    assert s["driver"]["torque_rate_peak"] <= 500.0 + 1e-6
    print(f"\n{sim.name}: exit {p.returncode}, contour RMS {s['contour_error_rms'] * 1e3:.2f} mm,"
          f" rate peak {s['driver']['torque_rate_peak']:.1f} N m/s, first/median "
          f"{s['realtime']['first_to_median']:.2f}, late cycles {s['realtime']['late_cycles']}")


def test_dry_run_moves_nothing(sim, tmp_path):
    p, out, s = drive(tmp_path, *fr3_overrides(), "--set", "robot.q0=null", "--dry-run")
    assert p.returncode == 0, p.stderr
    d = s["driver"]
    assert d["mode"] == "open-loop" and d["dry_run"] is True and d["cycles"] >= 900
    traj = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    names = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    q = traj[:, [i for i, c in enumerate(names) if c.startswith("q[")]]
    assert np.max(np.abs(q - q[0])) < 1e-3  # read only: the arm stayed where it was


def test_limits_stop_before_the_reflex(sim, tmp_path):
    """A field faster than the joints may go: pvfc stops it (exit 1, why), no libfranka error."""
    if sim.name != "franka":
        pytest.skip("franka-sim enforces the FCI's limits (its reflex); franky-sim does not")
    p, out, s = drive(tmp_path, *fr3_overrides(), "--set", "robot.q0=null",
                      "--set", "field.speed=3.0", "--set", "field.radius=0.15",
                      "--set", "field.approach_speed=1.0", "--set", "simulation.duration=3.0")
    assert p.returncode == 1, p.stderr
    assert "hardware profile" in p.stderr and "rad/s" in p.stderr, p.stderr
    assert s["driver"]["fault"] == "" and s["driver"]["final_mode"] == "idle"


@pytest.mark.parametrize(("sig", "code", "name"), [(signal.SIGTERM, 143, "SIGTERM"),
                                                   (signal.SIGINT, 130, "SIGINT")])
def test_a_signal_finishes_the_motion(sim, tmp_path, sig, code, name):
    """SIGTERM (a supervisor) and SIGINT (Ctrl-C) mid-motion: the driver ramps the torque down,
    returns the robot to idle without a fault and writes what was logged (exit 143 / 130)."""
    if sim.name != "franky":
        pytest.skip("once is enough (franky-sim)")
    import queue
    import threading

    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "pvfc", "drive", str(SCENARIO), "--franka",
                             "127.0.0.1", "--out", str(out), *fr3_overrides(),
                             "--set", "robot.q0=null", "--set", "simulation.duration=30"],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stderr], daemon=True)
    reader.start()
    err = []
    try:  # the start-up (model, kernels: a cold cache takes ~30 s) ends with the CLI's line
        deadline = time.monotonic() + 180.0
        while not any("torque control starts" in x for x in err):
            assert time.monotonic() < deadline and proc.poll() is None, "".join(err)
            try:
                err.append(lines.get(timeout=1.0))
            except queue.Empty:
                pass
        time.sleep(1.5)  # about a second of motion
        proc.send_signal(sig)
        proc.wait(timeout=60)
        reader.join(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    while not lines.empty():
        err.append(lines.get())
    err = "".join(err)
    assert proc.returncode == code, err
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] and s["driver"]["signal"] == name
    assert s["driver"]["final_mode"] == "idle" and s["driver"]["fault"] == ""


def test_bench_hardware_tiny(sim, tmp_path):
    """benchmarks/bench_hardware.py --tiny on the running franka-sim: its rows are complete."""
    if sim.name != "franka":
        pytest.skip("the benchmark runs on franka-sim")
    out = tmp_path / "hardware.json"
    p = subprocess.run([sys.executable, str(REPO / "benchmarks" / "bench_hardware.py"), "--tiny",
                        "--running", "--json", str(out)], capture_output=True, text=True,
                       cwd=REPO, timeout=240)
    assert p.returncode == 0, p.stderr
    rows = {r["loop"]: r for r in json.loads(out.read_text())["rows"]}  # --tiny: one run each
    assert set(rows) == {"zero torque", "pvfc"}
    assert rows["pvfc"]["cycles"] == 500 and rows["zero torque"]["cycles"] == 500
    for key in ("compute_p50_us", "compute_p99_us", "compute_p99.9_us", "first_over_median",
                "sim_rate", "late_cycles"):
        assert np.isfinite(rows["pvfc"][key]), key


def test_panda_from_the_catalog(sim, tmp_path):
    """``robot.name: panda`` (example-robot-data's Panda, the FCI's Panda limits) on the
    simulated FR3: it runs, within the profile, and says how far it followed."""
    if sim.name != "franky":
        pytest.skip("once is enough (franky-sim)")
    p, out, s = drive(tmp_path, "--set", "robot.q0=null", "--set", "field.center=auto",
                      "--set", "controller.Kv=null", "--set", "controller.A=null",
                      "--set", "simulation.duration=2.0", "--set", "output.animation=false",
                      "--set", "output.plots=false")
    assert p.returncode in (0, 3), p.stderr
    d = s["driver"]
    assert s["robot"]["name"] == "panda" and d["fault"] == "" and d["stop_reason"] == ""
    assert "FCI documented limits (panda)" in d["profile"]["limits"]["source"]
    assert d["torque_rate_peak"] <= 500.0 + 1e-6 and d["final_mode"] == "idle"


def _mjcf_drives() -> dict[str, dict[str, float]]:
    """franky-sim's own drive parameters, read from its MJCF (the oracle: not pvfc's fit)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(simulators.franky_assets() / "fr3.xml").getroot()
    base = {k: float(v) for k, v in root.find("./default/default[@class='fr3']/joint")
            .attrib.items()}
    out = {}
    for j in root.iter("joint"):
        name = j.get("name", "")
        if name.startswith("fr3_joint"):
            out[name] = {**base, **{k: float(v) for k, v in j.attrib.items()
                                    if k in ("damping", "armature", "frictionloss")}}
    return out


def test_identify_then_drive_brings_the_circle_under_a_millimetre(sim, tmp_path):
    """Issue 28's acceptance on franky-sim: `pvfc identify --franka` (5 s, through the driver
    and its profile, the regressor's torque = command + Model.gravity(state)) then `pvfc drive`
    with the identified dynamics.yaml and automatic gains: the circle's contour error RMS over
    the last half <= 1 mm (the URDF's model: ~15 mm). Each run on a fresh simulator at its
    default posture (the module's simulator is stopped meanwhile and started again after).
    The identified Coulomb friction is within 10 % of franky-sim's MJCF frictionloss on every
    joint, the armature within 20 % on every joint the fit could separate (measured 2-7 % on
    a quiet machine; franky-sim's clock does not wait for the client, and on a loaded one the
    skipped cycles, interpolated, cost accuracy: joint 5's 0.064 against 0.074 seen)."""
    if sim.name != "franky":
        pytest.skip("franky-sim's FR3 carries the drives (franka-sim's does not)")
    import yaml

    sim.stop()
    try:
        ident = tmp_path / "ident"
        with simulators.Simulator("franky", log=tmp_path / "identify.log"):
            p = subprocess.run([sys.executable, "-m", "pvfc", "identify", str(SCENARIO),
                                "--franka", "127.0.0.1", "--out", str(ident), "--duration", "5",
                                "--yes", *fr3_overrides(), "--set", "robot.q0=null"],
                               capture_output=True, text=True, cwd=REPO, timeout=240)
        assert p.returncode in (0, 3), p.stderr
        rep = json.loads((ident / "identify.json").read_text())
        assert rep["plant"] == "franka" and rep["driver"]["gravity"] == "robot"
        assert rep["driver"]["stop_reason"] == "" and rep["driver"]["fault"] == ""
        doc = yaml.safe_load((ident / "dynamics.yaml").read_text())
        truth = _mjcf_drives()
        skipped = set(doc["unidentifiable"]["structural"]) | set(doc["unidentifiable"]
                                                                  ["unexcited"])
        separated = 0
        for name, j in doc["joints"].items():
            assert j["coulomb"]["value"] == pytest.approx(truth[name]["frictionloss"],
                                                          rel=0.10), name
            if f"{name}.armature" not in skipped:
                separated += 1
                assert j["armature"]["value"] == pytest.approx(truth[name]["armature"],
                                                               rel=0.20), name
        assert separated >= 5
        with simulators.Simulator("franky", log=tmp_path / "drive.log"):
            p, out, s = drive(tmp_path, *fr3_overrides(), "--set", "robot.q0=null",
                              "--set", "simulation.duration=5.0", "--set", "output.plots=false",
                              "--set", f"robot.dynamics={ident / 'dynamics.yaml'}")
        assert p.returncode in (0, 3), p.stderr
        assert s["driver"]["fault"] == "" and s["driver"]["stop_reason"] == ""
        assert s["contour_error_rms"] <= 1e-3, s["contour_error_rms"]
        print(f"\nfranky-sim identified: contour RMS {s['contour_error_rms'] * 1e3:.3f} mm, "
              f"cond {rep['condition_number']:.3g}, gaps {rep['driver']['gaps']}")
    finally:
        sim.start()

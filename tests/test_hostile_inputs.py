"""Hostile input, the last items (issue 24): one case per item of its list 1-7.

Each case asserts the contract's answer: exit 2 with one stderr line and nothing written
(``refused``), or work bounded before it starts, or, for signals, the Ctrl-C contract (outputs
written, one line, exit 130 / 143). Subprocesses only where the process boundary is the point
(a real signal, a real file-size limit, processes left behind).
"""

from __future__ import annotations

import errno
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_hostile import ENV, GOOD, NO_FILES, PY, QUICK, RAN, _urdf, cli, one_line, refused, tree
from test_hostile import write as write_scenario

ROOT = Path(__file__).resolve().parent.parent


def _run(tmp_path, *sets):
    args = [a for s in sets for a in ("--set", s)]
    return ["run", "--out", str(tmp_path / "o"), *QUICK, *args]


# --- 1. pvfc learn --out: the output rules of the other commands -----------------------------
@pytest.mark.parametrize("where,expected", [
    ("devnull", "not a regular file"),
    ("folder", "is a folder"),
    ("missing_parent", "does not exist"),
    ("empty", "--out FIELD.npz is required"),
])
def test_learn_out_is_checked_before_the_fit(tmp_path, capsys, where, expected):
    (tmp_path / "existing").mkdir()
    out = {"devnull": "/dev/null", "folder": str(tmp_path / "existing"),
           "missing_parent": str(tmp_path / "no" / "f.npz"), "empty": ""}[where]
    before_dev = sorted(os.listdir("/dev"))
    refused(capsys, tmp_path, ["learn", "--lasa", "Angle", "--out", out], expected)
    assert sorted(os.listdir("/dev")) == before_dev  # no /dev/null.npz
    assert not (tmp_path / "existing.npz").exists()


def test_learn_seed_must_be_non_negative(tmp_path, capsys):
    refused(capsys, tmp_path, ["learn", "--lasa", "Angle", "--seed", "-1", "--out",
                               str(tmp_path / "f.npz")], "--seed -1")


def test_learn_write_error_is_exit_4_and_leaves_no_file(tmp_path, capsys, monkeypatch):
    """An I/O error after the fit (EFBIG, as under a file-size limit) is exit 4, one line."""
    import pvfc.fields.learned.cli as learn_cli

    def efbig(model, path):
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG))

    monkeypatch.setattr(learn_cli, "fit", lambda *a, **k: object())  # the fit is not the point
    monkeypatch.setattr(learn_cli, "save_model", efbig)
    code, _, err = cli(capsys, "learn", "--lasa", "Angle", "--out", str(tmp_path / "f.npz"))
    assert code == 4 and one_line(err), err
    assert "File too large" in err
    assert list(tmp_path.iterdir()) == []


def test_learn_under_a_real_file_size_limit_is_exit_4(tmp_path):
    import resource

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (2_000, 2_000))

    proc = subprocess.run([PY, "-m", "pvfc", "learn", "--lasa", "Angle", "--components", "2",
                           "--out", str(tmp_path / "f.npz")], capture_output=True, text=True,
                          timeout=120, env=ENV, cwd=tmp_path, preexec_fn=limit)
    assert proc.returncode == 4 and one_line(proc.stderr), proc.stderr
    assert "File too large" in proc.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("rows,expected", [
    (0, "no rows"),
    ("over", "more than"),
])
def test_learn_refuses_an_empty_or_oversized_demonstration(tmp_path, capsys, rows, expected):
    from pvfc.fields.learned.demos import MAX_ROWS

    n = MAX_ROWS + 1 if rows == "over" else 0
    arr = np.zeros((n, 4))
    arr[:, 1] = np.arange(n)
    np.save(tmp_path / "d.npy", arr)
    refused(capsys, tmp_path, ["learn", "--demo", str(tmp_path / "d.npy"), "--out",
                               str(tmp_path / "f.npz")], expected)


# --- 2. a type: python field runs code only with --allow-python ------------------------------
EVIL = """\
from pathlib import Path
Path(__file__).with_name("RAN").write_text("imported")
def vortex(y, **kw):
    return -y
"""


@pytest.fixture
def evil(tmp_path, monkeypatch):
    """A module on the path whose import leaves a trace, and a scenario naming it."""
    (tmp_path / "evil_i24.py").write_text(EVIL)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("evil_i24", None)
    text = GOOD.replace("field: {type: paper_circle}",
                        "field: {type: python, target: 'evil_i24:vortex', dim: 2, "
                        "center: [0.26, 0.0], size: 0.08}")
    return write_scenario(tmp_path, text)


@pytest.mark.parametrize("command", ["run", "validate", "inspect", "tune", "sweep", "drive"])
def test_a_python_field_needs_allow_python(tmp_path, capsys, evil, command):
    args = {"run": ["run", str(evil), "--out", str(tmp_path / "o")],
            "drive": ["drive", str(evil), "--franka", "127.0.0.1", "--out", str(tmp_path / "o")],
            "validate": ["validate", str(evil)], "inspect": ["inspect", str(evil)],
            "tune": ["tune", str(evil)],
            "sweep": ["sweep", str(evil), "--out", str(tmp_path / "o")]}[command]
    refused(capsys, tmp_path, args, "--allow-python")
    assert not (tmp_path / "RAN").exists()


def test_allow_python_runs_it_and_nested_or_set_targets_are_refused(tmp_path, capsys, evil):
    code, out, err = cli(capsys, "validate", str(evil), "--allow-python")
    assert code == 0 and "ok" in out, err
    assert (tmp_path / "RAN").exists()
    (tmp_path / "RAN").unlink()
    # a target set on the command line, or nested in another field, or in a grid point
    refused(capsys, tmp_path, ["validate", str(write_scenario(tmp_path, GOOD, "g.yaml")),
                               "--set", "field={type: sum, fields: [{type: python, target: "
                               "'evil_i24:vortex'}]}"], "--allow-python")
    refused(capsys, tmp_path, ["sweep", "--grid", "field.target=evil_i24:vortex", "--set",
                               "field.type=python", "--out", str(tmp_path / "o")],
            "--allow-python")
    assert not (tmp_path / "RAN").exists()


def test_allow_python_from_python_and_the_bundled_example_is_exempt(evil):
    from pvfc._resources import data_dir
    from pvfc.config import load_scenario
    from pvfc.exceptions import ConfigError

    with pytest.raises(ConfigError, match="allow_python=True"):
        load_scenario(evil)
    assert load_scenario(evil, allow_python=True).field["target"] == "evil_i24:vortex"
    load_scenario(data_dir("fields") / "python_field.yaml")  # pvfc.fields.examples: exempt


# --- 3. a scheduler address where something else answers -------------------------------------
def test_a_scheduler_that_is_not_dask_is_one_line_in_bounded_time(tmp_path, capsys):
    """Whatever answers (here 64 bytes of 0xff, read by Dask as a frame length of exabytes)
    is a one-line exit 2, not a MemoryError."""
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    stop = threading.Event()

    def answer():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            try:
                conn.sendall(b"\xff" * 64)
                time.sleep(0.5)
            except OSError:
                pass
            finally:
                conn.close()

    t = threading.Thread(target=answer, daemon=True)
    t.start()
    try:
        t0 = time.monotonic()
        refused(capsys, tmp_path, ["sweep", "--grid", "controller.Kv=4,5", "--out",
                                   str(tmp_path / "o"), "--scheduler",
                                   f"tcp://127.0.0.1:{port}"], "--scheduler")
        assert time.monotonic() - t0 < 30
    finally:
        stop.set()
        t.join()
        server.close()


# --- 4. one work budget, checked before the work starts --------------------------------------
def test_the_sweep_cell_cap_and_max_cells(tmp_path, capsys):
    from pvfc import budget
    from pvfc.sweep import plan_cells
    from pvfc.sweep.grid import parse_grid

    thousand = ",".join(str(1 + i / 1000) for i in range(1000))
    out = str(tmp_path / "o")
    t0 = time.monotonic()
    for grid in (["controller.Kv=" + thousand, "controller.A=" + thousand],  # 10^6
                 ["controller.Kv=" + thousand, "controller.A=" + thousand,
                  "sensor.seed=" + ",".join(map(str, range(1000)))]):  # 10^9
        args = [a for g in grid for a in ("--grid", g)]
        refused(capsys, tmp_path, ["sweep", *args, "--out", out], "--max-cells")
    refused(capsys, tmp_path, ["sweep", "--samples", "1000000000", "--out", out],
            "more than the")
    assert time.monotonic() - t0 < 20  # refused up front, not after enumerating the cells
    grid = parse_grid(["controller.Kv=1,2,3"])
    with pytest.raises(Exception, match="--max-cells 3"):
        plan_cells(None, grid, max_cells=2)
    assert len(plan_cells(None, grid, max_cells=3)) == 3
    assert budget.MAX_SWEEP_CELLS >= 1000


@pytest.mark.parametrize("sets,expected", [
    (["simulation.substeps=200000", "simulation.duration=0.2"], "plant steps"),
    (["simulation.mode=continuous", "simulation.duration=1000"], "continuous mode"),
    (["output.log_every=1000000000000"], "output.log_every"),
])
def test_unbounded_runs_are_refused_before_they_start(tmp_path, capsys, sets, expected):
    t0 = time.monotonic()
    refused(capsys, tmp_path, _run(tmp_path, *sets, "simulation.check_reach=false"), expected)
    assert time.monotonic() - t0 < 20


def test_tune_samples_are_bounded(tmp_path, capsys):
    refused(capsys, tmp_path, ["tune", "--samples", "1000000000"], "at most")


def _chain_urdf(joints: int) -> str:
    links = "".join(
        f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" '
        f'iyy="0.01" iyz="0" izz="0.01"/></inertial></link>' for i in range(joints + 1))
    js = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>'
        f'<limit lower="-1" upper="1" effort="10" velocity="1"/></joint>' for i in range(joints))
    return f'<robot name="chain">{links}{js}</robot>'


def test_a_urdf_with_too_many_joints_is_refused_before_the_model_is_built(tmp_path, capsys):
    (tmp_path / "chain.urdf").write_text(_chain_urdf(500))
    t0 = time.monotonic()
    refused(capsys, tmp_path, ["inspect", str(tmp_path / "chain.urdf")], "500 joints")
    assert time.monotonic() - t0 < 10


# --- 5. bad input that ended in exit 4 -------------------------------------------------------
@pytest.mark.parametrize("override,expected", [
    ("plant.mismatch.seed=-1", "plant.mismatch.seed"),
    ("plant.disturbance.seed=-1", "plant.disturbance.seed"),
    ("simulation.substeps=1" + "0" * 400, "simulation.substeps"),
    ("simulation.convergence_window=1e300", "simulation.convergence_window"),
    ("simulation.rtol=1e-300", "simulation.rtol"),
    ("simulation.atol=1e-300", "simulation.atol"),
    ("sensor.encoder_counts=[4096, 4096, 4096]", "sensor.encoder_counts"),
    ("controller.velocity_limit=[]", "controller.velocity_limit"),
    ("estimator={type: kalman, params: {jerk_psd: 1.0e+300}}", "jerk_psd"),
    ("estimator={type: kalman, params: {measurement_std: 1.0e+300}}", "measurement_std"),
    ("estimator={type: least_squares, params: {window: 1.0e+300}}", "window"),
    ("estimator={type: adaptive_window, params: {max_window: 1.0e+300}}", "max_window"),
])
def test_bad_values_that_ended_in_exit_4_are_exit_2(tmp_path, capsys, override, expected):
    mode = ["simulation.mode=continuous"] if "tol" in override else []
    refused(capsys, tmp_path, _run(tmp_path, *mode, override), expected)


def test_one_encoder_count_for_every_joint_is_accepted(tmp_path, capsys):
    code, _, err = cli(capsys, *_run(tmp_path, "sensor.encoder_counts=[4096]"))
    assert code == RAN, err


def test_a_corrupt_line_in_a_sweep_journal_is_dropped_and_the_sweep_resumes(tmp_path, caplog):
    """A 5 MB garbage line (over the csv module's field limit) and a line with NUL bytes."""
    from pvfc.sweep import read_results
    from pvfc.sweep.columns import FIXED_COLUMNS, TAIL_COLUMNS
    from pvfc.sweep.journal import _compact, _ResultsFile

    out = tmp_path / "sw"
    out.mkdir()
    header = ",".join([*FIXED_COLUMNS, "controller.Kv", *TAIL_COLUMNS])
    good = ",".join(["abc", "0", "0", "", "", "ok", ""] + [""] * (len(FIXED_COLUMNS) - 7)
                    + ["4.0"] + [""] * len(TAIL_COLUMNS))
    (out / "results.csv").write_bytes(
        (header + "\n" + good + "\n").encode() + b"x" * 5_000_000 + b"\n"
        + b"d\x00f," * 10 + b"\n")
    assert [r["cell_id"] for r in read_results(out / "results.csv")] == ["abc"]
    assert "dropping a malformed or corrupt line" in caplog.text
    f = _ResultsFile(out, ["controller.Kv"])  # resumable: opens for appending
    f.close()
    _compact(out / "results.csv")
    assert (out / "results.csv").stat().st_size < 10_000


def test_a_journal_whose_header_is_corrupt_says_so(tmp_path):
    from pvfc.exceptions import SweepError
    from pvfc.sweep.columns import FIXED_COLUMNS, TAIL_COLUMNS
    from pvfc.sweep.journal import _ResultsFile

    out = tmp_path / "sw"
    out.mkdir()
    header = ",".join([*FIXED_COLUMNS, "controller.Kv\x00", *TAIL_COLUMNS])
    (out / "results.csv").write_text(header + "\n")
    with pytest.raises(SweepError, match="not the header of a pvfc sweep"):
        _ResultsFile(out, ["controller.Kv"])


# --- 6. signals ----------------------------------------------------------------------------
def _start(tmp_path, *args):
    return subprocess.Popen([PY, "-m", "pvfc", *args], cwd=tmp_path, env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_for_progress(proc, path: Path, timeout: float = 300.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, "the run never started"
        time.sleep(0.02)


@pytest.fixture
def signal_run(tmp_path):
    """A 4 s sampled run (no plots) that touches a marker file at its first progress report,
    so a signal sent after the marker lands inside the simulation."""
    marker = tmp_path / "started"
    hook = tmp_path / "sitecustomize.py"
    hook.write_text(
        "import time\n"
        "import pvfc.cli as c\n"
        "real = c._progress_bar\n"
        "def bar(duration):\n"
        "    b, update = real(duration)\n"
        "    def upd(frac):\n"
        f"        open({str(marker)!r}, 'a').close()\n"
        "        time.sleep(0.03)  # 100 reports: the run outlasts the signal's delivery\n"
        "        update(frac)\n"
        "    return b, upd\n"
        "c._progress_bar = bar\n")
    env = {**ENV, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ENV['PYTHONPATH']}"}
    return marker, env


@pytest.mark.parametrize("sig,code,word", [(signal.SIGTERM, 143, "terminated"),
                                           (signal.SIGINT, 130, "interrupted")])
def test_a_signal_mid_run_writes_what_was_computed(tmp_path, signal_run, sig, code, word):
    marker, env = signal_run
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [PY, "-m", "pvfc", "run", "--out", str(out), *NO_FILES, "--set",
         "simulation.mode=sampled", "--set", "simulation.duration=4.0"],
        cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_progress(proc, marker)
        proc.send_signal(sig)
        rc = proc.wait(timeout=60)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    assert rc == code, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[-1].startswith(f"pvfc: {word}"), err
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert 0 < summary["simulation"]["simulated_time"] < 4.0
    assert not [p for p in out.iterdir() if p.name.startswith(".pvfc-staging-")]


def test_a_signal_while_writing_the_outputs_still_writes_them(tmp_path, capsys, monkeypatch):
    """SIGINT/SIGTERM between the end of the loop and the last rename: deferred, then 143."""
    import pvfc.runner as runner

    def hook(point):
        if point == "staged":
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(runner, "_fault_hook", hook)
    out = tmp_path / "o"
    code, _, err = cli(capsys, "run", "--out", str(out), *QUICK, "--quiet")
    assert code == 143 and one_line(err, "pvfc: terminated"), err
    assert (out / "summary.json").exists() and (out / "trajectory.csv").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".pvfc-staging-")]


def test_sigterm_before_the_run_is_143_and_writes_nothing(tmp_path, capsys, monkeypatch):
    import pvfc.runner as runner

    real = runner.build

    def build(scn, *args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        return real(scn, *args, **kwargs)

    monkeypatch.setattr(runner, "build", build)
    before = tree(tmp_path)
    code, _, err = cli(capsys, "run", "--out", str(tmp_path / "o"), *QUICK)
    assert code == 143 and err == "pvfc: terminated\n", err
    assert tree(tmp_path) == before
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored after main()


# --- 7. wrongly accepted ---------------------------------------------------------------------
@pytest.mark.parametrize("text,expected", [
    (GOOD.replace("name: paper_2link", "name: paper_2link, urdf: x.urdf"), "not both"),
    (GOOD + "safety: {enabled: 'yes'}\n", "safety.enabled: must be true or false"),
    (GOOD + "name: !!binary aGVsbG8=\n", "!!binary"),
    (GOOD + "simulation: {duration: 9}\n", "appears twice"),
    (GOOD.replace("q0: [0.5, 1.2]", "q0: [0.5, 1.2], qdot0: [1e300, 0]"), "robot.qdot0"),
])
def test_wrongly_accepted_scenarios_are_refused(tmp_path, capsys, text, expected):
    s = tmp_path / "s.yaml"
    s.write_text(text)
    refused(capsys, tmp_path, ["run", str(s), "--out", str(tmp_path / "o")], expected)


def test_yaml_merge_keys_may_still_override(tmp_path, capsys):
    s = tmp_path / "s.yaml"
    s.write_text("base: &b {mode: sampled, duration: 0.05}\n" + GOOD.replace(
        "simulation: {mode: sampled, duration: 0.05}",
        "simulation: {<<: *b, duration: 0.06}"))
    from pvfc.config import read_yaml

    assert read_yaml(s)["simulation"] == {"mode": "sampled", "duration": 0.06}


JOINT2_DYNAMICS = '<dynamics damping="0.1713" friction="0.0"/>'


@pytest.mark.parametrize("new,expected", [
    ('<dynamics damping="-100" friction="0.0"/>', "<dynamics damping> is -100"),
    ('<dynamics damping="0.1713" friction="-1"/>', "<dynamics friction> is -1"),
])
def test_negative_urdf_friction_is_refused(tmp_path, capsys, new, expected):
    """The rule of robot.friction_viscous (>= 0) for the URDF's own values."""
    urdf = _urdf(tmp_path, JOINT2_DYNAMICS, new)
    s = write_scenario(tmp_path, GOOD.replace("name: paper_2link",
                                              f"urdf: {urdf}, ee_frame: tip"))
    err = refused(capsys, tmp_path, ["run", str(s), "--out", str(tmp_path / "o")], expected)
    assert "joint2" in err


@pytest.mark.parametrize("attrs,expected", [
    ('lower="1" upper="-1" velocity="1"', "is above upper"),
    ('lower="-1" upper="1" velocity="-1"', "<limit velocity> is -1"),
])
def test_urdf_limits_that_make_no_sense_are_refused(tmp_path, capsys, attrs, expected):
    import re

    from pvfc._resources import data_dir

    text = (data_dir("robots") / "paper_2link.urdf").read_text()
    text, count = re.subn(r'(<joint name="joint2".*?)<limit [^>]*/>',
                          rf'\1<limit {attrs} effort="100"/>', text, count=1, flags=re.S)
    assert count == 1
    (tmp_path / "arm.urdf").write_text(text)
    s = write_scenario(tmp_path, GOOD.replace(
        "name: paper_2link", f"urdf: {tmp_path / 'arm.urdf'}, ee_frame: tip"))
    err = refused(capsys, tmp_path, ["run", str(s), "--out", str(tmp_path / "o")], expected)
    assert "joint2" in err


def test_a_zero_urdf_speed_limit_is_read_as_none_and_said(tmp_path, caplog):
    """velocity="0" is what many published URDFs write for "unknown" (example-robot-data's
    double pendulum): read as no limit, with a warning naming the joint, never silently."""
    import re

    from pvfc._resources import data_dir
    from pvfc.robot import load_robot

    text = (data_dir("robots") / "paper_2link.urdf").read_text()
    text = re.sub(r'(<joint name="joint2".*?)velocity="[^"]*"', r'\1velocity="0"', text, count=1,
                  flags=re.S)
    (tmp_path / "arm.urdf").write_text(text)
    robot = load_robot(urdf=tmp_path / "arm.urdf", ee_frame="tip")
    assert robot.velocity_limit[1] == np.inf
    assert "joint2" in caplog.text and 'velocity="0"' in caplog.text


def test_inspect_set_on_a_robot_is_refused(tmp_path, capsys):
    refused(capsys, tmp_path, ["inspect", "paper_2link", "--set", "a.b=1"], "--set")

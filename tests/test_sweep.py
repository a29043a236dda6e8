"""``pvfc sweep``: grid parsing, cell ids, the results file, resuming, Dask failures, plots.

Every cluster a test starts is closed in a ``finally`` (fixtures), listens on 127.0.0.1 only and
has no dashboard. Cells are short sampled runs of the paper's example (<= 1 s simulated) with no
plots or animation.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from pvfc.exceptions import ConfigError, SweepError
from pvfc.sweep import (
    FIXED_COLUMNS,
    LOOPBACK_HTTP,
    TAIL_COLUMNS,
    cell_id,
    parse_grid,
    parse_value,
    plan_cells,
    plot_sweep,
    read_results,
    run_cell,
    run_sweep,
    sweep_table,
)
from pvfc.sweep.journal import _ResultsFile

REPO = Path(__file__).resolve().parents[1]
QUICK = ["simulation.mode=sampled", "simulation.duration=0.2", "output.plots=false",
         "output.animation=false"]
#: ~0.2-0.3 s of wall time per cell: long enough to be caught mid-sweep
SLOWER = ["simulation.mode=sampled", "simulation.duration=1.0", "output.plots=false",
          "output.animation=false"]


@pytest.fixture(scope="module")
def cluster():
    """A two-worker loopback cluster of the test's own, closed at the end."""
    from distributed import Client, LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                     dashboard_address=None,
                     scheduler_kwargs=LOOPBACK_HTTP)
    client = None
    try:
        client = Client(c)
        # warm the workers up (imports, first run) so that cells take their usual time
        warm = plan_cells(None, {}, base_overrides=QUICK + ["simulation.duration=0.01"])[0]
        client.run(run_cell, warm)
        yield c, client
    finally:
        if client is not None:
            client.close()
        c.close()


def _descendants() -> set[int]:
    """Processes below this one, but multiprocessing's resource tracker (it lives as long as
    the process that first spawned a child)."""
    pids = set()
    for p in psutil.Process().children(recursive=True):
        try:
            if not any("resource_tracker" in part for part in p.cmdline()):
                pids.add(p.pid)
        except psutil.NoSuchProcess:
            pass
    return pids


def _wait_gone(pids: set[int], timeout: float = 10.0) -> set[int]:
    """The pids of ``pids`` still alive (not zombies) after waiting up to ``timeout``."""
    deadline = time.monotonic() + timeout
    alive = set(pids)
    while alive and time.monotonic() < deadline:
        alive = {p for p in alive if psutil.pid_exists(p)
                 and psutil.Process(p).status() != psutil.STATUS_ZOMBIE}
        time.sleep(0.1)
    return alive


def _data_lines(path: Path) -> int:
    if not path.exists():
        return 0
    data = path.read_bytes()
    return max(0, data.count(b"\n") - 1)


# --- grid parsing ---------------------------------------------------------------------------
def test_parse_grid_values_are_yaml_scalars_in_order():
    grid = parse_grid([
        "controller.Kv=2,5,10", "sensor.encoder_counts=4096,65536,null",
        "simulation.control_period=0.001,1e-4,2.5E-4", "estimator.type=filter,velocity",
        "robot.q0=[0.5, 1.2],[0.4,1.0]",
    ])
    assert list(grid) == ["controller.Kv", "sensor.encoder_counts", "simulation.control_period",
                          "estimator.type", "robot.q0"]
    assert grid["controller.Kv"] == [2, 5, 10]
    assert grid["sensor.encoder_counts"] == [4096, 65536, None]
    # PyYAML alone reads 1e-4 as a string; grid values follow YAML 1.2
    assert grid["simulation.control_period"] == [0.001, 1e-4, 2.5e-4]
    assert all(isinstance(v, float) for v in grid["simulation.control_period"])
    assert grid["estimator.type"] == ["filter", "velocity"]
    assert grid["robot.q0"] == [[0.5, 1.2], [0.4, 1.0]]
    assert parse_value("true") is True and parse_value("7") == 7 and isinstance(
        parse_value("7"), int)


@pytest.mark.parametrize("items, expected", [
    (["controller.Kv"], "expected KEY=V1,V2"),
    (["=1,2"], "expected KEY=V1,V2"),
    (["controller..Kv=1"], "expected KEY=V1,V2"),
    (["controller.Kv=1,2", "controller.Kv=3"], "given twice"),
    (["controller.Kv=1,,2"], "empty grid value"),
    (["controller.Kv=5,5.0,5"], "value 5 is given twice"),
    (["status=a,b"], "clashes with a results.csv column"),
])
def test_parse_grid_rejects_bad_items(items, expected):
    with pytest.raises(SweepError, match=expected):
        parse_grid(items)


def test_cell_ids_are_stable_and_distinguish_cells():
    a = cell_id({"controller.Kv": 5, "estimator.type": "filter"}, None)
    b = cell_id({"estimator.type": "filter", "controller.Kv": 5}, None)
    assert a == b and len(a) == 16 and int(a, 16) >= 0  # key order does not matter
    others = {
        cell_id({"controller.Kv": 5, "estimator.type": "velocity"}, None),
        cell_id({"controller.Kv": 5, "estimator.type": "filter"}, 0),
        cell_id({"controller.Kv": 5, "estimator.type": "filter"}, 1),
        cell_id({"controller.Kv": 5, "estimator.type": "filter"}, 0, seed=1),
        cell_id({"controller.Kv": 5, "estimator.type": "filter"}, 0, q0_spread=0.2),
    }
    assert a not in others and len(others) == 5
    # seed and spread define a sample's state only
    assert cell_id({"x.y": 1}, None, seed=3) == cell_id({"x.y": 1}, None, seed=4)


def test_plan_cells_validates_every_grid_point_before_running():
    cells = plan_cells(None, {"controller.Kv": [2, 5], "estimator.type": ["filter", "velocity"]},
                       base_overrides=QUICK, samples=3, seed=7)
    assert len(cells) == 12 and len({c.cell_id for c in cells}) == 12
    assert [c.cell for c in cells] == list(range(12))
    assert [c.combo for c in cells] == [i // 3 for i in range(12)]
    assert [c.sample for c in cells[:3]] == [0, 1, 2]
    assert cells[3].overrides == (("controller.Kv", 2), ("estimator.type", "velocity"))
    with pytest.raises(ConfigError, match=r"grid point controller\.Kv=-1: controller\.Kv"):
        plan_cells(None, {"controller.Kv": [2, -1]}, base_overrides=QUICK)
    with pytest.raises(ConfigError, match="controler: unknown key; did you mean 'controller'"):
        plan_cells(None, {"controler.Kv": [2]}, base_overrides=QUICK)
    with pytest.raises(SweepError, match="samples"):
        plan_cells(None, {}, samples=-1)
    with pytest.raises(SweepError, match="q0_spread"):
        plan_cells(None, {}, samples=2, q0_spread=float("nan"))


def test_sampled_initial_states_are_seeded_uniform_and_clipped():
    grid = {"controller.Kv": [2, 5]}
    quick = QUICK + ["simulation.duration=0.02"]
    cells = plan_cells(None, grid, base_overrides=quick, samples=3, seed=11)
    rows = [run_cell(c) for c in cells]
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    q0 = np.array([r["q0"] for r in rows])
    base = np.array([0.5, 1.2])  # robot.q0 of fields/paper_circle.yaml
    assert np.all(np.abs(q0 - base) <= 0.1 + 1e-12)
    # sample j has the same offset at every grid point (common random numbers) ...
    np.testing.assert_array_equal(q0[:3], q0[3:])
    # ... different samples differ, and the draw is reproducible
    assert len({tuple(q) for q in q0[:3]}) == 3
    again = run_cell(plan_cells(None, grid, base_overrides=quick, samples=3, seed=11)[1])
    assert again["q0"] == rows[1]["q0"]
    other_seed = run_cell(plan_cells(None, grid, base_overrides=quick, samples=3, seed=12)[1])
    assert other_seed["q0"] != rows[1]["q0"]
    # a spread wider than the limits is clipped to them (paper_2link: +-pi)
    wide = plan_cells(None, {}, base_overrides=quick,
                      samples=8, q0_spread=10.0)
    qs = np.array([run_cell(c)["q0"] for c in wide])
    assert np.all(np.abs(qs) <= math.pi + 1e-12)
    assert np.any(np.isclose(np.abs(qs), math.pi))


def test_a_failing_cell_is_a_row_not_an_exception():
    cells = plan_cells(None, {"robot.name": ["paper_3link"]}, base_overrides=QUICK)
    row = run_cell(cells[0])
    assert row["status"] == "error"
    assert "UnknownRobotError" in row["error"] and "paper_3link" in row["error"]
    assert row["cell_id"] == cells[0].cell_id and row["cell_time"] >= 0


# --- the results file -----------------------------------------------------------------------
def test_results_file_round_trips_types_and_drops_a_torn_last_line(tmp_path):
    keys = ["sensor.encoder_counts", "estimator.type", "field.name"]
    f = _ResultsFile(tmp_path, keys)
    try:
        with pytest.raises(SweepError, match="another sweep is writing"):
            _ResultsFile(tmp_path, keys)
        for i, (counts, est, text) in enumerate([(None, "filter", "null"),
                                                 (4096, "velocity", "a, b\nc")]):
            f.append({"cell_id": f"id{i}", "cell": i, "combo": i, "status": "ok",
                      "overrides": {"sensor.encoder_counts": counts}, keys[0]: counts,
                      keys[1]: est, keys[2]: text, "q0": [0.5, 1.2], "contour_error_rms": 1e-4,
                      "torque_peak": [1.0, 2.5], "diverged": False, "convergence_time": None,
                      "message": "multi\nline  text"})
    finally:
        f.close()
    path = tmp_path / "results.csv"
    with open(path, "ab") as fh:  # a write cut by a crash: no newline at the end
        fh.write(b"id2,2,2,,,ok,,2026-01-01")
    rows = read_results(path)
    assert [r["cell_id"] for r in rows] == ["id0", "id1"]
    r0, r1 = rows
    assert r0["sensor.encoder_counts"] is None and r1["sensor.encoder_counts"] == 4096
    assert r0["field.name"] == "null"  # the string "null", not None
    assert r1["field.name"] == "a, b\nc"  # JSON-escaped: still one line in the file
    assert r0["q0"] == [0.5, 1.2] and r0["torque_peak"] == [1.0, 2.5]
    assert r0["contour_error_rms"] == 1e-4 and r0["diverged"] is False
    assert r0["convergence_time"] is None and r0["sample"] is None
    assert r1["message"] == "multi line text"
    header = path.read_text().splitlines()[0].split(",")
    assert header == [*FIXED_COLUMNS, *keys, *TAIL_COLUMNS]
    # reopening for append truncates the torn line, so the next row starts on its own line
    f = _ResultsFile(tmp_path, list(reversed(keys)))  # same keys, other order: accepted
    try:
        f.append({"cell_id": "id3", "cell": 3, "status": "error", "error": "boom"})
    finally:
        f.close()
    assert [r["cell_id"] for r in read_results(path)] == ["id0", "id1", "id3"]
    assert path.read_bytes().endswith(b"\n") and _data_lines(path) == 3


def test_a_finished_sweep_compacts_duplicate_and_malformed_lines(tmp_path):
    cid = cell_id({}, None)
    f = _ResultsFile(tmp_path, [])
    try:
        for when in ("2026-01-01T00:00:00", "2026-01-02T00:00:00"):
            f.append({"cell_id": cid, "status": "ok", "overrides": {}, "started_at": when,
                      "contour_error_rms": 1e-3})
    finally:
        f.close()
    with open(tmp_path / "results.csv", "a") as fh:
        fh.write("not,a,row\n")
    assert _data_lines(tmp_path / "results.csv") == 3
    report = run_sweep(None, {}, base_overrides=QUICK, out_dir=tmp_path)  # nothing to run
    assert report.counts["skipped"] == 1 and report.counts["ran"] == 0
    assert _data_lines(tmp_path / "results.csv") == 1
    (row,) = read_results(tmp_path)
    assert row["started_at"] == "2026-01-02T00:00:00"  # the last row of an id wins
    assert "plot" not in report.paths  # one cell, no grid: nothing to plot


def test_resuming_into_another_sweeps_folder_is_refused(tmp_path):
    # a file with a header but no rows yet is simply started afresh
    f = _ResultsFile(tmp_path, ["controller.A"])
    f.close()
    f = _ResultsFile(tmp_path, ["controller.Kv"])
    try:
        assert "controller.Kv" in f.header and "controller.A" not in f.header
        f.append({"cell_id": cell_id({"controller.Kv": 5.0}, None), "status": "ok",
                  "overrides": {"controller.Kv": 5.0}, "controller.Kv": 5.0})
    finally:
        f.close()
    with pytest.raises(SweepError, match="grid keys controller.Kv, not controller.A"):
        run_sweep(None, {"controller.A": [100.0]}, base_overrides=QUICK, out_dir=tmp_path)
    (tmp_path / "sweep.json").write_text(json.dumps({"base_fingerprint": "0" * 16}))
    with pytest.raises(SweepError, match="another base scenario"):
        run_sweep(None, {"controller.Kv": [5.0]}, base_overrides=QUICK, out_dir=tmp_path)
    with pytest.raises(SweepError, match="--workers applies to the local cluster"):
        run_sweep(None, {}, out_dir=tmp_path, scheduler="tcp://127.0.0.1:1", n_workers=2)
    with pytest.raises(SweepError, match="not a plottable metric"):
        run_sweep(None, {}, out_dir=tmp_path, metric="contour")
    with pytest.raises(SweepError, match="--plot controller.A: not a grid key"):
        run_sweep(None, {"controller.Kv": [5.0]}, out_dir=tmp_path, plot_keys=["controller.A"])


# --- plots ----------------------------------------------------------------------------------
def _fake_rows(grid, metric="contour_error_rms", samples=2):
    """Rows whose metric encodes the grid position: value = 1 + i + 10 j + 100 f + sample."""
    import itertools

    keys = list(grid)
    rows = []
    for combo in itertools.product(*(range(len(grid[k])) for k in keys)):
        for s in range(samples):
            ov = {k: grid[k][i] for k, i in zip(keys, combo, strict=True)}
            idx = list(combo) + [0, 0, 0]
            rows.append({"overrides": ov, "status": "ok", "sample": s,
                         metric: 1.0 + idx[0] + 10 * idx[1] + 100 * idx[2] + s})
    return rows


def test_sweep_table_puts_each_mean_at_its_grid_point():
    grid = {"a.x": [1, 2, 3], "b.y": [None, "p"], "c.z": [0.1, 0.2]}
    rows = _fake_rows(grid)
    rows[0]["status"] = "diverged"  # (a=1, b=None, c=0.1) sample 0 is left out of the mean
    rows[-1]["status"] = "error"    # (a=3, b=p, c=0.2) sample 1 too
    t = sweep_table(rows, grid, "contour_error_rms")
    assert t.keys == ["a.x", "b.y"] and t.facet_keys == ["c.z"] and t.mean.shape == (2, 2, 3)
    # mean over the 2 samples: 1 + i + 10 j + 100 f + 0.5
    expected = 1.5 + np.arange(3)[None, None, :] + 10 * np.arange(2)[None, :, None] \
        + 100 * np.arange(2)[:, None, None]
    expected[0, 0, 0] = 2.0   # only sample 1 left
    expected[1, 1, 2] = 1 + 2 + 10 + 100 + 0.0  # only sample 0 left
    np.testing.assert_allclose(t.mean, expected, rtol=0, atol=1e-12)
    assert t.status[0, 0, 0] == "ok" and t.status[1, 1, 2] == "ok"
    # one key picked: the others become lines
    t1 = sweep_table(rows, grid, "contour_error_rms", keys=["b.y"])
    assert t1.keys == ["b.y"] and t1.facet_keys == ["a.x", "c.z"] and t1.mean.shape == (6, 1, 2)
    # a grid point with no ok run is NaN with its status
    only_bad = [dict(r, status="diverged") for r in rows]
    t2 = sweep_table(only_bad, grid, "contour_error_rms")
    assert np.isnan(t2.mean).all() and set(t2.status.ravel()) == {"div"}


@pytest.mark.parametrize("grid", [
    {"controller.Kv": [2, 5, 10]},
    {"controller.Kv": [2, 5], "estimator.type": ["filter", "velocity", "difference"]},
    {"simulation.control_period": [1e-3, 5e-4], "sensor.encoder_counts": [4096, None],
     "estimator.type": ["filter", "difference", "dirty_derivative", "velocity"]},
    {},
], ids=["line", "heatmap", "facets", "histogram"])
def test_plot_sweep_writes_a_png(tmp_path, grid):
    import matplotlib.image

    rows = _fake_rows(grid, samples=3)
    path = plot_sweep(rows, grid, "contour_error_rms", tmp_path / "m.png")
    assert path == tmp_path / "m.png"
    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert img[..., :3].std() > 0.05  # not a blank canvas


def test_plot_sweep_has_nothing_to_plot_for_one_cell(tmp_path):
    assert plot_sweep([{"overrides": {}, "status": "ok", "contour_error_rms": 1.0}], {},
                      "contour_error_rms", tmp_path / "m.png") is None
    assert not (tmp_path / "m.png").exists()


# --- sweeps on Dask -------------------------------------------------------------------------
def test_2x2_sweep_on_a_local_two_worker_cluster(tmp_path, capsys):
    from pvfc.cli import main as cli_main
    from pvfc.config import load_scenario
    from pvfc.runner import run

    before = _descendants()
    grid = {"controller.Kv": [2.0, 5.0], "sensor.encoder_counts": [4096, None]}
    report = run_sweep(None, grid, base_overrides=QUICK, out_dir=tmp_path, n_workers=2)
    # the cluster the sweep started is gone again
    assert not _wait_gone(_descendants() - before)
    assert report.counts == {"total": 4, "skipped": 0, "ran": 4, "ok": 4, "diverged": 0,
                             "error": 0}
    rows = read_results(tmp_path / "results.csv")
    assert len(rows) == 4 and _data_lines(tmp_path / "results.csv") == 4
    combos = sorted((r["controller.Kv"], r["sensor.encoder_counts"] or 0) for r in rows)
    assert combos == [(2.0, 0), (2.0, 4096), (5.0, 0), (5.0, 4096)]
    for r in rows:
        assert r["status"] == "ok" and r["error"] is None and r["diverged"] is False
        assert r["overrides"] == {"controller.Kv": r["controller.Kv"],
                                  "sensor.encoder_counts": r["sensor.encoder_counts"]}
        for k in ("field_error_rms", "field_error_max", "contour_error_rms", "wall_time",
                  "real_time_factor", "cell_time", "cpu_time"):
            assert math.isfinite(r[k]) and r[k] >= 0, k
        assert len(r["torque_peak"]) == 2 and all(math.isfinite(x) for x in r["torque_peak"])
        assert r["started_at"] <= r["finished_at"]
    assert [r["cell_id"] for r in report.rows] == [c.cell_id for c in plan_cells(
        None, grid, base_overrides=QUICK)]
    assert report.paths["plot"].exists() and report.paths["manifest"].exists()
    # one cell against a direct run of the same overrides (deterministic simulation: the same
    # floating-point operations, so equal to rounding; rtol covers a different BLAS path)
    cell = next(r for r in rows if r["controller.Kv"] == 5.0 and r["sensor.encoder_counts"])
    direct = run(load_scenario(None, QUICK + ["controller.Kv=5.0",
                                              "sensor.encoder_counts=4096"])).summary
    for k in ("field_error_rms", "field_error_max", "contour_error_rms", "contour_error_max",
              "field_error_initial"):
        assert cell[k] == pytest.approx(direct[k], rel=1e-9), k
    np.testing.assert_allclose(cell["torque_peak"], direct["torque_peak"], rtol=1e-9)
    assert cell["q0"] == direct["q0"]
    # the same sweep from the command line: everything is done, nothing runs or is appended
    text = (tmp_path / "results.csv").read_text()
    args = ["sweep", "--out", str(tmp_path), "--grid", "controller.Kv=2.0,5.0",
            "--grid", "sensor.encoder_counts=4096,null"]
    for o in QUICK:
        args += ["--set", o]
    # the QUICK cells end before the verdict's convergence window: all ran, none converged -> 3
    assert cli_main(args) == 3
    out = capsys.readouterr().out
    assert "4 (4 already done, 0 run now)" in out and "0 diverged, 0 error" in out
    assert "4 ok (" in out and "did not converge or failed the verdict" in out
    assert (tmp_path / "results.csv").read_text() == text
    # options the parser may add later (--plot, --q0-spread) are read when present
    import matplotlib.image

    from pvfc.cli import build_parser
    from pvfc.sweep import main as sweep_main

    ns = build_parser().parse_args(args + ["--quiet", "--metric", "field_error_rms"])
    ns.plot, ns.q0_spread = "sensor.encoder_counts", None
    assert sweep_main(ns) == 3
    img = matplotlib.image.imread(tmp_path / "field_error_rms.png")
    assert img.shape[1] > 1.8 * img.shape[0]  # the wide line plot with its legend, no heatmap
    ns.plot = "controller.A"
    with pytest.raises(SweepError, match="--plot controller.A: not a grid key"):
        sweep_main(ns)


def test_failing_cells_are_rows_and_exit_1(tmp_path, cluster, capsys):
    from pvfc.cli import main as cli_main

    c, _ = cluster
    args = ["sweep", "--quiet", "--scheduler", c.scheduler_address, "--out", str(tmp_path),
            "--grid", "robot.name=paper_2link,paper_3link"]
    for o in QUICK:
        args += ["--set", o]
    assert cli_main(args) == 1
    err = capsys.readouterr().err
    assert "robot.name=paper_3link) failed: UnknownRobotError" in err
    rows = {r["robot.name"]: r for r in read_results(tmp_path)}
    assert rows["paper_2link"]["status"] == "ok"
    assert rows["paper_3link"]["status"] == "error"
    assert "paper_3link" in rows["paper_3link"]["error"]
    # bad input is exit 2 with one line, before any cell runs
    assert cli_main(["sweep", "--out", str(tmp_path / "x"), "--grid", "controller.Kv"]) == 2
    assert "expected KEY=V1,V2" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def _sweep_cmd(out: Path) -> list[str]:
    cmd = [sys.executable, "-m", "pvfc", "sweep", "--quiet", "--workers", "1", "--out", str(out),
           "--grid", "controller.Kv=2,3,5,8", "--grid", "estimator.type=filter,velocity,difference"]
    for s in SLOWER:
        cmd += ["--set", s]
    return cmd


def _start_and_interrupt(out: Path, at_rows: int, sig: int) -> tuple[int, int, set[int]]:
    """Run the CLI sweep in its own process group; send ``sig`` once ``at_rows`` rows exist.

    Returns (exit code, rows at the signal, pids of the group seen before the signal).
    """
    proc = subprocess.Popen(_sweep_cmd(out), cwd=REPO, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    group: set[int] = set()
    try:
        deadline = time.monotonic() + 90
        while _data_lines(out / "results.csv") < at_rows:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "the sweep produced no rows"
            time.sleep(0.02)
        group = {proc.pid} | {p.pid for p in psutil.Process(proc.pid).children(recursive=True)}
        rows = _data_lines(out / "results.csv")
        if sig == signal.SIGKILL:
            os.killpg(proc.pid, signal.SIGKILL)  # the driver and its cluster, all at once
        else:
            os.kill(proc.pid, sig)  # the driver only: it must close its cluster itself
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        proc.stderr.close()
    return code, rows, group


def test_an_interrupted_sweep_resumes_without_rerunning_or_duplicating(tmp_path, cluster):
    out = tmp_path / "sweep"
    total = 12
    # 1. Ctrl-C: the CLI exits 130 and its cluster is closed (no process of it is left)
    code, rows_int, group = _start_and_interrupt(out, 2, signal.SIGINT)
    assert code == 130
    assert len(group) >= 3  # driver + nanny + worker: the check below is not vacuous
    assert not _wait_gone(group)
    first = {r["cell_id"]: r for r in read_results(out / "results.csv")}
    assert rows_int <= len(first) < total
    # 2. SIGKILL of the whole group, later in the resumed sweep
    code, rows_kill, _ = _start_and_interrupt(out, len(first) + 2, signal.SIGKILL)
    assert code == -signal.SIGKILL
    second = {r["cell_id"]: r for r in read_results(out / "results.csv")}
    assert len(first) < len(second) < total, "the sweep finished before it was killed"
    for cid, r in first.items():  # rows of run 1 were neither re-run nor rewritten
        assert second[cid]["started_at"] == r["started_at"]
    # a crash mid-write leaves a torn last line: the resume must drop it
    with open(out / "results.csv", "ab") as fh:
        fh.write(b"0123456789abcdef,5,5,,,ok,,2026-")
    # 3. resume to the end on the test's cluster
    c, _ = cluster
    report = run_sweep(None, parse_grid(["controller.Kv=2,3,5,8",
                                         "estimator.type=filter,velocity,difference"]),
                       base_overrides=SLOWER, out_dir=out, scheduler=c.scheduler_address)
    assert report.counts["skipped"] == len(second)
    assert report.counts["ran"] == total - len(second)
    assert report.counts["ok"] == total
    final = read_results(out / "results.csv")
    assert len(final) == total and _data_lines(out / "results.csv") == total
    assert len({r["cell_id"] for r in final}) == total
    by_id = {r["cell_id"]: r for r in final}
    for cid, r in second.items():
        assert by_id[cid]["started_at"] == r["started_at"]
    assert {c.cell_id for c in plan_cells(None, report.grid, base_overrides=SLOWER)} == set(by_id)


def _session_processes(sid: int) -> set[int]:
    """Live processes of session ``sid`` (the sweep's, started with start_new_session)."""
    alive = set()
    for p in psutil.process_iter(["pid", "status"]):
        try:
            if os.getsid(p.pid) == sid and p.info["status"] != psutil.STATUS_ZOMBIE:
                alive.add(p.pid)
        except (ProcessLookupError, PermissionError, psutil.NoSuchProcess):
            pass
    return alive


def test_sigterm_ends_a_sweep_like_ctrl_c_and_leaves_no_process(tmp_path):
    """Issue 24: SIGTERM is handled as Ctrl-C (exit 143, the cluster closed, rows kept); no
    process of the sweep's session outlives it (the resource tracker included)."""
    out = tmp_path / "sweep"
    code, rows, group = _start_and_interrupt(out, 1, signal.SIGTERM)
    assert code == 143
    assert len(group) >= 3  # driver + nanny + worker: the check below is not vacuous
    assert not _wait_gone(group)
    deadline = time.monotonic() + 10
    left = {p for g in group for p in _session_processes(g)}  # the driver's pid is the sid
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = {p for g in group for p in _session_processes(g)}
    assert not left, [psutil.Process(p).cmdline() for p in left if psutil.pid_exists(p)]
    assert len(read_results(out / "results.csv")) >= rows >= 1


def test_the_cluster_listens_on_loopback_only(cluster):
    _, client = cluster
    pids = [os.getpid(), *client.run(os.getpid).values()]
    listening = [c for pid in pids for c in psutil.Process(pid).net_connections(kind="inet")
                 if c.status == psutil.CONN_LISTEN]
    assert len(listening) >= 3  # scheduler + one per worker at least: not vacuous
    assert {c.laddr.ip for c in listening} == {"127.0.0.1"}
    assert 8787 not in {c.laddr.port for c in listening}


def test_a_worker_killed_mid_sweep_does_not_lose_cells(tmp_path, cluster):
    c, client = cluster
    pids = client.run(os.getpid)  # {worker address: pid}
    own = _descendants()
    assert set(pids.values()) <= own  # only processes this test started
    out = tmp_path / "sweep"
    grid = {"controller.Kv": [2.0, 3.0, 5.0, 8.0], "estimator.type": ["filter", "velocity"]}
    killed: dict[str, object] = {}

    def killer():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            if _data_lines(out / "results.csv") >= 1:
                for addr, keys in client.processing().items():
                    if keys and addr in pids:
                        killed["keys"] = {str(k).removeprefix("pvfc-cell-") for k in keys}
                        killed["pid"] = pids[addr]
                        os.kill(pids[addr], signal.SIGKILL)
                        return
            time.sleep(0.01)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    report = run_sweep(None, grid, base_overrides=SLOWER, out_dir=out,
                       scheduler=c.scheduler_address)
    thread.join(timeout=5)
    assert "pid" in killed, "no worker was busy when the sweep had rows: nothing was tested"
    assert report.counts == {"total": 8, "skipped": 0, "ran": 8, "ok": 8, "diverged": 0,
                             "error": 0}
    rows = read_results(out / "results.csv")
    assert len(rows) == 8 and _data_lines(out / "results.csv") == 8
    by_id = {r["cell_id"]: r for r in rows}
    # the cells the dead worker held were run again elsewhere
    for cid in killed["keys"]:
        assert by_id[cid]["status"] == "ok"
        assert not by_id[cid]["worker"].endswith(f":{killed['pid']}")
    assert not _wait_gone({killed["pid"]})
    client.wait_for_workers(2, timeout=30)  # the nanny replaced it


def test_bench_tiny_writes_its_json(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / "bench_sweep.py"), "--tiny",
                           "--json", str(out)], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    data = json.loads(out.read_text())
    for key in ("benchmark", "date", "machine", "config", "modes", "rows", "columns", "cells",
                "speedup", "overhead_per_cell", "engine_overhead_per_cell", "target_speedup",
                "target_met"):
        assert key in data, key
    for key in ("cpu", "cores", "python", "load_average_start", "load_average_end"):
        assert key in data["machine"], key
    assert set(data["modes"]) == {"loop", "workers_1", "workers_2"}
    assert [r["mode"] for r in data["rows"]] == ["loop", "workers_1", "workers_2"]
    assert all(set(data["columns"]) == set(r) for r in data["rows"])
    assert data["modes"]["workers_2"]["distinct_worker_processes"] == 2
    assert len(data["cells"]) == data["config"]["cells"]
    for cell in data["cells"]:
        assert {"cell_id", "overrides", "loop", "workers_1", "workers_2"} <= set(cell)
        assert all(cell[m] > 0 for m in ("loop", "workers_1", "workers_2"))
    assert data["speedup"] > 0 and math.isfinite(data["overhead_per_cell"])
    assert "speed-up 2 workers vs 1" in proc.stdout


@pytest.mark.parametrize("rows, code", [
    ([{"status": "ok", "converged": True}] * 2, 0),
    ([{"status": "ok", "converged": None}], 0),  # an older folder's row: unknown, not a failure
    ([{"status": "ok", "converged": True}, {"status": "ok", "converged": False}], 3),
    ([{"status": "ok", "converged": False}, {"status": "diverged", "diverged": True}], 1),
    ([{"status": "ok", "converged": True}, {"status": "error"}], 1),
])
def test_sweep_exit_code_follows_design(rows, code):
    from pvfc.sweep import sweep_exit_code

    assert sweep_exit_code(rows) == code


# --- the package ----------------------------------------------------------------------------
def test_the_sweep_modules_import_in_any_order_and_lazily():
    code = """
import sys
import pvfc.viz.sweep_plots  # the plots first: pvfc.sweep.execution imports them
import pvfc.sweep
from pvfc.sweep import parse_grid, plot_sweep, read_results
assert not {"distributed", "dask", "matplotlib", "pvfc.runner"} & set(sys.modules), sys.modules
from pvfc.sweep import main, run_sweep
import pvfc.cli
assert main is pvfc.cli.cmd_sweep and run_sweep is pvfc.sweep.execution.run_sweep
assert not {"distributed", "dask", "matplotlib"} & set(sys.modules)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr


def test_sweep_rows_carry_the_verdict_and_the_summary_counts_them(tmp_path, cluster, capsys):
    """Issue 26, item 4: "4 ok, 0 diverged, 0 error" and exit 3 said nothing of why (failed
    before: no verdict column, no count of the cells that did not converge)."""
    from pvfc.cli import main as cli_main

    c, _ = cluster
    args = ["sweep", "--scheduler", c.scheduler_address, "--out", str(tmp_path),
            "--grid", "controller.Kv=0.05,5", "--set", "simulation.duration=0.4",
            "--set", "output.plots=false", "--set", "output.animation=false"]
    assert cli_main(args) == 3
    out = capsys.readouterr().out
    assert "2 ok (1 did not converge or failed the verdict" in out
    rows = {r["controller.Kv"]: r for r in read_results(tmp_path)}
    assert rows[0.05]["converged"] is False and rows[0.05]["passed"] is False
    assert rows[0.05]["verdict"].startswith("not converged:")
    assert rows[5]["passed"] is True and not rows[5]["verdict"]

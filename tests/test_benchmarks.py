"""Benchmarks smoke tests: each script at its ``--tiny`` size, in a subprocess.

Each must write JSON with machine info and per-row ``robot``, ``dof`` and its named figures,
and the figures must hold what they claim (issue 29: the keys alone proved nothing): the
identities between a row's own columns (a ratio is its quotient, a rate its count over its
time, percentiles in order, the resolution 2 pi / counts), physical bounds (the plant's
integration error, times and memory that cannot be negative). No timing is asserted against a
target (the fast paths themselves are checked in test_fast_paths.py).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"

FIGURES = {
    "step": ("median_us", "p95_us", "p99_us", "floor_us", "torque_path", "jdot_pinv"),
    "scaling": ("n", "median_us", "pinocchio_us", "numpy_us", "python_us"),
    "simulate": ("wall_s", "rtf", "plant_error_rad", "T_ms", "mode"),
    "memory": ("peak_rss_mb", "log_every", "samples_logged"),
    "estimators": ("contour_error_rms_mm", "field_error_rms", "torque_chatter", "diverged",
                   "T_ms", "counts", "estimator"),
    "robustness": ("kind", "size", "status", "contour_error_rms_mm", "contour_ratio"),
    "realtime": ("T_us", "compute_p99_us", "overruns", "jitter_p99_us", "load_start"),
    "learned": ("shape", "rmse_mm_s", "rmse_base_mm_s", "dtw_mm", "dtw_base_mm",
                "grid_success", "grid_success_base", "fit_s", "matches_shipped"),
    "coldstart": ("case", "cache", "process_s", "first_step_s"),
    "startup": ("case", "tree", "median_s", "min_s", "ratio_to_python", "ratio_to_imports"),
    "frontdoor": ("case", "median_s", "min_s", "saved_s", "runs"),
}
MACHINE = ("cpu", "cores", "python", "numpy", "pinocchio", "date")


def _ordered(*xs: float) -> bool:
    """Non-decreasing (percentiles, min <= median, part <= whole), rounding allowed."""
    return all(a <= b * (1 + 1e-9) + 1e-12 for a, b in zip(xs, xs[1:], strict=False))


def _check_values(name: str, data: dict) -> None:
    """The value checks of one benchmark's tiny JSON (module docstring)."""
    approx = pytest.approx
    for r in data["rows"]:
        if name in ("step", "scaling"):
            assert 0 < r["median_us"] and _ordered(r["median_us"], r["p95_us"], r["p99_us"]), r
            if name == "scaling":
                assert r["n"] == r["dof"]
                assert r["pinocchio_share"] == approx(r["pinocchio_us"] / r["median_us"])
            else:
                assert r["ratio"] == approx(r["median_us"] / r["floor_us"])
        elif name == "simulate":
            assert r["rtf"] == approx(r["duration_s"] / r["wall_s"], rel=1e-6)
            assert _ordered(r["loop_s"], r["wall_s"])
            if r["plant_error_rad"] is not None:  # against a 10x finer plant step [rad]
                assert 0 <= r["plant_error_rad"] < 1e-6
        elif name == "memory":
            assert r["samples_logged"] >= 1 and r["diverged"] is False
            assert _ordered(r["rss_before_mb"], r["peak_rss_mb"])
            assert r["peak_minus_before_mb"] == approx(r["peak_rss_mb"] - r["rss_before_mb"])
        elif name == "estimators":
            assert r["contour_error_rms_mm"] == approx(1e3 * r["contour_error_rms"])
            counts = r["counts"]
            if isinstance(counts, str) and counts.startswith("2^"):
                assert r["resolution_rad"] == approx(2 * math.pi / 2 ** int(counts[2:]))
            if not r["diverged"]:
                assert r["contour_error_rms"] >= 0 and r["field_error_rms"] >= 0
                assert max(r["torque_chatter_joints"]) == approx(r["torque_chatter"])
        elif name == "realtime":
            # the clock's ticks over the run; a sample per tick at most (late ones are lost)
            assert r["ticks"] == approx(r["seconds"] * 1e6 / r["T_us"], abs=1)
            assert 0 < r["samples"] <= r["ticks"] and r["ticks_lost"] >= 0
            assert r["p99_over_T"] == approx(r["compute_p99_us"] / r["T_us"])
            assert _ordered(r["compute_p50_us"], r["compute_p99_us"], r["compute_max_us"])
            assert r["overruns"] >= 0 and _ordered(0, r["jitter_p99_us"], r["jitter_max_us"])
        elif name == "learned":
            assert r["matches_shipped"] is True
            assert 0 <= r["grid_success"] <= 1 and 0 <= r["grid_success_base"] <= 1
            assert r["rmse_mm_s"] >= 0 and r["dtw_mm"] >= 0
        elif name == "coldstart":
            assert _ordered(0, r["first_step_s"], r["process_s"])
        elif name in ("startup", "frontdoor"):
            assert _ordered(0, r["min_s"], r["median_s"]) and r["runs"] >= 1
    if name == "robustness":  # each ratio is the row's error over its robot's exact-model row
        nominal = {r["robot"]: r for r in data["rows"] if r["nominal"]}
        for r in data["rows"]:
            if r["status"] == "ok" and r["robot"] in nominal:
                want = r["contour_error_rms_mm"] / nominal[r["robot"]]["contour_error_rms_mm"]
                assert r["contour_ratio"] == approx(want, rel=1e-6)


def run_script(name: str, *extra: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(BENCH / f"bench_{name}.py"), "--tiny", *extra]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)


@pytest.mark.parametrize("name", list(FIGURES))
def test_benchmark_script_tiny_writes_its_json(name, tmp_path):
    out = tmp_path / f"{name}.json"
    extra = ["--png", str(tmp_path / "est.png")] if name in ("estimators", "robustness") else []
    if name == "scaling":  # --compare against a saved row: old, new and ratio are printed
        old = {"rows": [{"n": 2, "path": "compiled", "median_us": 1.0}]}
        (tmp_path / "old.json").write_text(json.dumps(old))
        extra = ["--compare", str(tmp_path / "old.json")]
    proc = run_script(name, "--json", str(out), *extra)
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["benchmark"] == name and data["tiny"] is True
    for key in MACHINE:
        assert key in data["machine"], key
    assert data["rows"], "no rows"
    for row in data["rows"]:
        for key in (() if name == "learned" else ("robot", "dof")) + FIGURES[name]:
            assert key in row, (name, key)
    assert "| " in proc.stdout  # the table was printed
    _check_values(name, data)
    if name in ("estimators", "robustness"):
        assert (tmp_path / "est.png").stat().st_size > 10_000
    if name == "robustness":  # the exact-model cell is the reference of every ratio
        nominal = [r for r in data["rows"] if r["nominal"]]
        assert nominal and all(r["contour_ratio"] == 1.0 for r in nominal)
        assert data["findings"]
        ways = {r["way"] for r in data["drives"]}  # issue 28: the drives study
        assert {"reference", "model", "identified", "identified, no compensation"} <= ways
    if name == "scaling":
        assert "median_us old" in proc.stdout and "median_us ratio" in proc.stdout
    if name == "startup":  # both commands, against references measured in the same run
        by_case = {r["case"]: r for r in data["rows"]}
        assert {"pvfc --help", "pvfc validate"} <= set(by_case)
        assert by_case["python -c pass"]["ratio_to_python"] == 1.0
        assert by_case["import numpy, pinocchio"]["ratio_to_imports"] == 1.0


def test_compare_table_matches_rows_on_keys():
    sys.path.insert(0, str(BENCH))
    import _common as C

    old = [{"robot": "a", "t": 2.0}, {"robot": "b", "t": 4.0}]
    new = [{"robot": "b", "t": 2.0}, {"robot": "c", "t": 1.0}]
    text = C.compare_table(old, new, ["robot"], ["robot", "t"])
    lines = text.splitlines()
    assert lines[0] == "| robot | t old | t new | t ratio |"
    assert lines[2] == "| b | 4 | 2 | 0.5 |"
    assert lines[3] == "| c | - | 1 | - |"  # no old row: no ratio


def test_run_all_regenerates_results(tmp_path):
    out = tmp_path / "RESULTS.md"
    cmd = [sys.executable, str(BENCH / "run_all.py"), "--tiny", "--only", "scaling",
           "--results", str(tmp_path), "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = out.read_text()
    for part in ("## Targets", "## Machine", "## Scaling", "not representative"):
        assert part in text, part


def test_estimator_study_tiny_runs_its_protocol(tmp_path):
    """bench_estimator_study.py --tiny: tuning, test grid, held-back tau, Pareto plot, micro."""
    out = tmp_path / "study.json"
    proc = run_script("estimator_study", "--json", str(out), "--png", str(tmp_path / "p.png"),
                      "--workers", "2")
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["benchmark"] == "estimator_study" and data["tiny"] is True
    kinds = {r["estimator"] for r in data["rows"]}
    assert {"filter", "kalman", "levant", "least_squares", "high_gain",
            "adaptive_window"} <= kinds
    # the tuning picked, per estimator, the variant of lowest J on the tuning scenario
    lev = [r for r in data["tuning_rows"] if r["estimator"] == "levant"]
    best = min(lev, key=lambda r: r["J"])
    assert data["tuned"]["paper"]["levant"]["params"] == best["params"]
    for cell in data["cells"]:
        for key in ("contour_mm", "chatter", "velocity_error_rms", "lag_ms", "field_error_rms"):
            assert key in cell
    # at the tiny size (60 ms runs) every contour error is the start's offset: all pairs may be
    # ties (tau-b undefined, NaN); otherwise tau is a correlation
    tau = data["held_back"][0]["kendall_tau_b"]
    assert math.isnan(tau) or -1.0 <= tau <= 1.0
    assert set(data["held_back"][0]["contour_mm_held_back"]) == kinds
    assert {m["n"] for m in data["micro"]} == {2, 7}
    assert (tmp_path / "p.png").stat().st_size > 10_000
    assert data["findings"][0].startswith("Findings of the study run on ")


def test_kendall_tau_b_with_relative_ties():
    sys.path.insert(0, str(BENCH))
    import bench_estimator_study as S

    assert S.kendall_tau_b([1, 2, 3, 4], [10, 20, 30, 40]) == 1.0
    assert S.kendall_tau_b([1, 2, 3, 4], [40, 30, 20, 10]) == -1.0
    # 1.0 and 1.05 are within 10 %: a tie in the first list, so the pair counts for neither
    tau = S.kendall_tau_b([1.0, 1.05, 3.0], [1.0, 2.0, 3.0])
    assert tau == pytest.approx(2 / math.sqrt(2 * 3))
    assert S.nearest_grid(8e-4, 12000) == (1e-3, 16384)


def test_estimator_defaults_study_tiny_runs_its_protocol(tmp_path):
    """bench_estimator_study.py --defaults --tiny (issue 26): every position-only estimator at
    its derived defaults, the recommendation per condition, the held-back tau; RESULTS.md's
    section renders from its JSON."""
    out = tmp_path / "defaults.json"
    proc = run_script("estimator_study", "--defaults", "--json", str(out), "--workers", "1")
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["benchmark"] == "estimator_defaults" and data["tiny"] is True
    sys.path.insert(0, str(BENCH))
    import bench_estimator_study as S
    import run_all

    assert {c["estimator"] for c in data["cells"]} == set(S.DEFAULT_KINDS)
    assert len(data["recommended"]) == len(data["rows"]) == 1
    (h,) = data["held_back"]
    assert math.isnan(h["kendall_tau_b"]) or -1.0 <= h["kendall_tau_b"] <= 1.0
    assert set(h["contour_mm_held_back"]) == set(S.DEFAULT_KINDS)
    assert "bandwidth omega" in data["rule"]
    text = "\n".join(run_all.estimator_defaults_section(data))
    assert "derived defaults" in text and h["condition"] in text
    # the nearest grid condition of a held-back one, and the generated table
    # (log distances: T 0.22 to 0.5 ms vs 0.47 to 0.25 ms; counts 0.49 to 2^14 vs 0.89 to 2^12)
    near = S.nearest_cell({"T": 4e-4, "counts": 10000, "noise_counts": 1}, S.WIDE_PERIODS,
                          S.WIDE_COUNTS, S.WIDE_NOISE)
    assert near == {"T": 5e-4, "counts": 2**14, "noise_counts": 1}
    table = S.recommendation_table([{"T_ms": 1.0, "counts": "2^12", "noise_counts": 0,
                                     "recommended": "kalman", "contour_mm": 0.2}])
    assert table[2] == "| 1 ms | kalman (0.2 mm) |"


def test_hardware_section_renders_from_its_json():
    """RESULTS.md's section of bench_hardware.py (issue 27): its rows, the first-cycle target
    with its figure, and the machine's load average, from the saved full-size JSON."""
    sys.path.insert(0, str(BENCH))
    import run_all

    assert "hardware" in run_all.NAMES and "hardware" in run_all.OPTIONAL
    data = json.loads((BENCH / "results" / "hardware.json").read_text())
    text = "\n".join(run_all.hardware_section(data))
    (target,) = data["targets"]
    assert target["target"].startswith("first cycle's compute time / median")
    assert f"**{run_all.f(target['measured'])}**" in text
    assert str(data["machine"]["load_average_start"]) in text
    assert sum(line.startswith("| pvfc |") for line in text.splitlines()) == len(
        [r for r in data["rows"] if r["loop"] == "pvfc"])

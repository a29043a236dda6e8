"""Benchmarks smoke tests: each script at its ``--tiny`` size, in a subprocess.

Each must write JSON with machine info and per-row ``robot``, ``dof`` and its named figures.
No timing is asserted (the fast paths themselves are checked in test_fast_paths.py).
"""

from __future__ import annotations

import json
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
    "coldstart": ("case", "cache", "process_s", "first_step_s"),
}
MACHINE = ("cpu", "cores", "python", "numpy", "pinocchio", "date")


def run_script(name: str, *extra: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(BENCH / f"bench_{name}.py"), "--tiny", *extra]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)


@pytest.mark.parametrize("name", list(FIGURES))
def test_benchmark_script_tiny_writes_its_json(name, tmp_path):
    out = tmp_path / f"{name}.json"
    extra = ["--png", str(tmp_path / "est.png")] if name == "estimators" else []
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
        for key in ("robot", "dof", *FIGURES[name]):
            assert key in row, (name, key)
    assert "| " in proc.stdout  # the table was printed
    if name == "estimators":
        assert (tmp_path / "est.png").stat().st_size > 10_000
    if name == "scaling":
        assert "median_us old" in proc.stdout and "median_us ratio" in proc.stdout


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

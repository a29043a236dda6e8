"""Issue 29: the mutation benchmark's list stays valid, and its --tiny run catches its mutants."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
sys.path.insert(0, str(BENCH))
import bench_mutation as B  # noqa: E402


def test_every_listed_mutant_applies_to_the_current_tree_exactly_once():
    """Each original text occurs once in its file (a stale list fails here, not silently), the
    review's 10 survivors are all listed, and every module has its tests."""
    mutants = B.load_mutants()
    assert sum(m["survivor"] for m in mutants) == 10
    assert len(mutants) >= 39
    modules = {m["module"] for m in mutants}
    assert {"kalman", "adaptive_window", "velocity_limit", "verdict", "auto"} <= modules
    assert any(m["kernel"] for m in mutants)  # the core law's compiled terms are in the list


def test_a_stale_or_ambiguous_mutant_is_refused(tmp_path):
    (tmp_path / "pvfc").mkdir()
    (tmp_path / "pvfc" / "a.py").write_text("x = 1\nx = 1\ny = 2\n")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_a.py").write_text("")
    for text, match in (("x = 1", "occurs 2 times"), ("z = 3", "occurs 0 times")):
        lst = tmp_path / "m.yaml"
        lst.write_text(json.dumps({"mutants": [{
            "id": "m", "module": "a", "file": "pvfc/a.py", "original": text,
            "replacement": "q = 0", "tests": ["tests/test_a.py"]}]}))
        with pytest.raises(B.MutantListError, match=match):
            B.load_mutants(lst, tmp_path)


def test_tiny_run_catches_its_mutants_on_a_copy_and_leaves_the_tree_alone(tmp_path):
    """--tiny: two velocity-limit mutants (the review's pass_ratio survivor and the ceiling)
    against tests/test_oracles_limits.py, after the unmutated baseline passed. The worktree's
    source is untouched (the conftest's tree check also holds)."""
    src = (ROOT / "pvfc" / "limits" / "velocity_limit.py").read_bytes()
    out = tmp_path / "mutation.json"
    proc = subprocess.run([sys.executable, str(BENCH / "bench_mutation.py"), "--tiny",
                           "--json", str(out)], capture_output=True, text=True, cwd=ROOT,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    d = json.loads(out.read_text())
    assert d["benchmark"] == "mutation" and d["tiny"] is True
    assert [b["passed"] for b in d["baselines"]] == [True]
    assert {r["id"]: r["status"] for r in d["rows"]} == {"vlimit-pass-ratio": "caught",
                                                         "vlimit-ceiling": "caught"}
    for r in d["rows"]:
        assert r["caught_by"].startswith("tests/test_oracles_limits.py::"), r
    assert d["summary"]["caught"] == 2 and d["summary"]["survived"] == 0
    assert d["per_module"] == [{"module": "velocity_limit", "mutants": 2, "caught": 2,
                                "survived": 0, "equivalent": 0,
                                "seconds": d["per_module"][0]["seconds"]}]
    assert (ROOT / "pvfc" / "limits" / "velocity_limit.py").read_bytes() == src
    text = "\n".join(B.report_section(d))
    assert "Caught **2**, survived **0**" in text and "vlimit-pass-ratio" in text

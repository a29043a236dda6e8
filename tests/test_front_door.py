"""``./run`` calls pip only when the installed copy is not current (the install stamp, issue 30).

The script runs on a small stand-in checkout (a git repository with ``pyproject.toml``,
``constraints.txt`` and a ``pvfc/`` folder) with a stand-in environment whose ``python`` records
each call in a log instead of installing anything, and whose ``pvfc`` / ``mkdocs`` do nothing.
The oracle is that log: which calls reached pip.
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FAKE_PYTHON = """#!/usr/bin/env bash
echo "$*" >> "$(dirname "$0")/../calls.log"
if [ "${1:-} ${2:-}" = "-m pip" ] && [ -n "${FAKE_PIP_FAILS:-}" ]; then exit 1; fi
exit 0
"""


def _executable(path: Path, text: str) -> None:
    path.write_text(text)
    path.chmod(path.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)


@pytest.fixture
def checkout(tmp_path):
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    repo = tmp_path / "clone"
    (repo / "pvfc").mkdir(parents=True)
    (repo / "fields").mkdir()
    (repo / "docs").mkdir()
    shutil.copy(ROOT / "run", repo / "run")
    (repo / "pyproject.toml").write_text('[project]\nname = "pvfc"\n')
    (repo / "constraints.txt").write_text("numpy==2.4.6\n")
    (repo / "pvfc" / "__init__.py").write_text("x = 1\n")
    (repo / "fields" / "a.yaml").write_text("name: a\n")
    (repo / "README.md").write_text("# pvfc\n")
    (repo / "docs" / "index.md").write_text("# docs\n")
    (repo / ".gitignore").write_text(".venv/\nout/\n")
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "add", "-A"], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "init"], check=True)
    venv = repo / ".venv"
    (venv / "bin").mkdir(parents=True)
    _executable(venv / "bin" / "python", FAKE_PYTHON)
    for tool in ("pvfc", "mkdocs"):
        _executable(venv / "bin" / tool, "#!/usr/bin/env bash\nexit 0\n")
    return repo


def run(repo: Path, *args: str, **env: str) -> list[str]:
    """Run ``./run ARGS`` in the stand-in; return the pip calls it made."""
    log = repo / ".venv" / "calls.log"
    log.write_text("")
    full = {k: v for k, v in os.environ.items() if not k.startswith("PVFC_")}
    full.update(env)
    proc = subprocess.run(["bash", str(repo / "run"), *args], cwd=repo, env=full,
                          capture_output=True, text=True, timeout=60)
    if not env.get("FAKE_PIP_FAILS"):
        assert proc.returncode == 0, proc.stderr
    return [c for c in log.read_text().splitlines() if c.startswith("-m pip install")]


def test_second_call_skips_pip_and_edits_reinstall(checkout):
    repo = checkout
    assert len(run(repo, "pvfc", "--help")) == 1  # first call: installs
    assert run(repo, "pvfc", "--help") == []  # current: no pip
    assert run(repo) == []  # the example command shares the base install
    # an edited (unstaged) source file reinstalls, once
    (repo / "pvfc" / "__init__.py").write_text("x = 2\n")
    assert len(run(repo, "pvfc")) == 1
    assert run(repo, "pvfc") == []
    # a new, untracked source file too
    (repo / "pvfc" / "extra.py").write_text("y = 1\n")
    assert len(run(repo, "pvfc")) == 1
    # a deleted one too
    (repo / "pvfc" / "extra.py").unlink()
    assert len(run(repo, "pvfc")) == 1
    # the docs, the tests and the outputs are not what the wheel holds: no reinstall
    (repo / "docs" / "index.md").write_text("# edited\n")
    (repo / "out").mkdir()
    (repo / "out" / "summary.json").write_text("{}")
    assert run(repo, "pvfc") == []
    # the packaging files do
    (repo / "constraints.txt").write_text("numpy==2.4.5\n")
    assert len(run(repo, "pvfc")) == 1
    (repo / "pyproject.toml").write_text('[project]\nname = "pvfc"\nversion = "2"\n')
    assert len(run(repo, "pvfc")) == 1
    # so does another constraints file, or none
    assert len(run(repo, "pvfc", PVFC_CONSTRAINTS="")) == 1
    assert len(run(repo, "pvfc")) == 1
    assert run(repo, "pvfc", PVFC_REINSTALL="1") != []  # forced


def test_extras_have_their_own_stamp(checkout):
    repo = checkout
    calls = run(repo, "docs")
    assert len(calls) == 1 and calls[0].endswith("[docs]")
    assert run(repo, "docs") == []
    assert run(repo, "pvfc") == []  # [docs] brought the base install
    calls = run(repo, "tests", "-x")
    assert len(calls) == 1 and calls[0].endswith("[test,franka]")  # (hardware tests: issue 27)
    assert run(repo, "tests", "-x") == [] and run(repo, "docs") == []  # both current
    (repo / "pvfc" / "__init__.py").write_text("x = 3\n")
    assert len(run(repo, "tests")) == 1
    assert len(run(repo, "docs")) == 1  # the docs stamp was of the old sources


def test_failed_install_leaves_no_stamp(checkout):
    repo = checkout
    assert len(run(repo, "pvfc")) == 1
    (repo / "pvfc" / "__init__.py").write_text("x = 4\n")
    assert len(run(repo, "pvfc", FAKE_PIP_FAILS="1")) == 1
    assert len(run(repo, "pvfc")) == 1  # the failed install is tried again
    assert run(repo, "pvfc") == []


def test_stamp_outside_a_git_checkout(checkout):
    repo = checkout
    shutil.rmtree(repo / ".git")  # an unpacked archive
    first = subprocess.run(["bash", "run", "stamp"], cwd=repo, capture_output=True,
                           text=True, check=True).stdout.strip()
    assert len(first) == 64
    assert len(run(repo, "pvfc")) == 1
    assert run(repo, "pvfc") == []
    (repo / "pvfc" / "__init__.py").write_text("x = 5\n")
    assert len(run(repo, "pvfc")) == 1
    second = subprocess.run(["bash", "run", "stamp"], cwd=repo, capture_output=True,
                            text=True, check=True).stdout.strip()
    assert second != first


# ------------------------------------------------------------------------------------------
# the first compile says so; the wall time excludes the start-up (issue 30)
# ------------------------------------------------------------------------------------------
class _FakeDispatcher:
    """What :func:`pvfc.kernels._numba.entry` uses of a numba dispatcher."""

    __name__ = "resolve"

    def __init__(self, index_path: Path):
        self.overloads: dict = {}
        self.compiled: list = []

        class _File:
            _index_path = str(index_path)

        class _Cache:
            _cache_file = _File()

        self._cache = _Cache()

    @staticmethod
    def typeof_pyval(value):
        return type(value).__name__

    def compile(self, sig):
        self.compiled.append(sig)
        self.overloads[sig] = "overload"
        return "overload"


def test_first_compile_is_announced_with_progress(tmp_path, monkeypatch):
    from pvfc.kernels import _numba

    lines: list[tuple[str, str]] = []
    monkeypatch.setattr(_numba, "_reporter", lambda text, end: lines.append((text, end)))
    monkeypatch.setattr(_numba, "_compiled_here", 0)
    cold = _FakeDispatcher(tmp_path / "absent.nbi")  # no index in the cache: a compile
    assert _numba.entry(cold, 1.0, 2) == "overload" and cold.compiled == [("float", "int")]
    text = "".join(t + e for t, e in lines)
    assert re.search(r"compiling kernels \(once, ~\d+ s", text), text
    assert re.search(r"\[1\] resolve \.\.\. \d+\.\d s\n", text), text
    # a second kernel: one more progress line, no second announcement
    other = _FakeDispatcher(tmp_path / "absent2.nbi")
    other.__name__ = "torque"
    _numba.entry(other, 1.0)
    text = "".join(t + e for t, e in lines)
    assert text.count("compiling kernels") == 1 and "[2] torque ..." in text
    # cached on disk (its index exists), or already in memory: silent
    lines.clear()
    (tmp_path / "there.nbi").write_text("")
    _numba.entry(_FakeDispatcher(tmp_path / "there.nbi"), 1.0)
    _numba.entry(cold, 3.0, 4)
    assert lines == []
    # silenced
    monkeypatch.setattr(_numba, "_reporter", None)
    _numba.entry(_FakeDispatcher(tmp_path / "absent3.nbi"), 1.0)
    assert lines == []


def test_cache_probe_matches_numba():
    # _cached reads numba's private cache attributes: fail loudly when a numba release moves
    # them (the notice would go silent, not wrong).
    from pvfc import kernels

    if not kernels.jit_enabled():
        pytest.skip("PVFC_NO_JIT: no numba")
    from pvfc.kernels import _lawk

    index = Path(_lawk.resolve._cache._cache_file._index_path)
    assert index.suffix == ".nbi"
    assert index.is_relative_to(kernels.kernel_cache_dir())


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_wall_time_excludes_the_start_up(mode):
    import time

    from pvfc.config import load_scenario
    from pvfc.runner import run as run_scenario

    scn = load_scenario(str(ROOT / "fields" / "paper_circle.yaml"),
                        [f"simulation.mode={mode}", "simulation.duration=0.05",
                         "output.plots=false", "output.animation=false"])
    t0 = time.perf_counter()
    outcome = run_scenario(scn)
    total = time.perf_counter() - t0
    m = outcome.result.metrics
    assert m.startup_time is not None and m.startup_time > 0
    # the loop's clock and the start-up do not overlap, and both fit in the call
    assert m.wall_time > 0 and m.startup_time + m.wall_time <= total + 1e-6
    assert outcome.summary["startup_time"] == m.startup_time  # summary.json reports it
    assert m.real_time_factor == pytest.approx(0.05 / m.wall_time, rel=1e-9)

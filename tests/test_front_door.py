"""``./run`` calls pip only when the installed copy is not current (the install stamp, issue 30).

The script runs on a small stand-in checkout (a git repository with ``pyproject.toml``,
``constraints.txt`` and a ``pvfc/`` folder) with a stand-in environment whose ``python`` records
each call in a log instead of installing anything, and whose ``pvfc`` / ``mkdocs`` do nothing.
The oracle is that log: which calls reached pip.
"""

from __future__ import annotations

import os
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
    assert len(calls) == 1 and calls[0].endswith("[test]")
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

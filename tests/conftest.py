"""Shared fixtures: robots are loaded once per session (loading a URDF takes ~0.1-1 s).

Also: the suite checks that it leaves the repository tree as it found it (every file and
folder, ignored ones included, minus the caches of :data:`TREE_ALLOW`), and Hypothesis keeps
its files in the system's temporary folder.
"""

from __future__ import annotations

import functools
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

# Hypothesis's storage folder (example database, caches): never the working tree
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY",
                      os.path.join(tempfile.gettempdir(), "pvfc-hypothesis"))

REPO = Path(__file__).resolve().parent.parent
#: names of folders the tree check ignores, wherever they are (caches and environments)
TREE_ALLOW = ("__pycache__", ".pytest_cache", ".ruff_cache", ".mypy_cache", ".git")
#: prefixes and suffixes of folders at the top of the repository that the check ignores
TREE_ALLOW_TOP = (".venv", "build", ".eggs")
TREE_ALLOW_SUFFIX = (".egg-info",)


def tree_snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder under ``root`` (hidden and git-ignored ones included) with its
    size and modification time, minus the allowed caches."""
    snap: dict[str, tuple[int, int]] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        rel_dir = os.path.relpath(dirpath, root)
        top = rel_dir == "."
        dirnames[:] = [
            d for d in dirnames
            if d not in TREE_ALLOW and not d.endswith(TREE_ALLOW_SUFFIX)
            and not (top and d.startswith(TREE_ALLOW_TOP))
        ]
        for name in dirnames + filenames:
            if name.endswith(".pyc"):
                continue
            path = os.path.join(dirpath, name)
            try:
                st = os.lstat(path)
            except OSError:
                continue
            rel = os.path.normpath(os.path.join(rel_dir, name))
            snap[rel] = (st.st_size if not os.path.isdir(path) else -1, st.st_mtime_ns)
    return snap


def tree_changes(before: dict, after: dict) -> list[str]:
    """Paths added, removed or changed between two snapshots."""
    keys = sorted(set(before) | set(after))
    return [("+ " if k not in before else "- " if k not in after else "~ ") + k
            for k in keys if before.get(k) != after.get(k)
            and not (k in before and k in after and before[k][0] == after[k][0] == -1)]


def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the controller (or a run without xdist)
        config._pvfc_tree = tree_snapshot(REPO)


def pytest_sessionfinish(session, exitstatus):
    before = getattr(session.config, "_pvfc_tree", None)
    if before is None:
        return
    changes = tree_changes(before, tree_snapshot(REPO))
    if changes:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        lines = [f"the test suite changed the repository tree ({len(changes)} paths; tests "
                 "must write only into their temporary folder):", *changes[:30]]
        for line in lines:
            if reporter is not None:
                reporter.write_line(line, red=True)
            else:  # pragma: no cover
                print(line)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED

CATALOG_ARMS = ("paper_2link", "double_pendulum", "panda", "ur5", "xarm7", "z1", "kinova", "so101")


@functools.cache
def robot(name: str, task: str | None = None):
    """A catalog robot (cached: Robot objects are immutable)."""
    from pvfc.robot import load_robot

    return load_robot(name, task=task)


class LinearField:
    """A minimal field for tests on any task: v = B (p - p0) (+ a constant angular part).

    Its Jacobian is constant, so the controller's omega_d*' can be checked exactly; it has the
    attributes of the Field contract that the controller reads.
    """

    type_name = "linear_test"
    kind = "position"

    def __init__(self, m: int, ny: int, seed: int = 0, p0=None) -> None:
        rng = np.random.default_rng(seed)
        self.dim, self.ny = m, ny
        self.npos = m if ny == m else 3
        self.B = rng.normal(size=(m, self.npos)) * 0.5
        self.c = rng.normal(size=m) * 0.05
        self.p0 = np.zeros(self.npos) if p0 is None else np.asarray(p0, float)
        self.Jv = np.zeros((m, m))
        self.Jv[:, : self.npos] = self.B
        self.nominal_speed, self.size = 0.1, 0.1

    def velocity(self, y):
        return self.B @ (np.asarray(y)[: self.npos] - self.p0) + self.c

    def jacobian(self, y):
        return self.Jv

    def velocity_and_jacobian(self, y):
        return self.velocity(y), self.Jv

    def distance(self, y):
        return float(np.linalg.norm(np.asarray(y)[: self.npos] - self.p0))


@pytest.fixture(scope="session")
def paper_robot():
    return robot("paper_2link")

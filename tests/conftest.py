"""Shared fixtures: robots are loaded once per session (loading a URDF takes ~0.1-1 s)."""

from __future__ import annotations

import functools
import os
import tempfile

import numpy as np
import pytest

# Hypothesis keeps its example database and constants cache under the system's temporary
# folder, never in the working tree (docs/CONTRACTS.md "Tests"); read lazily by Hypothesis.
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY",
                      os.path.join(tempfile.gettempdir(), "pvfc-hypothesis"))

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

"""Every script in examples/ runs (shortened, without sleeping), so none of them rots.

One script per use (issue 30): a library loop you own with a measured dt, a sweep from
Python, your own URDF. Each is run in this process (the source tree on the path) with
``--duration 0.3`` and what it prints is checked.
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))
#: what each example must print with --duration 0.3
EXPECTED = {
    "driver_loop.py": ("ran 300 periods", "finished=False", "measured dt: 1 .. 1 ms"),
    "sweep_from_python.py": ("ran 3 runs of 0.3 s", "contour error RMS [mm]"),
    "own_urdf.py": ("planar3: 3 joints shoulder, elbow, wrist", "chosen Kv (auto)",
                    "chosen field_center (auto)", "ran 301 samples"),
}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs_shortened(path, monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("PVFC_EXAMPLE_FAST", "1")
    monkeypatch.chdir(tmp_path)  # an example writes nothing where it is run
    monkeypatch.setattr(sys, "argv", [str(path), "--duration", "0.3"])
    with pytest.raises(SystemExit) as exc:
        runpy.run_path(str(path), run_name="__main__")
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for text in EXPECTED[path.name]:
        assert text in out, (path.name, text, out)
    assert list(tmp_path.iterdir()) == []


def test_every_example_is_checked():
    assert sorted(p.name for p in EXAMPLES) == sorted(EXPECTED)

"""Every script in examples/ runs (shortened, without sleeping), so none of them rots."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs_shortened(path, monkeypatch, capsys):
    monkeypatch.setenv("PVFC_EXAMPLE_FAST", "1")
    monkeypatch.setattr(sys, "argv", [str(path), "--duration", "0.3"])
    with pytest.raises(SystemExit) as exc:
        runpy.run_path(str(path), run_name="__main__")
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "ran 300 periods" in out and "finished=False" in out


def test_examples_exist():
    assert any(p.name == "driver_loop.py" for p in EXAMPLES)

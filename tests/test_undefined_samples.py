"""The run verdict (docs/CONTRACTS.md): undefined field samples are counted, and ``pvfc run``
exits 3 (outputs written, the reasons on the last stderr line) when the verdict fails."""

from __future__ import annotations

import json
import sys
import textwrap

import pytest

from pvfc import cli
from pvfc.runner import UNDEFINED_LIMIT, verdict

FIELD_MODULE = '''
import numpy as np
from pvfc.fields.examples import vortex, vortex_distance


def distance(y, **params):
    """The vortex's distance, undefined (raises) above the line y2 = {cut} m."""
    if y[1] > {cut}:
        raise ValueError("undefined up there")
    return vortex_distance(y, **params)
'''


def _scenario(tmp_path, cut: float) -> list[str]:
    mod = tmp_path / "halfdefined.py"
    mod.write_text(textwrap.dedent(FIELD_MODULE.format(cut=cut)))
    return ["fields/python_field.yaml", "--set", "field.distance=halfdefined:distance",
            "--set", "simulation.duration=0.4", "--set", "simulation.check_reach=false",
            "--set", "output.plots=false", "--set", "output.animation=false",
            "--out", str(tmp_path / "out"), "--quiet"]


@pytest.fixture
def importable(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    yield
    sys.modules.pop("halfdefined", None)


def test_undefined_samples_fail_the_verdict_with_exit_3(tmp_path, importable, capsys):
    # the tip starts at (0.259, -0.090) m and circles the centre (0.26, 0) m counter-clockwise
    # at 0.2 m/s: it passes y2 = -0.06 m after ~0.15 s, so the field's distance is undefined
    # at a good part of the 0.4 s
    code = cli.main(["run", *_scenario(tmp_path, -0.06), "--allow-python"])
    err = capsys.readouterr().err.strip().splitlines()
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    samples = summary["simulation"]["samples"]
    assert summary["diverged"] is False
    assert 0.2 * samples < summary["undefined_samples"] < 0.8 * samples
    assert summary["verdict"]["passed"] is False
    assert code == 3
    assert "undefined" in err[-1] and f"{summary['undefined_samples']} of {samples}" in err[-1]
    assert (tmp_path / "out" / "trajectory.csv").is_file()  # outputs written


def test_a_field_defined_everywhere_passes(tmp_path, importable, capsys):
    # 2 s: long enough for the convergence verdict too (0.5 s window, half the duration)
    code = cli.main(["run", *_scenario(tmp_path, 10.0), "--set", "simulation.duration=2.0",
                     "--allow-python"])
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["undefined_samples"] == 0
    assert summary["verdict"] == {"passed": True, "reasons": []}
    assert code == 0, capsys.readouterr().err


@pytest.mark.parametrize("undefined, passed", [(0, True), (10, True), (11, False)])
def test_the_limit_is_one_percent_of_the_samples(undefined, passed):
    assert UNDEFINED_LIMIT == 0.01
    summary = {"diverged": False, "converged": True, "undefined_samples": undefined,
               "simulation": {"samples": 1000}}
    v = verdict(summary)
    assert v["passed"] is passed
    assert len(v["reasons"]) == (0 if passed else 1)
    if not passed:
        assert "11 of 1000" in v["reasons"][0] and "1 %" in v["reasons"][0]

"""The scenario library in ``fields/``: every file is documented, validates and runs.

Each bundled scenario (``pvfc.config.bundled_scenarios()``) is validated with ``pvfc validate``
and run, shortened to 0.3 s, with ``pvfc run`` (in process, through :func:`pvfc.cli.main`),
so that no scenario rots. The library must also cover every registered field type.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from pvfc.cli import main
from pvfc.config import bundled_scenarios, load_scenario

SCENARIOS = bundled_scenarios()
IDS = [p.stem for p in SCENARIOS]

#: the shortened run: long enough for every scenario's field error to fall (they converge in
#: 0.06-0.35 s), short enough to keep the whole file quick; no plots, no animation, no CSV
SHORT = [
    "simulation.duration=0.3", "output.plots=false", "output.animation=false", "output.csv=false",
]


def raw(path: Path) -> dict[str, Any]:
    """The scenario file as plain YAML (before defaults are filled in)."""
    return yaml.safe_load(path.read_text())


def field_types_used(spec: Any) -> Iterator[str]:
    """Every ``type`` in a field mapping, nested ones included (sum, scale, pose)."""
    if isinstance(spec, Mapping):
        if "type" in spec:
            yield str(spec["type"])
        for value in spec.values():
            yield from field_types_used(value)
    elif isinstance(spec, list):
        for item in spec:
            yield from field_types_used(item)


def test_the_library_is_found_and_covers_every_field_type():
    from pvfc.fields import field_types

    assert "paper_circle.yaml" in [p.name for p in SCENARIOS]
    used = {t for p in SCENARIOS for t in field_types_used(raw(p)["field"])}
    missing = set(field_types()) - used
    assert not missing, f"no scenario in fields/ uses the field type(s) {sorted(missing)}"


@pytest.mark.parametrize("path", SCENARIOS, ids=IDS)
def test_scenario_is_documented(path: Path):
    """A header comment, a name equal to the file's stem, a description, a stated q0."""
    text = path.read_text()
    header = [ln for ln in text.splitlines() if ln.startswith("#")]
    assert text.startswith("#") and len(header) >= 3, "start with comments saying where the " \
        "numbers come from, the initial configuration and why this region"
    data = raw(path)
    assert data.get("name") == path.stem
    assert data.get("description")
    q0 = data["robot"].get("q0")
    assert q0 is not None, "state the initial configuration robot.q0"
    scn = load_scenario(path)
    assert "q0" in text.split("robot:")[0], "say in the header where q0 puts the robot"
    from pvfc.runner import build

    setup = build(scn)
    assert len(q0) == setup.robot.n


@pytest.mark.parametrize("path", SCENARIOS, ids=IDS)
def test_scenario_validates(path: Path, capsys):
    code = main(["validate", str(path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert out.startswith(f"{path}: ok")


@pytest.mark.parametrize("path", SCENARIOS, ids=IDS)
def test_scenario_runs_shortened(path: Path, tmp_path: Path, capsys):
    args = ["run", str(path), "--out", str(tmp_path), "--quiet"]
    for item in SHORT:
        args += ["--set", item]
    code = main(args)
    _, err = capsys.readouterr()
    # 0.3 s is judged over its last half (auto window, issue 26): a fast scenario converges
    # in it (exit 0), a slower one does not (exit 3, "not converged"); outputs are written
    # either way (tests/test_generality.py and test_arms.py run long enough to pass)
    summary = json.loads((tmp_path / "summary.json").read_text())
    expected = 0 if summary["verdict"]["passed"] else 3
    assert code == expected, err
    assert summary["convergence_window"] == pytest.approx(0.15)
    if expected == 3:
        assert err.strip().splitlines()[-1].startswith("pvfc: verdict failed:")
        assert summary["verdict"]["reasons"]
    else:
        assert summary["converged"] and summary["convergence_time"] <= 0.15
    assert not summary["diverged"]
    assert summary["simulation"]["simulated_time"] == pytest.approx(0.3, abs=1e-9)
    for key in ("field_error_rms", "field_error_initial", "contour_error_rms"):
        assert math.isfinite(summary[key]), key
    # the loop is at work from the first samples: over 0.15-0.3 s the field error is already
    # below its value at t = 0 (every start is at rest, off the curve, where v(y) != 0)
    assert summary["field_error_rms"] < summary["field_error_initial"]


PLANAR = [p for p in SCENARIOS if raw(p)["robot"].get("name") == "paper_2link"]
#: the paper arm's links (Appendix B) [m]; the shoulder is at the origin of the task plane
L1 = L2 = 0.26
#: the band of distances from the shoulder that the 2-D scenarios keep to [m]: elbow angle
#: within ~1.7-2.5 rad, far from the singular 0 and pi (the paper's own circle spans
#: 0.175-0.345 m)
BAND = (0.17, 0.35)


@pytest.mark.parametrize("path", PLANAR, ids=[p.stem for p in PLANAR])
def test_planar_curve_stays_in_the_singularity_free_band(path: Path):
    """The paper arm's curves keep 0.17-0.35 m from the shoulder, sigma_min(J) well above epsilon.

    For a planar 2R arm sigma_min(J) depends only on the elbow angle q2, which the distance d
    from the shoulder fixes (d^2 = l1^2 + l2^2 + 2 l1 l2 cos q2): so sigma_min at every point
    of the curve is exact without solving for q1. It must stay above twice the damping
    threshold epsilon (J^+ undamped there, with a margin), on the curve and at the start.
    """
    from pvfc.runner import build

    setup = build(load_scenario(path))
    robot = setup.robot
    np.testing.assert_allclose(robot.h(np.zeros(2)), [0.0, -(L1 + L2)], atol=1e-12)
    d = np.linalg.norm(setup.field.curve_points(512), axis=1)
    assert BAND[0] <= d.min() and d.max() <= BAND[1], (d.min(), d.max())
    q2 = np.append(np.arccos((d**2 - L1**2 - L2**2) / (2 * L1 * L2)), setup.q0[1])
    sigma = [np.linalg.svd(robot.jacobian(np.array([0.0, a])), compute_uv=False)[-1] for a in q2]
    assert min(sigma) >= 2.0 * setup.scenario.controller.damping.epsilon

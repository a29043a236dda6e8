"""``pvfc inspect`` and the ``--json`` listings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pvfc import auto
from pvfc.cli import main
from pvfc.robot import load_robot


def test_inspect_json_of_a_catalog_arm(capsys):
    assert main(["inspect", "panda", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    r = load_robot("panda")
    assert [j["name"] for j in rep["joints"]] == list(r.joint_names)
    assert rep["joints"][0]["velocity"] == pytest.approx(float(r.velocity_limit[0]))
    assert rep["joints"][0]["lower"] == pytest.approx(float(r.position_lower[0]))
    q0 = np.asarray(rep["q0"]["value"])
    assert rep["q0"]["source"] == "auto"
    np.testing.assert_allclose(rep["ee_position"], r.ee_position(q0), atol=1e-12)
    assert rep["sigma_min"] == pytest.approx(auto.sigma_min(r, q0))
    np.testing.assert_allclose(rep["mass_diagonal"], np.diag(r.mass(q0)))
    np.testing.assert_allclose(rep["gravity"], r.gravity(q0))
    # the documented rule, constants as literals (kappa 25 1/s, inertia floor 0.01; at 1 ms
    # neither K_v T / M <= 0.5 nor mu <= 4/3 binds on the Panda: checked here from M)
    d = np.asarray(rep["mass_diagonal"])
    want = 25.0 * np.maximum(d, 0.01 * d.max())
    assert np.all(1e-3 * want / d <= 0.5)
    assert np.linalg.eigvals(1e-3 * np.linalg.solve(r.mass(q0), np.diag(want))).real.max() < 0.5
    np.testing.assert_allclose(rep["auto_gains"]["Kv"], want, rtol=1e-9)
    w = rep["workspace"]
    assert all(lo < hi for lo, hi in zip(w["min"], w["max"], strict=True))
    assert 0.7 < w["reach"] < 1.3  # the Panda reaches ~0.85 m (+ hand)
    ctr = np.asarray(rep["suggested_placement"]["field"]["center"])
    assert np.linalg.norm(ctr - r.ee_position(q0)) == pytest.approx(
        1.5 * rep["suggested_placement"]["field"]["radius"], rel=1e-3)


def test_inspect_table_of_a_scenario_and_of_a_urdf(capsys):
    assert main(["inspect", "fields/paper_circle.yaml"]) == 0
    out = capsys.readouterr().out
    assert "start posture q0 (scenario)" in out and "sigma_min(J(q0))" in out
    assert "automatic gains (continuous" in out
    assert main(["inspect", "robots/paper_2link.urdf", "--ee-frame", "tip", "--task", "xz"]) == 0
    out = capsys.readouterr().out
    assert "robot paper_2link (urdf)" in out and "suggested field" in out


def test_inspect_of_an_uncontrollable_model_exits_2(tmp_path, capsys):
    from test_verdict import MASSLESS

    urdf = tmp_path / "m.urdf"
    urdf.write_text(MASSLESS)
    assert main(["inspect", str(urdf), "--ee-frame", "tip", "--task", "xz"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no controllable model" in err[0]


def test_robots_and_fields_json(capsys):
    assert main(["robots", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert "panda" in {r["name"] for r in rows}
    assert main(["fields", "--json"]) == 0
    types = json.loads(capsys.readouterr().out)
    assert "circle3d" in types and "radius" in types["circle3d"]["params"]


def test_tune_reports_the_automatic_gains_beside_the_conditions(capsys):
    code = main(["tune", "fields/circle.yaml", "--samples", "20", "--set", "controller.Kv=null",
                 "--set", "controller.A=null"])
    out = capsys.readouterr().out
    assert code == 0
    line = next(ln for ln in out.splitlines() if ln.startswith("Conditions at"))
    assert "(auto)" in line and "25 1/s x M_ii(q0)" in line


def test_inspect_prints_the_friction_margin(capsys):
    """Issue 28: K_v,i / F_c,i beside the friction (the xArm7 with F_c = 1 N m, the value its
    URDF declares); a joint below the margin of 2 is named."""
    from pvfc import auto, inspection
    from pvfc.cli import main

    x = "fields/xarm7_circle3d.yaml"
    assert main(["inspect", x, "--set", "robot.friction_coulomb=1", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    fr = rep["friction"]
    r = load_robot("xarm7", friction_coulomb=1.0)
    q0 = np.array(rep["q0"]["value"])
    # 1 N m on the 0.005 kg m^2 wrist: the rule's 2.5 N m is beyond mu_max (issue 28, item 4):
    # the report carries the refusal and the gains bounded without the floor
    assert "allows at most" in fr["error"]
    Kv = auto.auto_gains(r, q0, "sampled", 1e-3, None, check_friction=False)[0]
    np.testing.assert_allclose(fr["margin"], Kv / r.F_c)
    assert fr["below_margin"] == [j for j, k in zip(r.joint_names, Kv, strict=True)
                                  if k < inspection.FRICTION_MARGIN * 1.0]
    assert main(["inspect", x, "--set", "robot.friction_coulomb=1"]) == 0
    out = capsys.readouterr().out
    assert "friction margin K_v / F_c" in out and "automatic gains below the friction" in out
    assert main(["inspect", "ur5", "--json"]) == 0  # no Coulomb friction declared
    assert json.loads(capsys.readouterr().out)["friction"]["margin"] == [None] * 6

"""Issue 28, item 4: the automatic K_v stands above the Coulomb friction, within the sampled bound.

Oracles: the law's own bound |K_v tanh(xi)| < K_v (a joint with K_v <= F_c cannot be moved by
the feedback), the rule as docs/dynamics.md states it (K_v,i tanh(v / R) >= 2 x F_c,i, x 1/4
where the law compensates it; v the field's speed, R the arm's reach), the sampled
loop's bound mu = max eig(T M(q)^-1 K_v) <= 4/3 recomputed here from Pinocchio's CRBA, and the
Pinocchio plant's friction F_c tanh(qdot / eps) in closed form (a crawling joint's speed).
"""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest

from pvfc.cli import main
from pvfc.config import parse_scenario
from pvfc.exceptions import InvalidGainError
from pvfc.robot.model import ConfigMap
from pvfc.runner import build, simulate_setup

#: the rule as docs/dynamics.md ("Gains above the friction") states it:
#: K_v,i tanh(omega_ref) >= 2 F_r,i, F_r = F_c (not compensated) or F_c / 4 (compensated)
DOC_MARGIN = 2.0
DOC_RESIDUAL = 0.25
#: the Panda circle's speed [m/s]
SPEED = 0.15
#: the own-arm issue's sampled-loop bound, 2 / (1 + 0.5) (pvfc.auto's docstring)
DOC_MU_BOUND = 4.0 / 3.0
#: FR3-like Coulomb friction (franky-sim's joint groups) [N m]
FR3_COULOMB = [1.137] * 4 + [0.763, 0.44, 0.248]

#: the Panda circle of fields/panda_circle3d.yaml, its gains left to pvfc
PANDA = {
    "robot": {"name": "panda", "task": "xyz", "q0": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571,
                                                     0.785]},
    "field": {"type": "circle3d", "center": [0.38, 0.0, 0.45], "normal": [0.0, 0.5, 0.8660254],
              "radius": 0.06, "speed": 0.15, "approach_speed": 0.1, "width": 0.02,
              "circulation_width": 0.1},
    "controller": {"damping": {"epsilon": 0.02, "lambda_max": 0.02}},
    "simulation": {"mode": "sampled", "duration": 1.0, "control_period": 0.001},
    "output": {"plots": False, "animation": False},
}


def _panda(**robot) -> dict:
    scn = copy.deepcopy(PANDA)
    scn["robot"].update(robot)
    return scn


def _omega_ref(robot) -> float:
    """v / R: the circle's speed over the Panda's reach (largest base-to-tip distance)."""
    from pvfc import auto

    return SPEED / auto.arm_reach(robot)


def _mu(robot, Kv, T, qs) -> float:
    """max over qs of the largest eigenvalue of T M(q)^-1 K_v (CRBA, no pvfc code)."""
    model, data, cmap = robot.model, robot.model.createData(), ConfigMap(robot.model)
    best = 0.0
    for q in qs:
        M = pin.crba(model, data, cmap.to_config(q))
        M = np.triu(M) + np.triu(M, 1).T
        best = max(best, float(np.max(np.linalg.eigvals(T * np.linalg.solve(M, np.diag(Kv)))
                                      .real)))
    return best


def test_the_automatic_gains_stand_above_the_declared_friction_within_the_bound():
    """With FR3-like friction declared (compensated: F_r = F_c / 4), every automatic K_v,i
    tanh(v / R) >= 2 F_r,i (before: the wrist's 1.085 and 0.388 N m against the rule's 2.42
    and 0.79 N m), and mu_max over the start and the field's curve is still <= 4/3."""
    from pvfc import auto

    setup = build(parse_scenario(_panda(friction_coulomb=FR3_COULOMB), source="t"))
    Kv = np.array(setup.chosen["Kv"]["value"])
    need = DOC_MARGIN * DOC_RESIDUAL * np.array(FR3_COULOMB)
    assert np.all(Kv * np.tanh(_omega_ref(setup.robot)) >= need * (1 - 1e-9)), Kv
    assert np.all(Kv > np.array(FR3_COULOMB) / 2)
    qs = auto.gain_postures(setup.robot, setup.q0, setup.field, 0.02)
    assert _mu(setup.robot, Kv, 1e-3, qs) <= DOC_MU_BOUND * (1 + 1e-6)
    # a joint without friction keeps the rule of the own-arm issue: 25 1/s x M_ii(q0)
    plain = build(parse_scenario(_panda(), source="t"))
    K0 = np.array(plain.chosen["Kv"]["value"])
    np.testing.assert_allclose(Kv[:4], K0[:4], rtol=0.05)


def test_a_joint_below_its_friction_crawls_and_the_automatic_gain_frees_it():
    """Compensation off, F_c,5 = 1.6 N m on the Panda's joint 5 (plant and model): the
    Pinocchio plant's friction F_c tanh(qdot / eps) caps a joint driven by a saturated feedback
    K_v below F_c at about eps atanh(K_v / F_c) (+ what the coupling lends). Before, the
    automatic K_v,5 = 1.085 N m < F_c,5 and joint 5 crawled at 0.0007 rad/s while the field
    asked for 0.13 (and at K_v,5 = 2 F_c,5 = 3.2 N m still at 0.002: tanh(xi) ~ xi at those
    speeds); with K_v,5 tanh(v / R) >= 2 F_c,5 it follows."""
    fc = [0.0, 0.0, 0.0, 0.0, 1.6, 0.0, 0.0]
    scn = _panda(friction_coulomb=fc)
    scn["controller"]["coulomb"] = 0
    setup = build(parse_scenario(scn, source="t"))
    Kv5 = setup.chosen["Kv"]["value"][4]
    assert Kv5 > fc[4]  # the law's bound: below F_c the feedback cannot move the joint
    assert Kv5 * np.tanh(_omega_ref(setup.robot)) >= DOC_MARGIN * fc[4] * (1 - 1e-9)
    res = simulate_setup(setup)
    wd5 = float(np.max(np.abs(res.omega_d[:, 4])))
    qd5 = float(np.max(np.abs(res.qd[:, 4])))
    crawl = 0.01 * np.arctanh(1.085 / 1.6)  # the closed-form cap at the old gain [rad/s]
    assert wd5 > 10 * crawl
    assert qd5 > 0.5 * wd5, (qd5, wd5, crawl)


def test_a_light_wrist_at_a_slow_rate_is_refused_naming_the_joint(tmp_path, capsys):
    """F_c,7 = 5 N m on the Panda's wrist (M_77 ~ 0.0067 kg m^2), compensated: K_v,7 >= 2 x
    5 / 4 / tanh(v / R) = 15.8 N m is above what mu <= 4/3 allows at 1 kHz (at most
    4/3 / (T (M^-1)_77) at q0). Exit 2, one line naming the joint, both figures and what to
    change; nothing written."""
    import yaml

    fc = [0.0] * 6 + [5.0]
    path = tmp_path / "wrist.yaml"
    path.write_text(yaml.safe_dump(_panda(friction_coulomb=fc)))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert "panda_joint7" in line and "controller.Kv" in line
    need = float(line.split("automatic K_v >= ")[1].split(" N m")[0])
    setup_free = build(parse_scenario(_panda(), source="t"))
    np.testing.assert_allclose(
        need, DOC_MARGIN * DOC_RESIDUAL * 5.0 / np.tanh(_omega_ref(setup_free.robot)), rtol=5e-3)
    assert "control_period" in line and "armature" in line
    allowed = float(line.split("allows at most ")[1].split(" N m")[0])
    assert allowed < need
    r = setup_free.robot
    Minv = np.linalg.inv(r.mass(setup_free.q0))
    assert allowed <= DOC_MU_BOUND / (1e-3 * Minv[6, 6]) * (1 + 1e-9)
    assert not out.exists() or not any(out.iterdir())
    # the same arm with the gains given by hand is not checked
    scn = _panda(friction_coulomb=fc)
    scn["controller"]["Kv"] = [13.0, 39.0, 25.0, 24.0, 1.1, 1.4, 0.17]
    build(parse_scenario(scn, source="t"))
    # the error is typed (an InvalidGainError, exit 2)
    with pytest.raises(InvalidGainError, match="panda_joint7"):
        build(parse_scenario(_panda(friction_coulomb=fc), source="t"))


def test_inspect_prints_the_margin_and_the_refusal(tmp_path, capsys):
    """`pvfc inspect` prints the friction margin K_v / F_c of the automatic gains (all >= 2
    with FR3-like friction: 2 / 4 / tanh(0.2) = 2.5 at the default omega_ref) and, where the
    rule cannot hold, the refusal's line."""
    import json

    import yaml

    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(_panda(friction_coulomb=FR3_COULOMB)))
    assert main(["inspect", str(path), "--json"]) == 0
    fr = json.loads(capsys.readouterr().out)["friction"]
    assert min(fr["margin"]) >= DOC_MARGIN * (1 - 1e-12) and fr["below_margin"] == []
    assert fr.get("error") is None
    assert main(["inspect", str(path), "--set", "robot.friction_coulomb=[0,0,0,0,0,0,5]"]) == 0
    out = capsys.readouterr().out
    assert "friction margin K_v / F_c" in out
    assert "panda_joint7" in out and "allows at most" in out


def test_floors_that_fit_alone_but_not_together_are_named_together():
    """TALOS's arm with its URDF's 1 N m on every joint: each wrist joint's floor (2.53 N m)
    fits mu_max <= 4/3 alone, the three together do not; the refusal names the three (exit 2
    at build, a typed error), and the same arm without friction builds."""
    import logging

    from pvfc.arm_runs import arm_scenario
    from pvfc.robot.arms import enumerate_arms, load_arm

    logging.disable(logging.WARNING)
    try:
        arm = next(a for a in enumerate_arms() if a.name == "talos_arm")
        scn = arm_scenario(arm, 1.0)
        n = load_arm(arm).n
    finally:
        logging.disable(logging.NOTSET)
    build(parse_scenario(scn, source="talos"))
    scn["robot"]["friction_coulomb"] = [1.0] * n
    with pytest.raises(InvalidGainError, match="not together") as err:
        build(parse_scenario(scn, source="talos"))
    assert str(err.value).count("arm_left_") >= 2

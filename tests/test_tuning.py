"""Tests of ``pvfc tune`` (pvfc/tuning.py): the gain conditions of Section 3.4 and Appendix A.

Runs are kept short: the paper's example is tuned over a 0.3 s run with 40 configurations, and
the convergence check with recommended gains uses a slow point attractor on the same arm, whose
recommended gains stay moderate (the paper's example gives K_v ~ 1e8 N m, a stiff ODE whose
simulation takes ~20 s: that check is ``test_paper_recommendation_converges``, run only with
PVFC_SLOW=1).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from pvfc import cli
from pvfc.config import load_scenario
from pvfc.exceptions import ConfigError
from pvfc.runner import build, run
from pvfc.tuning import (
    SAFETY,
    bilinear_norm,
    evaluate_conditions,
    format_report,
    pinv_dq,
    recommend,
    tune,
)

SHORT = ["simulation.duration=0.3"]
NO_OUTPUTS = ["output.plots=false", "output.animation=false", "output.csv=false"]
#: a slow attractor on the paper's arm (at most 0.02 m/s, rate 0.2 1/s), continuous time:
#: its bounds are small (k ~ 0.4 1/s), so the recommended gains (K_v ~ 250 N m, A ~ 60 1/s)
#: give an ODE that simulates in well under a second.
GENTLE = ["field.gain=0.2", "field.max_speed=0.02", "simulation.mode=continuous",
          "simulation.duration=0.3", *NO_OUTPUTS]

# Appendix B of the paper (4 significant digits)
M11_0, M11_C, M12_0, M12_C, M22 = 0.3353, 0.02436, 0.01267, 0.01218, 0.01267
C_S = 0.01218


def appendix_b_mass(q2: float) -> np.ndarray:
    c = math.cos(q2)
    m12 = M12_0 + M12_C * c
    return np.array([[M11_0 + M11_C * c, m12], [m12, M22]])


def appendix_b_kappa() -> float:
    """sup over unit x, y of ||(-(x2 y1 + x1 y2 + x2 y2), x1 y1)||, Appendix B's C / (h sin q2).

    With h = 0.01218 sin q2, Appendix B gives C(q, x) y = h (-(x2 y1 + x1 y2 + x2 y2), x1 y1):
    a symmetric bilinear map, so (Banach: u^T B(x, y) is a symmetric form for each unit u) its
    sup over unit x, y equals its sup on the diagonal x = y = (cos a, sin a). There
    ||B(x, x)||^2 = (sin 2a + sin^2 a)^2 + cos^4 a = 3/2 - cos^2(t)/2 + sin t (1 - cos t)
    with t = 2a, maximised here on a fine grid of t (kappa = 1.64449...).
    """
    t = np.linspace(0.0, 2.0 * math.pi, 400_001)
    g = 1.5 - np.cos(t) ** 2 / 2.0 + np.sin(t) * (1.0 - np.cos(t))
    return float(np.sqrt(g.max()))


def paper_conditions(b, Kv, A, d):
    """Section 3.4's conditions written afresh from the paper (not from pvfc.tuning).

    Returns ``{equation: holds}`` for (37), (31), (34), (35), (38) as ``pvfc tune`` reports
    them (each upper bound on alpha against the (38) lower bound), and that lower bound
    (None when (37) fails) and the upper bounds.
    """
    n = b["n"]
    kv_min, kv_max, a_min, a_max = min(Kv), max(Kv), min(A), max(A)
    m_min, m_max, k_c = b["lambda_min_M"], b["lambda_max_M"], b["k_C"]
    sech2 = 1.0 / math.cosh(d) ** 2
    gamma_1 = 2 * k_c * b["omega_d_M"] + b["lambda_max_Fv"] + b["k"] * m_max  # (32)
    gamma_2 = k_c * b["omega_d_M"] + b["k"] * m_max  # (33)
    upper = {
        "(31)": math.sqrt(kv_min * m_min) / math.sqrt(a_max * m_max),
        "(34)": kv_min / (2 * kv_max),
        "(35)": math.sqrt(kv_min * b["lambda_min_Fv"]) / (gamma_1 + a_max * m_max),
    }
    ok37 = bool(a_min > k_c * math.sqrt(n) / (m_min * sech2))
    lower = gamma_2 / (m_min * a_min * sech2 - k_c * math.sqrt(n)) if ok37 else None
    holds = {"(37)": ok37}
    for eq, hi in upper.items():
        holds[eq] = ok37 and bool(lower < hi)
    holds["(38)"] = ok37 and bool(lower < min(upper.values()))
    return holds, lower, upper


def lyapunov_margins(b, Kv, A, d, alpha):
    """The smallest eigenvalue of Q and phi's lower bound on D at alpha (Section 3.4)."""
    n = b["n"]
    m_min, m_max, k_c = b["lambda_min_M"], b["lambda_max_M"], b["k_C"]
    gamma_1 = 2 * k_c * b["omega_d_M"] + b["lambda_max_Fv"] + b["k"] * m_max
    gamma_2 = k_c * b["omega_d_M"] + b["k"] * m_max
    q12 = -0.5 * alpha * (gamma_1 + max(A) * m_max)
    Q = np.array([[min(Kv) - alpha * max(Kv), q12], [q12, b["lambda_min_Fv"]]])
    phi = alpha * (m_min / math.cosh(d) ** 2 * min(A) - k_c * math.sqrt(n)) - gamma_2
    return float(np.linalg.eigvalsh(Q)[0]), phi


@pytest.fixture(scope="module")
def paper_scenario():
    return load_scenario(None, SHORT)


@pytest.fixture(scope="module")
def paper_report(paper_scenario):
    return tune(paper_scenario, samples=40, d=1.0, seed=0)


@pytest.fixture(scope="module")
def gentle_report():
    return tune(load_scenario("fields/attractor.yaml", GENTLE), samples=40, d=0.5, seed=0)


# ------------------------------------------------------------------------------------------
# reproducibility and closed forms on the paper's arm
# ------------------------------------------------------------------------------------------
def test_same_seed_same_report(paper_scenario, paper_report):
    again = tune(paper_scenario, samples=40, d=1.0, seed=0)
    assert again.as_dict() == paper_report.as_dict()  # exact: same seed, same computation
    np.testing.assert_array_equal(again.q_samples, paper_report.q_samples)
    other = tune(paper_scenario, samples=40, d=1.0, seed=1)
    # the perturbed half of the samples depends on the seed (the path half does not)
    assert not np.array_equal(other.q_samples, paper_report.q_samples)
    assert paper_report.sampling["used"] == 40 and paper_report.sampling["seed"] == 0


def test_mass_bounds_match_appendix_b(paper_report):
    q2 = paper_report.q_samples[:, 1]
    eig = np.array([np.linalg.eigvalsh(appendix_b_mass(a)) for a in q2])
    b = paper_report.bounds
    # Appendix B rounds its coefficients to 4 digits: eigenvalues agree to ~2e-4 relative
    assert b["lambda_min_M"] == pytest.approx(eig[:, 0].min(), rel=1e-3)
    assert b["lambda_max_M"] == pytest.approx(eig[:, 1].max(), rel=1e-3)
    # and lie within the closed form's extremes over the visited q2 range
    grid = np.linspace(q2.min(), q2.max(), 2001)
    eg = np.array([np.linalg.eigvalsh(appendix_b_mass(a)) for a in grid])
    assert eg[:, 0].min() * (1 - 1e-3) <= b["lambda_min_M"] <= eg[:, 0].max() * (1 + 1e-3)
    assert eg[:, 1].min() * (1 - 1e-3) <= b["lambda_max_M"] <= eg[:, 1].max() * (1 + 1e-3)
    assert b["lambda_min_M"] < b["lambda_max_M"]


def test_k_C_matches_appendix_b_closed_form(paper_report):
    q2 = paper_report.q_samples[:, 1]
    closed = C_S * np.max(np.abs(np.sin(q2))) * appendix_b_kappa()
    assert closed == pytest.approx(0.0200, abs=5e-4)  # q2 passes near pi/2 on the circle
    # a maximised estimate: equal to the closed form up to Appendix B's 4-digit rounding
    assert paper_report.bounds["k_C"] == pytest.approx(closed, rel=1e-3)


def test_derived_bounds_follow_their_definitions(paper_scenario, paper_report):
    b = paper_report.bounds
    assert b["k"] == pytest.approx(b["k_J1"] * b["v_M1"] + b["k_J_pinv"] * b["v_M2"] * b["k_J"])
    assert b["gamma_1"] == pytest.approx(2 * b["k_C"] * b["omega_d_M"] + b["lambda_max_Fv"]
                                         + b["k"] * b["lambda_max_M"])
    assert b["gamma_2"] == pytest.approx(b["k_C"] * b["omega_d_M"] + b["k"] * b["lambda_max_M"])
    assert b["lambda_min_Fv"] == pytest.approx(0.1713) and b["lambda_max_Fv"] == 0.2741
    assert b["sech2_d"] == pytest.approx(1 / math.cosh(1.0) ** 2, rel=1e-14)
    # v_M1, v_M2 (13)-(14) are the maxima over the task positions of the sampled q
    setup = build(paper_scenario)
    vj = [setup.field.velocity_and_jacobian(setup.robot.h(q)) for q in paper_report.q_samples]
    assert b["v_M1"] == max(float(np.linalg.norm(v)) for v, _ in vj)
    assert b["v_M2"] == max(float(np.linalg.norm(j, 2)) for _, j in vj)
    assert 0.6 < b["v_M1"] < 0.65 * math.sqrt(2)  # speed v0 = 0.65 m/s on the circle, k0 across
    # ||omega_d|| <= ||J^+|| ||v||: the sampled sup respects the product of the sampled sups
    assert b["omega_d_M"] <= b["omega_d_M_bound"] * (1 + 1e-12)


def test_paper_gains_fail_the_conditions(paper_report):
    # K_v = 5 N m, A = 1000 1/s: (37) holds, but alpha_(38) ~ 7.8 is above every upper bound
    assert paper_report.condition("(37)")["holds"]
    for eq in ("(31)", "(34)", "(35)", "(38)", "(39)"):
        assert not paper_report.condition(eq)["holds"], eq
    assert not paper_report.all_hold
    # the start (at rest, vartheta(0) = 0) has ||xi(0)|| = ||omega_d(q0)|| = 3.54 rad/s > d = 1
    c36 = paper_report.condition("36")
    assert c36["lhs"] == pytest.approx(3.539, abs=1e-3) and not c36["holds"]


# ------------------------------------------------------------------------------------------
# the algebra of Appendix A against the conditions it came from
# ------------------------------------------------------------------------------------------
def test_recommendation_satisfies_every_condition(paper_report, gentle_report):
    for rep in (paper_report, gentle_report):
        r = rep.recommendation
        assert r["conditions_hold"] is True
        n = rep.robot["dof"]
        Kv, A = [r["k_v"]] * n, [r["A"]] * n
        holds, lower, upper = paper_conditions(rep.bounds, Kv, A, rep.d)
        assert all(holds.values()), holds
        # an alpha of the interval makes Q positive definite and phi >= 0 on D (the point of
        # the conditions), with the margins of the safety factor
        alpha = 0.5 * (lower + min(upper.values()))
        q_min, phi = lyapunov_margins(rep.bounds, Kv, A, rep.d, alpha)
        assert q_min > 0 and phi > 0
        assert r["k_v"] == pytest.approx(SAFETY * r["thresholds"]["(45) k_v"])
        eps2 = max(v for k, v in r["thresholds"].items() if "eps_a" in k)
        assert r["A"] == pytest.approx(SAFETY * eps2) and r["eps_a"] ** 2 == pytest.approx(r["A"])
        lo, hi = r["alpha_interval"]
        assert 0 < lo < hi


@pytest.mark.parametrize("key, equation", [
    ("(42) eps_a^2", "(31)"), ("(43) eps_a^2", "(34)"), ("(44) eps_a^2", "(35)"),
    ("(46) eps_a^2", "(37)"),
])
def test_each_threshold_is_its_condition(paper_report, key, equation):
    """Just above a threshold of (42)-(44), (46) its condition holds; just below it fails.

    This checks the re-derivation of Appendix A against the conditions as evaluated (for
    K_v = k_v I, A = eps_a^2 I each threshold is equivalent to one condition).
    """
    b, d, n = paper_report.bounds, paper_report.d, 2
    kv = paper_report.recommendation["k_v"]
    th = recommend(b, d)["thresholds"][key]
    rel = 1e-6  # far above rounding (~1e-15), far below the distance between thresholds

    def holds(A: float) -> bool:
        return paper_conditions(b, [kv] * n, [A] * n, d)[0][equation]

    assert holds(th * (1 + rel))
    assert not holds(th * (1 - rel))


def test_45_bounds_k_v_for_every_A(paper_report):
    b, d, n = paper_report.bounds, paper_report.d, 2
    kv45 = recommend(b, d)["thresholds"]["(45) k_v"]
    for A in (1e6, 1e9, 1e12):  # (35) against (38) tends to (45) as A grows
        assert not paper_conditions(b, [kv45 * 0.99] * n, [A] * n, d)[0]["(35)"]
    assert paper_conditions(b, [kv45 * 1.01] * n, [1e12] * n, d)[0]["(35)"]


def test_evaluate_conditions_agrees_with_the_paper(paper_report, gentle_report):
    """pvfc.tuning.evaluate_conditions against the conditions written from Section 3.4."""
    rng = np.random.default_rng(8)
    seen = {True: 0, False: 0}
    for rep in (paper_report, gentle_report):
        b, d, n = rep.bounds, rep.d, rep.robot["dof"]
        r = rep.recommendation
        for _ in range(200):  # gains spread over decades around the recommendation
            Kv = r["k_v"] * 10.0 ** rng.uniform(-3, 1, n)
            A = r["A"] * 10.0 ** rng.uniform(-3, 1, n)
            want, lower, upper = paper_conditions(b, Kv, A, d)
            got = {c["equation"]: c for c in evaluate_conditions(b, Kv, A, d)}
            for eq, h in want.items():
                assert got[eq]["holds"] is h, (eq, Kv, A)
                seen[h] += 1
            assert got["(39)"]["holds"] is all(want.values())
            if lower is not None:
                assert got["(38)"]["lhs"] == pytest.approx(lower, rel=1e-12)
            for eq, hi in upper.items():
                assert got[eq]["rhs"] == pytest.approx(hi, rel=1e-12)
    assert seen[True] > 100 and seen[False] > 100  # both outcomes exercised


def test_tiny_gains_are_reported_as_violations(paper_report):
    b, d, n = paper_report.bounds, paper_report.d, 2
    kv = paper_report.recommendation["k_v"]
    # A far below (37)'s threshold (5.7 1/s): no lower bound on alpha, everything fails
    conds = {c["equation"]: c for c in evaluate_conditions(b, np.full(n, kv), np.full(n, 1.0), d)}
    for eq in ("(37)", "(38)", "(39)"):
        assert conds[eq]["holds"] is False
    assert conds["(38)"]["lhs"] is None  # the (38) bound does not exist without (37)
    # a tiny K_v with the recommended A: (37) holds, (31), (35) and so (38), (39) fail
    A = paper_report.recommendation["A"]
    conds = {c["equation"]: c for c in evaluate_conditions(b, np.full(n, 1e-3), np.full(n, A), d)}
    assert conds["(37)"]["holds"] and conds["(34)"]["holds"]
    for eq in ("(31)", "(35)", "(38)", "(39)"):
        assert conds[eq]["holds"] is False


def test_no_friction_no_recommendation(paper_report):
    b = dict(paper_report.bounds, lambda_min_Fv=0.0)  # e.g. a URDF without joint damping
    rec = recommend(b, paper_report.d)
    assert rec["k_v"] is None and rec["A"] is None and "lambda_min{F_v} > 0" in rec["reason"]
    conds = {c["equation"]: c for c in evaluate_conditions(b, np.full(2, 1e12), np.full(2, 1e6),
                                                          paper_report.d)}
    assert conds["(35)"]["rhs"] == 0.0 and not conds["(39)"]["holds"]


# ------------------------------------------------------------------------------------------
# numerical building blocks
# ------------------------------------------------------------------------------------------
def test_bilinear_norm_against_brute_force():
    rng = np.random.default_rng(3)
    a = np.linspace(0.0, 2.0 * math.pi, 721)
    U = np.stack([np.cos(a), np.sin(a)], axis=1)
    for _ in range(5):
        T = rng.normal(size=(3, 2, 2))
        brute = np.linalg.norm(np.einsum("pij,ai,bj->abp", T, U, U), axis=2).max()
        est = bilinear_norm(T, np.random.default_rng(0))
        # the grid (0.5 deg) is within ~1e-4 of the sup; the estimate is attained by unit
        # vectors, so it cannot exceed the sup (which is <= brute * (1 + 1e-4))
        assert est == pytest.approx(brute, rel=1e-4)
        assert est <= brute * (1 + 1e-4)


def test_pinv_derivative_matches_analytic(paper_scenario):
    setup = build(paper_scenario)
    robot, damping = setup.robot, setup.controller.damping
    q = np.array([0.5, 1.2])  # sigma_min(J) = 0.13 m > epsilon: undamped J^+ = J^T (J J^T)^-1
    w = np.array([0.7, -1.9])
    D = pinv_dq(robot, damping, q)
    J, Jd = robot.jacobian(q), robot.jacobian_dot(q, w)
    G = np.linalg.inv(J @ J.T)
    analytic = Jd.T @ G - J.T @ G @ (Jd @ J.T + J @ Jd.T) @ G
    # central differences with h = 6e-6 rad: truncation ~h^2 |J'''| ~ 1e-10, rounding
    # ~1e-16 / h ~ 1e-11 (relative to |J^+| ~ 8)
    np.testing.assert_allclose(np.einsum("pij,i->pj", D, w), analytic, rtol=1e-6, atol=1e-8)


# ------------------------------------------------------------------------------------------
# closed loop with the recommended gains
# ------------------------------------------------------------------------------------------
def test_recommended_gains_converge(gentle_report):
    r = gentle_report.recommendation
    assert r["conditions_hold"]
    assert gentle_report.condition("(36)")["holds"]  # starts inside D (d = 0.5)
    # the linearised joint loop is lightly damped (zeta ~ 0.03) and decays at A / 2 ~ 30 1/s:
    # 0.5 s is ~7 time constants; its transient stays near 1 rad/s, under the default
    # divergence threshold (simulation.max_joint_speed = 200 rad/s)
    assert r["damping_ratio"] < 0.1
    scn = load_scenario("fields/attractor.yaml", [*GENTLE, *r["overrides"],
                                                  "simulation.duration=0.5"])
    summary = run(scn).summary
    assert not summary["diverged"]
    assert summary["field_error_rms"] < summary["field_error_initial"] / 100


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("PVFC_SLOW") != "1", reason="~20 s stiff run; PVFC_SLOW=1")
def test_paper_recommendation_converges(paper_report):
    """The paper's example with its own recommended gains (K_v ~ 8e7 N m, A ~ 3e4 1/s).

    K_v >> A M: the linearised joint loop oscillates at ~1.5e7 rad/s (damping ratio ~1e-3) and
    decays at A / 2, so the explicit solver needs ~2e5 right-hand sides for 2 ms (implicit
    methods were slower still); the joint speed peaks near 900 rad/s.
    """
    assert paper_report.recommendation["natural_frequency"] > 1e7
    scn = load_scenario(None, [
        *NO_OUTPUTS, *paper_report.recommendation["overrides"], "simulation.duration=0.002",
        "simulation.control_period=1e-5", "simulation.max_joint_speed=1e5",
        "simulation.rtol=1e-6", "simulation.atol=1e-9",
    ])
    summary = run(scn).summary
    assert not summary["diverged"]
    assert summary["field_error_rms"] < summary["field_error_initial"] / 100


# ------------------------------------------------------------------------------------------
# the command
# ------------------------------------------------------------------------------------------
def test_cli_writes_json(tmp_path, capsys):
    out = tmp_path / "t.json"
    # the paper's example, its run shortened to 0.3 s to keep the test fast
    code = cli.main(["tune", "--json", str(out), "--samples", "50", "--set",
                     "simulation.duration=0.3"])
    assert code == 0
    data = json.loads(out.read_text())
    assert set(data) >= {"bounds", "conditions", "recommendation", "notes", "sampling", "d",
                         "seed", "gains", "robot", "scenario"}
    assert data["sampling"]["used"] == 50 and data["d"] == 1.0
    for key in ("lambda_min_M", "lambda_max_M", "k_C", "k_J", "k_J_pinv", "k_J1", "v_M1",
                "v_M2", "omega_d_M", "k", "gamma_1", "gamma_2"):
        assert isinstance(data["bounds"][key], float) and data["bounds"][key] > 0, key
    eqs = [c["equation"] for c in data["conditions"]]
    assert eqs == ["(36)", "(37)", "(31)", "(34)", "(35)", "(38)", "(39)"]
    for c in data["conditions"]:
        assert set(c) >= {"lhs", "rhs", "holds", "equation", "note"}
    assert data["recommendation"]["conditions_hold"] is True
    assert any("Section 3.4" in n for n in data["notes"])
    table = capsys.readouterr().out
    assert "Recommendation" in table and "(39)" in table


def test_cli_marks_violated_conditions(capsys):
    # A = 0.5 1/s is below (37)'s threshold (~2.8 1/s on this task)
    code = cli.main(["tune", "fields/attractor.yaml", "--samples", "10", "--d", "0.5",
                     *[a for s in GENTLE for a in ("--set", s)], "--set", "controller.A=0.5"])
    assert code == 0
    lines = capsys.readouterr().out.splitlines()
    row = {ln.split()[0]: ln for ln in lines if ln.startswith("  (")}
    for eq in ("(37)", "(38)", "(39)"):
        assert "NO" in row[eq].split()[1], row[eq]
    assert row["(36)"].split()[1] == "yes"


def test_format_report_marks_failures(paper_report):
    text = format_report(paper_report)
    rows = {ln.split()[0]: ln.split()[1] for ln in text.splitlines() if ln.startswith("  (")}
    assert rows["(37)"] == "yes" and rows["(39)"] == "NO"


@pytest.mark.parametrize("argv, fragment", [
    (["--samples", "1"], "samples must be an integer >= 2"),
    (["--d", "0"], "d must be finite and > 0"),
    (["--set", "estimator.type=velocity"], "estimator.type is 'velocity'"),
    (["--json", "/nonexistent-dir/t.json"], "does not exist"),
])
def test_cli_bad_input_exits_2(capsys, argv, fragment):
    code = cli.main(["tune", *argv, "--set", "simulation.duration=0.05"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err, err


def test_tune_rejects_bad_arguments(paper_scenario, paper_report):
    with pytest.raises(ConfigError, match="seed must be an integer"):
        tune(paper_scenario, seed=-1)
    with pytest.raises(ConfigError, match="safety must be > 1"):
        tune(paper_scenario, safety=1.0)
    with pytest.raises(ConfigError, match="neighbourhood"):
        tune(paper_scenario, neighbourhood=float("nan"))
    with pytest.raises(ConfigError, match=r"no condition '\(40\)'"):
        paper_report.condition("(40)")

"""``pvfc tune``: the paper's gain conditions (Section 3.4, Appendix A) for a scenario.

The stability proof of Section 3.4 needs a constant alpha (the cross term of the Lyapunov
function (30)) that lies *above* the lower bound (38) and *below* the three upper bounds (31),
(34), (35); (37) makes the lower bound finite, and (39) is the combination. All of them are in
terms of bounds of the robot and the field over the configurations the task visits:

=====================  ==========================================================  =========
bound                  definition                                                  paper
=====================  ==========================================================  =========
lambda_min/max{M}      extreme eigenvalues of M(q) [kg m^2]                        Sec. 3.4
k_C                    sup ||C(q, x) y|| / (||x|| ||y||)  [kg m^2]                 (6)
k_J                    sup ||J(q)||  [m/rad]                                       (9)
k_J_pinv               sup ||J(q)^+||  [rad/m]                                     (10)
k_J1                   sup ||d/dt J^+|| / ||qdot||  [rad/m per rad]                (12)
v_M1, v_M2             sup ||v(y)|| [m/s], sup ||dv/dy|| [1/s]                     (13), (14)
omega_d_M              sup ||omega_d(q)|| = ||omega_d||_M [rad/s]                  Sec. 3.4
k                      k_J1 v_M1 + k_J_pinv v_M2 k_J  [1/s] (bound of eta)         (22)
gamma_1, gamma_2       2 k_C ||w_d||_M + lambda_max{F_v} + k lambda_max{M};        (32)
                       k_C ||w_d||_M + k lambda_max{M}                             (33)
=====================  ==========================================================  =========

**These are sampled estimates.** The paper takes suprema over all of R^n; :func:`tune` takes
maxima (minima for lambda_min{M}) over a finite set of configurations, so every sup is a
*lower* estimate of the true sup over the region those configurations represent. The set is
built as follows (seeded, reproducible): the scenario is simulated once, as configured and
without writing outputs, and half of the samples are visited configurations q(t) taken evenly
along the run; the other half are visited configurations perturbed by Gaussian noise of
``neighbourhood`` [rad] per joint (clipped to the joint limits), a neighbourhood of the path.
Configurations where the field is undefined are skipped and counted. The inner suprema over
directions (k_C over unit x, y; k_J1 over unit qdot) are maximised per configuration: random
unit directions, then an alternating singular-vector ascent from the best of them; every value
is attained by actual unit vectors, so it never exceeds the true sup at that configuration.

Where the paper is misprinted or ambiguous this module follows Section 3.4 and says so in the
report's ``notes`` (see also ``PAPER-NOTES.md``):

* (31) is taken as printed in Section 3.4, alpha < sqrt(l_min{K_v} l_min{M}) /
  sqrt(l_max{A} l_max{M}); (39) and Appendix A print it without the roots in the denominator,
  and P > 0 itself gives sqrt(l_min{K_v} l_min{M} / l_max{A}) / l_max{M} (reported in the note).
* (34) is l_min{K_v} / (2 l_max{K_v}) (Section 3.4); (39) and Appendix A print min/min.
* (35) has l_min{F_v} under the root (Section 3.4); (39) and Appendix A print l_max{F_v}.
* (33) prints ||omega||_M: read as ||omega_d||_M (it collects the bound of -w~^T C(q, w_d) w~).
* Appendix A's tuning with A = eps_a^2 I, K_v = k_v I ((41) prints eps_d) is re-derived from
  the conditions above: (42) with C_2 = gamma_2 sqrt(l_max{M} / (k_v l_min{M})) (printed:
  l_max{M} gamma_2 / sqrt(k_v l_min{F_v}), which is the P > 0 form of (31) with F_v in place
  of M) and (44) with + gamma_1 (printed: - gamma_1);
  (43), (45) and (46) agree with the print.

The recommendation takes k_v from (45) first, then eps_a from the largest of (42), (43), (44)
and (46), each times :data:`SAFETY`; the conditions are then evaluated again at the
recommended gains. The conditions are sufficient, not necessary, and they are very
conservative: gains that fail them can still converge (the paper's own K_v = 5 N m, A = 1000
1/s fail them on the paper's example).

Units: joint quantities [rad], [rad/s]; torques [N m]; task positions [m] and velocities [m/s]
(world frame); K_v [N m]; A [1/s].
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pvfc import auto, budget
from pvfc.config import load_scenario
from pvfc.dls import pinv
from pvfc.exceptions import ConfigError, PvfcError
from pvfc.fields.bounds import estimate_bounds as field_bounds
from pvfc.runner import build, simulate_setup

_log = logging.getLogger(__name__)

__all__ = [
    "SAFETY",
    "TuningReport",
    "alpha_bounds",
    "bilinear_norm",
    "derived_bounds",
    "evaluate_conditions",
    "format_report",
    "initial_condition",
    "main",
    "pinv_dq",
    "recommend",
    "sample_configurations",
    "sampled_bounds",
    "sech2",
    "tune",
    "write_json",
]

#: factor of the recommendation over the sampled thresholds: k_v = SAFETY * (45) and
#: eps_a^2 = SAFETY * max{(42), (43), (44), (46)} (so eps_a is sqrt(SAFETY) above the bound).
#: It covers configurations between samples: the bounds are lower estimates of suprema.
SAFETY = 2.0

#: central-difference step for d/dq of the damped pseudoinverse [rad] (~cbrt(machine eps))
FD_STEP = 6e-6

#: random unit directions per configuration for the inner suprema (k_C, k_J1)
DIRECTIONS = 8

#: iterations of the alternating singular-vector ascent refining those suprema
ASCENT_ITERS = 30

#: the best random pairs the ascent starts from (a local maximum from one start may not be global)
ASCENT_STARTS = 3


# ------------------------------------------------------------------------------------------
# the report
# ------------------------------------------------------------------------------------------
@dataclass
class TuningReport:
    """What :func:`tune` found: bounds, the conditions at the configured gains, a recommendation.

    Attributes:
        scenario: the scenario's name.
        robot: robot name and DOF, e.g. ``{"name": "paper_2link", "dof": 2}``.
        d: the constant d of the set D (36) [rad/s] (the radius of xi's ball).
        seed: seed of the sampling.
        sampling: how the configurations were obtained (method, counts, joint ranges [rad]).
        bounds: the estimated bounds (see the module table), plus the gains' and F_v's extreme
            eigenvalues, ``sech2_d`` = sech^2(d) and ``n``. Floats, SI units.
        gains: the configured K_v [N m] and A [1/s] (diagonals) and the plant's F_v
            [N m s/rad]; ``Kv_auto`` / ``A_auto``: the automatic gains (:mod:`pvfc.auto`).
        conditions: one mapping per condition: ``equation`` ("(31)"...), ``description``,
            ``lhs``, ``relation`` ("<", ">" or "<="), ``rhs``, ``holds`` (bool), ``note``.
            A side that does not exist (e.g. the (38) bound when (37) fails) is ``None``.
        recommendation: ``k_v`` [N m], ``eps_a`` [sqrt(1/s)], ``A`` = eps_a^2 [1/s], the
            thresholds of (42)-(46), the margin, ``overrides`` (``--set`` strings; printed
            only when ``usable``), ``usable`` / ``why_not`` (:func:`usable_on_arm`: k_v within
            the effort limits and A T <= 1), ``conditions_hold`` (the conditions re-evaluated
            at the recommended gains),
            ``alpha_interval``, and ``natural_frequency`` [rad/s] and ``damping_ratio`` of the
            joint loop linearised at xi = w~ = 0 with m = lambda_min{M}.
            Empty values (``None``) when no gain can satisfy (45) (e.g. F_v = 0).
        notes: misprints followed, sampling caveats, anything worth knowing.
        q_samples: the sampled configurations, shape (N, n) [rad] (not in :meth:`as_dict`).
    """

    scenario: str
    robot: dict[str, Any]
    d: float
    seed: int
    sampling: dict[str, Any]
    bounds: dict[str, float]
    gains: dict[str, list[float]]
    conditions: list[dict[str, Any]]
    recommendation: dict[str, Any]
    notes: list[str]
    q_samples: np.ndarray = field(repr=False, compare=False)

    def condition(self, equation: str) -> dict[str, Any]:
        """Return the condition entry of ``equation``, e.g. ``"(37)"`` or ``"37"``.

        Raises:
            ConfigError: no such condition (the valid ones are listed).
        """
        key = equation if equation.startswith("(") else f"({equation})"
        for c in self.conditions:
            if c["equation"] == key:
                return c
        valid = ", ".join(c["equation"] for c in self.conditions)
        raise ConfigError(f"no condition {equation!r} in the report; valid: {valid}")

    @property
    def all_hold(self) -> bool:
        """Whether every gain condition, (39) included, holds at the configured gains."""
        return bool(self.condition("(39)")["holds"])

    def as_dict(self) -> dict[str, Any]:
        """Return the report as a JSON-ready mapping (non-finite numbers become ``None``)."""
        return _jsonable({
            "scenario": self.scenario,
            "robot": self.robot,
            "d": self.d,
            "seed": self.seed,
            "sampling": self.sampling,
            "bounds": self.bounds,
            "gains": self.gains,
            "conditions": self.conditions,
            "recommendation": self.recommendation,
            "notes": self.notes,
        })


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


# ------------------------------------------------------------------------------------------
# sampling
# ------------------------------------------------------------------------------------------
def sample_configurations(
    setup: Any,
    samples: int,
    rng: np.random.Generator,
    neighbourhood: float = 0.05,
    duration: float | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Configurations the task visits: a simulated path and a neighbourhood of it.

    The built scenario is simulated once (its own mode and gains, nothing written); half of the
    samples are evenly spaced visited configurations, the rest visited configurations plus
    N(0, neighbourhood^2) per joint, clipped to the joint limits.

    Args:
        setup: a :class:`pvfc.runner.Setup`.
        samples: number of configurations N (>= 2).
        rng: the seeded generator for the perturbations.
        neighbourhood: standard deviation of the perturbations [rad].
        duration: simulated time [s]; default the scenario's ``simulation.duration``.

    Returns:
        (configurations (N, n) [rad], a JSON-ready description of the sampling).
    """
    if duration is not None:
        setup = replace(setup, sim=replace(setup.sim, duration=float(duration)).validated())
    result = simulate_setup(setup)
    path = np.asarray(result.q, dtype=float)
    path = path[np.all(np.isfinite(path), axis=1)]
    if path.shape[0] == 0:
        path = setup.q0.reshape(1, -1)
    n_path = (samples + 1) // 2
    # evenly spaced in time (a run shorter than n_path samples repeats some rows)
    on_path = path[np.linspace(0, path.shape[0] - 1, n_path).round().astype(int)]
    n_near = samples - n_path
    base = path[rng.integers(0, path.shape[0], size=n_near)]
    robot = setup.robot
    near = base + rng.normal(0.0, neighbourhood, size=base.shape)
    near = np.clip(near, robot.position_lower, robot.position_upper)
    q = np.vstack([on_path, near]) if n_near else on_path
    info = {
        "method": "simulated path + Gaussian neighbourhood",
        "simulated_duration": float(result.t[-1]) if result.t.size else 0.0,
        "simulation_mode": setup.sim.mode,
        "run_diverged": bool(result.diverged),
        "on_path": int(on_path.shape[0]),
        "neighbourhood": int(n_near),
        "neighbourhood_std": float(neighbourhood),
    }
    return q, info


# ------------------------------------------------------------------------------------------
# bounds
# ------------------------------------------------------------------------------------------
def bilinear_norm(T: np.ndarray, rng: np.random.Generator, directions: int = DIRECTIONS,
                  iters: int = ASCENT_ITERS) -> float:
    """Lower estimate of sup ||B(x, y)|| over unit x, y, B(x, y)_p = sum_ij T[p, i, j] x_i y_j.

    Random unit pairs first, then an alternating ascent from the best few: for fixed x the
    best y is the top right singular vector of T(x, .), and vice versa. The value never
    decreases along the ascent and is attained by unit vectors, so it is <= the true sup.

    Args:
        T: the tensor, shape (p, r, s).
        rng: random generator.
        directions: random pairs tried before the ascent.
        iters: ascent iterations.
    """
    _, r, s = T.shape
    X = rng.normal(size=(directions, r))
    Y = rng.normal(size=(directions, s))
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    Y /= np.linalg.norm(Y, axis=1, keepdims=True)
    vals = np.linalg.norm(np.einsum("pij,ki,kj->kp", T, X, Y), axis=1)
    value = float(vals.max())
    for start in np.argsort(vals)[::-1][:ASCENT_STARTS]:
        x, v = X[start], float(vals[start])
        for _ in range(iters):
            y = np.linalg.svd(np.einsum("pij,i->pj", T, x))[2][0]
            _, S, Vt = np.linalg.svd(np.einsum("pij,j->pi", T, y))
            x = Vt[0]
            improved = S[0] > v * (1.0 + 1e-12)
            v = max(v, float(S[0]))
            if not improved:
                break
        value = max(value, v)
    return value


def pinv_dq(robot: Any, damping: Any, q: np.ndarray, step: float = FD_STEP) -> np.ndarray:
    """Partial derivatives of the damped pseudoinverse J^+(q) by central differences.

    d/dt J^+ along qdot = w is ``np.einsum("pij,i->pj", D, w)`` (Assumption 2, (12)).

    Args:
        robot: the robot (its ``jacobian``).
        damping: the controller's :class:`pvfc.dls.Damping`.
        q: joint positions (n,) [rad].
        step: the difference step [rad].

    Returns:
        D of shape (n, n, m), D[:, i, :] = dJ^+/dq_i [rad/m per rad].
    """
    def pinv_at(qq: np.ndarray) -> np.ndarray:
        return pinv(robot.jacobian(qq), damping)

    eye = np.eye(robot.n)
    return np.stack([(pinv_at(q + step * eye[i]) - pinv_at(q - step * eye[i])) / (2.0 * step)
                     for i in range(robot.n)], axis=1)


def sampled_bounds(setup: Any, q_samples: np.ndarray, rng: np.random.Generator
                    ) -> tuple[dict[str, float], np.ndarray, int]:
    """The bounds of Sections 2-3 over sampled configurations (maxima / minima: estimates).

    Args:
        setup: a :class:`pvfc.runner.Setup` (robot, field, controller with its damping).
        q_samples: configurations, shape (N, n) [rad].
        rng: random generator for the inner suprema.

    Returns:
        (bounds mapping, the configurations actually used (N', n), number skipped because the
        field or the controller is undefined there).

    Raises:
        ConfigError: no sample is usable.
    """
    robot, ctl = setup.robot, setup.controller
    n = robot.n
    damping = ctl.damping

    lam_min, lam_max = math.inf, 0.0
    k_C = k_J = k_Jp = k_J1 = w_M = 0.0
    used: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    skipped = 0
    eye = np.eye(n)
    for q in q_samples:
        try:
            wd = ctl.desired_velocity(q)
            y = robot.h(q)
            setup.field.velocity_and_jacobian(y)
        except PvfcError:
            skipped += 1
            continue
        used.append(q)
        ys.append(y)
        w_M = max(w_M, float(np.linalg.norm(wd)))
        ev = np.linalg.eigvalsh(robot.mass(q))
        lam_min, lam_max = min(lam_min, float(ev[0])), max(lam_max, float(ev[-1]))
        # Property 2 (6): C(q, x) y is bilinear; T[:, i, j] = C(q, e_i) e_j
        T = np.stack([robot.coriolis(q, eye[i]) for i in range(n)], axis=1)
        k_C = max(k_C, bilinear_norm(T, rng))
        J = robot.jacobian(q)
        k_J = max(k_J, float(np.linalg.norm(J, 2)))
        k_Jp = max(k_Jp, float(np.linalg.norm(pinv(J, damping), 2)))
        # (12): d/dt J^+ = sum_i qdot_i dJ^+/dq_i; T[:, i, j] = (dJ^+/dq_i)[:, j]
        k_J1 = max(k_J1, bilinear_norm(pinv_dq(robot, damping, q), rng))
    if not used:
        raise ConfigError(
            f"pvfc tune: none of the {len(q_samples)} sampled configurations is usable (the "
            "field or the controller is undefined at all of them); check the scenario's field "
            "and robot.q0 with `pvfc validate`"
        )
    v_M1, v_M2 = field_bounds(setup.field, np.array(ys))
    bounds = {
        "lambda_min_M": lam_min, "lambda_max_M": lam_max, "k_C": k_C, "k_J": k_J,
        "k_J_pinv": k_Jp, "k_J1": k_J1, "v_M1": float(v_M1), "v_M2": float(v_M2),
        "omega_d_M": w_M,
    }
    return bounds, np.array(used), skipped


def derived_bounds(b: dict[str, float], F_v: np.ndarray) -> dict[str, float]:
    """Add k (22), gamma_1 (32), gamma_2 (33) and the extreme eigenvalues of F_v to ``b``."""
    out = dict(b)
    out["k"] = b["k_J1"] * b["v_M1"] + b["k_J_pinv"] * b["v_M2"] * b["k_J"]
    out["lambda_min_Fv"] = float(np.min(F_v))
    out["lambda_max_Fv"] = float(np.max(F_v))
    out["gamma_1"] = (2.0 * b["k_C"] * b["omega_d_M"] + out["lambda_max_Fv"]
                      + out["k"] * b["lambda_max_M"])
    out["gamma_2"] = b["k_C"] * b["omega_d_M"] + out["k"] * b["lambda_max_M"]
    return out


# ------------------------------------------------------------------------------------------
# conditions
# ------------------------------------------------------------------------------------------
def _cond(equation: str, description: str, lhs: float | None, relation: str,
          rhs: float | None, holds: bool, note: str) -> dict[str, Any]:
    return {"equation": equation, "description": description, "lhs": lhs, "relation": relation,
            "rhs": rhs, "holds": bool(holds), "note": note}


def _safe_div(a: float, b: float) -> float:
    return a / b if b > 0 else math.inf


def alpha_bounds(b: dict[str, float], Kv: np.ndarray, A: np.ndarray, d: float
                 ) -> dict[str, float]:
    """The bounds on alpha of (31), (34), (35), (38) and the threshold of (37).

    Args:
        b: bounds with the derived ones (see :func:`derived_bounds`) and ``n``.
        Kv: diagonal of K_v (n,) [N m].
        A: diagonal of A (n,) [1/s].
        d: the constant of D (36).

    Returns:
        ``alpha_31``, ``alpha_31_P`` (the exact P > 0 form), ``alpha_34``, ``alpha_35``,
        ``alpha_38`` (the lower bound; inf when (37) fails), ``alpha_max`` (min of the upper
        bounds), ``A_37`` (the right side of (37)), ``den_38``.
    """
    s = sech2(d)
    kv_min, kv_max = float(np.min(Kv)), float(np.max(Kv))
    a_min, a_max = float(np.min(A)), float(np.max(A))
    lmin, lmax = b["lambda_min_M"], b["lambda_max_M"]
    kc_rn = b["k_C"] * math.sqrt(b["n"])
    out = {
        "alpha_31": math.sqrt(kv_min * lmin) / math.sqrt(a_max * lmax),
        "alpha_31_P": math.sqrt(kv_min * lmin / a_max) / lmax,
        "alpha_34": kv_min / (2.0 * kv_max),
        "alpha_35": math.sqrt(kv_min * b["lambda_min_Fv"]) / (b["gamma_1"] + a_max * lmax),
        "A_37": _safe_div(kc_rn, lmin * s),
        "den_38": lmin * a_min * s - kc_rn,
    }
    out["alpha_38"] = _safe_div(b["gamma_2"], out["den_38"])
    out["alpha_max"] = min(out["alpha_31"], out["alpha_34"], out["alpha_35"])
    return out


def sech2(d: float) -> float:
    """sech^2(d) = 1 / cosh^2(d), computed without overflow for large d."""
    e = math.exp(-2.0 * abs(d))
    return 4.0 * e / (1.0 + e) ** 2


def evaluate_conditions(b: dict[str, float], Kv: np.ndarray, A: np.ndarray, d: float
                        ) -> list[dict[str, Any]]:
    """Evaluate (37), (31), (34), (35), (38) and (39) at gains K_v, A and the constant d.

    alpha is the analysis' free constant: (31), (34), (35) bound it from above, (38) from
    below. So each upper bound is reported against the (38) lower bound (lhs = alpha_(38),
    rhs = the upper bound: holds when an alpha satisfies both, as in Appendix A's three
    bullets), (38) against the smallest upper bound, and (39) is the combination with (37).

    Args:
        b: bounds with the derived ones and ``n`` (see :func:`tune`).
        Kv: diagonal of K_v (n,) [N m].
        A: diagonal of A (n,) [1/s].
        d: the constant of D (36) [rad/s].

    Returns:
        The condition mappings (see :class:`TuningReport`).
    """
    ab = alpha_bounds(b, Kv, A, d)
    lo = ab["alpha_38"] if math.isfinite(ab["alpha_38"]) else None
    ok37 = ab["den_38"] > 0
    lo_txt = "alpha_(38)" if ok37 else "alpha_(38) (none: (37) fails)"
    c37 = _cond(
        "(37)", "lambda_min{A} > k_C sqrt(n) / (lambda_min{M} sech^2(d))",
        float(np.min(A)), ">", ab["A_37"], ok37,
        "makes the (38) lower bound on alpha finite; uses lambda_min{sech^2(xi)} >= sech^2(d) "
        "on D (|xi_i| <= ||xi|| <= d)",
    )
    met_31_P = ok37 and ab["alpha_38"] < ab["alpha_31_P"]
    c31 = _cond(
        "(31)", f"{lo_txt} < sqrt(lambda_min{{Kv}} lambda_min{{M}}) / "
        "sqrt(lambda_max{A} lambda_max{M})",
        lo, "<", ab["alpha_31"], ok37 and ab["alpha_38"] < ab["alpha_31"],
        "V (30) positive definite. Section 3.4's form, followed here; P > 0 itself gives "
        f"sqrt(lambda_min{{Kv}} lambda_min{{M}} / lambda_max{{A}}) / lambda_max{{M}} = "
        f"{ab['alpha_31_P']:.4g} ({'met' if met_31_P else 'not met'} by alpha_(38)); (39) and "
        "Appendix A print the roots differently",
    )
    c34 = _cond(
        "(34)", f"{lo_txt} < lambda_min{{Kv}} / (2 lambda_max{{Kv}})",
        lo, "<", ab["alpha_34"], ok37 and ab["alpha_38"] < ab["alpha_34"],
        "Q_11 > 0 (Q positive definite); min/max as in Section 3.4 ((39) and Appendix A print "
        "min/min)",
    )
    c35 = _cond(
        "(35)", f"{lo_txt} < sqrt(lambda_min{{Kv}} lambda_min{{Fv}}) / "
        "(gamma_1 + lambda_max{A} lambda_max{M})",
        lo, "<", ab["alpha_35"], ok37 and ab["alpha_38"] < ab["alpha_35"],
        "det Q > 0; lambda_min{F_v} as in Section 3.4 ((39) and Appendix A print "
        "lambda_max{F_v}); gamma_1 from (32)",
    )
    binding = min(("(31)", ab["alpha_31"]), ("(34)", ab["alpha_34"]), ("(35)", ab["alpha_35"]),
                  key=lambda p: p[1])[0]
    ok38 = ok37 and ab["alpha_38"] < ab["alpha_max"]
    c38 = _cond(
        "(38)", f"{lo_txt} = gamma_2 / (lambda_min{{M}} lambda_min{{A}} sech^2(d) - k_C sqrt(n))"
        " < min{(31), (34), (35)}",
        lo, "<", ab["alpha_max"], ok38,
        f"phi >= 0 on D needs alpha above the lhs; the rhs is the largest alpha the upper bounds "
        f"allow (binding: {binding}); gamma_2 from (33)",
    )
    ok39 = ok37 and c31["holds"] and c34["holds"] and c35["holds"]
    c39 = _cond(
        "(39)", "(37) and alpha_(38) < alpha < min{(31), (34), (35)}",
        lo, "<", ab["alpha_max"], ok39,
        "the combination: an alpha exists and the origin of (29) is exponentially stable on "
        "R_A (40); sufficient, not necessary",
    )
    return [c37, c31, c34, c35, c38, c39]


def initial_condition(setup: Any, d: float) -> dict[str, Any]:
    """Whether the start lies in D (36): ||xi(0)|| <= d, xi(0) = omega_d(q0) - vartheta(0).

    The filter (like every position-only estimator) starts at vartheta(0) = 0 whatever qdot(0)
    is, so xi(0) = omega_d(q0) [rad/s].
    """
    xi0 = float(np.linalg.norm(setup.controller.desired_velocity(setup.q0)))
    return _cond(
        "(36)", "||xi(0)|| <= d (the start lies in D, so in the region of attraction R_A (40))",
        xi0, "<=", float(d), xi0 <= d,
        "not a gain condition: the guarantee of Section 3.4 covers starts with xi(0) in D; "
        "xi(0) = omega_d(q0) - vartheta(0), vartheta(0) = 0 (position-only start); a larger d "
        "needs larger gains",
    )


# ------------------------------------------------------------------------------------------
# the recommendation (Appendix A)
# ------------------------------------------------------------------------------------------
def recommend(b: dict[str, float], d: float, safety: float = SAFETY) -> dict[str, Any]:
    """Appendix A's gains K_v = k_v I, A = eps_a^2 I: k_v from (45), then eps_a.

    Thresholds (re-derived from Section 3.4's conditions, see the module docstring)::

        (45) sqrt(k_v) > l_max{M} gamma_2 / (l_min{M} sech^2(d) sqrt(l_min{F_v}))
        (42) eps_a > (C_2 + sqrt(C_2^2 + 4 C_1 C_3)) / (2 C_1),  C_1 = l_min{M} sech^2(d),
             C_2 = gamma_2 sqrt(l_max{M} / (k_v l_min{M})),  C_3 = k_C sqrt(n)
        (43) eps_a^2 > (2 gamma_2 + k_C sqrt(n)) / (l_min{M} sech^2(d))
        (44) eps_a^2 > (gamma_2 gamma_1 + S k_C sqrt(n)) / (S l_min{M} sech^2(d) -
             gamma_2 l_max{M}),  S = sqrt(k_v l_min{F_v})
        (46) eps_a^2 > k_C sqrt(n) / (l_min{M} sech^2(d))

    k_v = safety x (45); then eps_a^2 = safety x the largest eps_a^2 of (42)-(44), (46), both
    evaluated at that k_v.

    Args:
        b: bounds with the derived ones and ``n``.
        d: the constant of D (36).
        safety: the factor (> 1) over the thresholds.

    Returns:
        The recommendation mapping (see :class:`TuningReport`); values ``None`` when (45) has
        no solution (l_min{F_v} = 0 or l_min{M} sech^2(d) = 0).
    """
    s = sech2(d)
    lmin, lmax = b["lambda_min_M"], b["lambda_max_M"]
    g1, g2, fv = b["gamma_1"], b["gamma_2"], b["lambda_min_Fv"]
    C1, C3 = lmin * s, b["k_C"] * math.sqrt(b["n"])
    rec: dict[str, Any] = {"safety": safety, "k_v": None, "eps_a": None, "A": None,
                           "thresholds": {}, "binding": None, "overrides": [],
                           "conditions_hold": None}
    if not (fv > 0 and C1 > 0):
        rec["reason"] = ("(45) has no solution: it needs lambda_min{F_v} > 0 (viscous friction "
                         "on every joint) and lambda_min{M} sech^2(d) > 0")
        return rec
    kv45 = (lmax * g2 / (C1 * math.sqrt(fv))) ** 2
    kv = safety * kv45
    C2 = g2 * math.sqrt(lmax / (kv * lmin))
    S = math.sqrt(kv * fv)
    th = {
        "(45) k_v": kv45,
        "(42) eps_a^2": ((C2 + math.sqrt(C2 * C2 + 4.0 * C1 * C3)) / (2.0 * C1)) ** 2,
        "(43) eps_a^2": (2.0 * g2 + C3) / C1,
        "(44) eps_a^2": (g2 * g1 + S * C3) / (S * C1 - g2 * lmax),
        "(46) eps_a^2": C3 / C1,
    }
    binding = max((k for k in th if k != "(45) k_v"), key=lambda k: th[k])
    A = safety * th[binding]
    rec.update(k_v=kv, eps_a=math.sqrt(A), A=A, thresholds=th, binding=binding.split()[0],
               overrides=[f"controller.Kv={kv:.6g}", f"controller.A={A:.6g}"])
    return rec


#: the largest A T with which the sampled filter is still a filter (PAPER-NOTES, discrete time:
#: at A T = 1 it is nearly the backward difference, forward Euler is unstable beyond 2)
MAX_AT = 1.0


def usable_on_arm(rec: dict[str, Any], robot: Any, period: float) -> dict[str, Any]:
    """Can an arm run the recommended gains? ``{"usable": bool, "why_not": [str, ...]}``.

    Not usable when k_v is above a joint's effort limit (K_v tanh(xi) asks for up to k_v N m)
    or when A T > :data:`MAX_AT` at the control period T [s] (the filter is no filter there).
    ``pvfc tune`` prints the ``--set`` line only for usable gains.
    """
    why: list[str] = []
    if rec.get("k_v") is None:
        return {"usable": False, "why_not": ["no recommendation"]}
    lim = np.asarray(getattr(robot, "effort_limit", []), dtype=float)
    lim = lim[np.isfinite(lim) & (lim > 0)]
    if lim.size and rec["k_v"] > float(lim.min()):
        why.append(f"k_v = {rec['k_v']:.3g} N m is above the URDF's effort limits "
                   f"({float(lim.min()):.3g}-{float(lim.max()):.3g} N m)")
    at = float(rec["A"]) * float(period)
    if at > MAX_AT:
        why.append(f"A T = {at:.3g} > {MAX_AT:g} at T = {period:g} s (the filter would be a "
                   "backward difference or unstable)")
    return {"usable": not why, "why_not": why}


# ------------------------------------------------------------------------------------------
# the tool
# ------------------------------------------------------------------------------------------
NOTES = [
    "Bounds are sampled estimates: maxima (minima for lambda_min{M}) over the sampled "
    "configurations, i.e. lower estimates of the suprema the paper assumes over all q; the "
    "sampling is seeded and reproducible.",
    "(31) follows Section 3.4 (lambda_max{A} lambda_max{M} under one root); (39) and Appendix "
    "A print it without roots in the denominator, and P > 0 itself gives "
    "sqrt(lambda_min{Kv} lambda_min{M} / lambda_max{A}) / lambda_max{M} (value in the (31) "
    "note; Section 3.4's form is the stricter one when lambda_max{M} < 1 kg m^2).",
    "(34) is lambda_min{Kv} / (2 lambda_max{Kv}) as in Section 3.4; (39) and Appendix A print "
    "min/min (PAPER-NOTES item 4).",
    "(35) uses lambda_min{F_v} as in Section 3.4; (39) and Appendix A's third bullet print "
    "lambda_max{F_v}. F_v is the plant's viscous friction.",
    "(33) prints ||omega||_M; read as ||omega_d||_M = sup ||omega_d(q)||, the bound of the "
    "desired joint velocity (15) that Section 3.4 uses in -w~^T C(q, w_d) w~ <= k_C "
    "||omega_d||_M ||w~||^2 (the paper never defines it; (10) and (13) bound it by "
    "k_J_pinv v_M1, reported as omega_d_M_bound).",
    "Appendix A (A = eps_a^2 I, K_v = k_v I; (41) prints eps_d) is re-derived from the "
    "conditions as followed here: (42) with C_2 = gamma_2 sqrt(lambda_max{M} / (k_v "
    "lambda_min{M})) (printed lambda_max{M} gamma_2 / sqrt(k_v lambda_min{F_v}): the P > 0 "
    "form of (31) with F_v in place of M); (44) with + gamma_1 (printed - gamma_1; its "
    "denominator is positive exactly when (45) holds); (43), (45), (46) as printed.",
    "J^+ is the controller's damped least-squares pseudoinverse (exactly J^T (J J^T)^-1 away "
    "from singularities); k_J1 (12) is from central differences of it.",
    "The conditions are sufficient, not necessary: gains that fail them may still converge "
    "(the paper's own K_v = 5 N m, A = 1000 1/s fail them on its example).",
]


def tune(
    scn: Any,
    samples: int = 200,
    d: float = 1.0,
    seed: int = 0,
    *,
    neighbourhood: float = 0.05,
    duration: float | None = None,
    safety: float = SAFETY,
) -> TuningReport:
    """Estimate the bounds, evaluate (31)-(39) at the scenario's gains and recommend gains.

    Args:
        scn: a validated :class:`pvfc.config.Scenario` (estimator.type must be ``filter``).
        samples: number of sampled configurations N (>= 2).
        d: the constant d of the set D (36), > 0 [rad/s].
        seed: seed of every random draw (perturbations and directions).
        neighbourhood: std of the perturbations around the visited path [rad] (>= 0).
        duration: simulated time of the sampling run [s]; default the scenario's.
        safety: factor (> 1) of the recommendation over the thresholds.

    Returns:
        The :class:`TuningReport`.

    Raises:
        ConfigError: bad arguments, an estimator other than the paper's filter, or no usable
            configuration; any typed error of :func:`pvfc.runner.build`.
    """
    samples = _check_int(samples, "samples", 2, budget.MAX_TUNE_SAMPLES)
    seed = _check_int(seed, "seed", 0)
    d = _check_positive(d, "d")
    safety = _check_positive(safety, "safety")
    if safety <= 1.0:
        raise ConfigError(f"pvfc tune: safety must be > 1 (a margin over the thresholds); "
                          f"got {safety}")
    if not (isinstance(neighbourhood, (int, float)) and math.isfinite(neighbourhood)
            and neighbourhood >= 0):
        raise ConfigError(f"pvfc tune: neighbourhood must be a finite number >= 0 [rad]; "
                          f"got {neighbourhood!r}")
    if duration is not None:
        duration = _check_positive(duration, "duration")
    if scn.controller.type != "paper":  # capability "tune": the paper's law only
        raise ConfigError(
            f"pvfc tune: controller.type is {scn.controller.type!r}; the conditions (31)-(39) "
            "are those of the paper's law (19)-(20): use controller.type: paper"
        )
    if scn.estimator.type != "filter":
        raise ConfigError(
            f"pvfc tune: estimator.type is {scn.estimator.type!r}; the conditions (31)-(39) are "
            "those of the paper's filter (23)-(24): use estimator.type: filter"
        )
    setup = build(scn)
    rng = np.random.default_rng(seed)
    q_set, sampling = sample_configurations(setup, samples, rng, neighbourhood, duration)
    raw, used, skipped = sampled_bounds(setup, q_set, rng)
    _log.debug("tune %s: %d configurations used, %d skipped", scn.name, used.shape[0], skipped)
    F_v = np.asarray(setup.plant.F_v, dtype=float)
    b = derived_bounds(raw, F_v)
    n = setup.robot.n
    b["n"] = n
    b["sech2_d"] = sech2(d)
    b["omega_d_M_bound"] = b["k_J_pinv"] * b["v_M1"]
    Kv = np.asarray(setup.controller.Kv, dtype=float)
    A = np.asarray(setup.controller.estimator.A, dtype=float)
    b.update(lambda_min_Kv=float(Kv.min()), lambda_max_Kv=float(Kv.max()),
             lambda_min_A=float(A.min()), lambda_max_A=float(A.max()))
    conditions = evaluate_conditions(b, Kv, A, d)
    conditions.insert(0, initial_condition(setup, d))
    rec = recommend(b, d, safety)
    if rec["k_v"] is not None:
        at_rec = evaluate_conditions(b, np.full(n, rec["k_v"]), np.full(n, rec["A"]), d)
        rec["conditions_hold"] = bool(at_rec[-1]["holds"])
        ab = alpha_bounds(b, np.full(n, rec["k_v"]), np.full(n, rec["A"]), d)
        rec["alpha_interval"] = [ab["alpha_38"], ab["alpha_max"]]
        m = b["lambda_min_M"]
        rec["natural_frequency"] = math.sqrt(rec["A"] * rec["k_v"] / m)
        rec["damping_ratio"] = 0.5 * math.sqrt(rec["A"] * m / rec["k_v"])
    sampling.update(
        requested=samples, used=int(used.shape[0]), skipped_undefined=int(skipped), seed=seed,
        directions_per_configuration=DIRECTIONS,
        q_min=used.min(axis=0).tolist(), q_max=used.max(axis=0).tolist(),
    )
    notes = list(NOTES)
    notes.insert(1, (
        f"Configurations: {sampling['on_path']} evenly along a {sampling['simulated_duration']:g}"
        f" s {sampling['simulation_mode']} run of the scenario as configured, "
        f"{sampling['neighbourhood']} perturbed by N(0, {neighbourhood:g}^2) rad per joint; "
        f"{used.shape[0]} used, {skipped} skipped (field or controller undefined)."
    ))
    if sampling["run_diverged"]:
        notes.append("The sampling run diverged: only the configurations visited before the "
                     "blow-up were sampled.")
    if n == 1:
        notes.append("n = 1: C(q, qdot) = 0 for one joint, so k_C = 0.")
    if rec["k_v"] is not None:
        notes.append(
            f"Recommendation: k_v = {safety:g} x the (45) threshold, then eps_a^2 = {safety:g} x "
            f"the largest of (42), (43), (44), (46) at that k_v (binding: {rec['binding']}); "
            "the factor covers configurations between samples. The conditions are evaluated "
            f"again at these gains: {'all hold' if rec['conditions_hold'] else 'NOT all hold'}."
        )
        notes.append(
            "At the recommended gains the joint loop linearised about xi = w~ = 0, s^2 + A s + "
            "A k_v / m with m = lambda_min{M}, has natural frequency omega_n = "
            f"{rec['natural_frequency']:.3g} rad/s and damping ratio zeta = "
            f"{rec['damping_ratio']:.3g}: a continuous-time simulation needs steps well below "
            "1 / omega_n (and simulation.max_joint_speed above the transient when zeta << 1), "
            "a sampled controller a control period far below it."
        )
    else:
        notes.append(f"No recommendation: {rec['reason']}.")
    Kv_auto, A_auto = auto.auto_gains(setup.robot, setup.q0, scn.simulation.mode,
                                      scn.simulation.control_period, scn.sensor.encoder_counts,
                                      scn.sensor.noise_std, field=setup.field,
                                      check_friction=False)
    rec.update(usable_on_arm(rec, setup.robot, scn.simulation.control_period))
    return TuningReport(
        scenario=scn.name or "", robot={"name": setup.robot.name, "dof": n},
        d=d, seed=seed, sampling=sampling, bounds=b,
        gains={"Kv": Kv.tolist(), "A": A.tolist(), "F_v": F_v.tolist(),
               # "auto" (pvfc.auto: chosen from M(q0) and T) or "scenario"
               "Kv_source": setup.chosen.get("Kv", {}).get("source", "scenario"),
               "A_source": setup.chosen.get("A", {}).get("source", "scenario"),
               # what pvfc.auto picks when controller.Kv / controller.A are omitted
               "Kv_auto": np.asarray(Kv_auto, dtype=float).tolist(), "A_auto": float(A_auto)},
        conditions=conditions, recommendation=rec, notes=notes, q_samples=used,
    )


def _check_int(value: Any, name: str, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"pvfc tune: {name} must be an integer >= {minimum}; got {value!r}")
    if maximum is not None and value > maximum:
        raise ConfigError(f"pvfc tune: {name} must be at most {maximum} (pvfc.budget); got "
                          f"{value!r}")
    return int(value)


def _check_positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"pvfc tune: {name} must be a number > 0; got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"pvfc tune: {name} must be finite and > 0; got {value!r}")
    return v


# ------------------------------------------------------------------------------------------
# output
# ------------------------------------------------------------------------------------------
_BOUND_ROWS = (
    ("lambda_min_M", "lambda_min{M} [kg m^2]", "min over samples"),
    ("lambda_max_M", "lambda_max{M} [kg m^2]", ""),
    ("k_C", "k_C (6) [kg m^2]", ""),
    ("k_J", "k_J (9) [m/rad]", ""),
    ("k_J_pinv", "k_J+ (10) [rad/m]", "damped J^+"),
    ("k_J1", "k_J1 (12) [rad/m]", ""),
    ("v_M1", "v_M1 (13) [m/s]", ""),
    ("v_M2", "v_M2 (14) [1/s]", ""),
    ("omega_d_M", "||omega_d||_M [rad/s]", "sup ||omega_d(q)||"),
    ("omega_d_M_bound", "k_J+ v_M1 [rad/s]", "(10)x(13), for comparison"),
    ("k", "k (22) [1/s]", "k_J1 v_M1 + k_J+ v_M2 k_J"),
    ("gamma_1", "gamma_1 (32)", ""),
    ("gamma_2", "gamma_2 (33)", ""),
    ("lambda_min_Fv", "lambda_min{F_v} [N m s/rad]", "plant"),
    ("lambda_max_Fv", "lambda_max{F_v} [N m s/rad]", "plant"),
    ("sech2_d", "sech^2(d)", ""),
)


def _g(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.4g}" if math.isfinite(x) else str(x)
    return str(x)


def format_report(report: TuningReport) -> str:
    """The report as a plain-text table (what ``pvfc tune`` prints)."""
    s = report.sampling
    lines = [
        f"pvfc tune: {report.scenario or 'scenario'} ({report.robot['name']}, "
        f"{report.robot['dof']} DOF), d = {report.d:g}, {s['used']} configurations "
        f"(seed {report.seed})",
        "",
        "Bounds (sampled: maxima/minima over the configurations, lower estimates of the suprema)",
    ]
    w = max(len(r[1]) for r in _BOUND_ROWS)
    for key, label, comment in _BOUND_ROWS:
        lines.append(f"  {label:<{w}}  {_g(report.bounds[key]):>10}  {comment}".rstrip())
    g = report.gains
    lines += [
        "",
        f"Conditions at K_v = {_g_list(g['Kv'])} N m ({g.get('Kv_source', 'scenario')}), "
        f"A = {_g_list(g['A'])} 1/s ({g.get('A_source', 'scenario')}) "
        "(alpha_(38) is the lower bound of alpha; auto: K_v,i = 25 1/s x M_ii(q0), A = 0.3 / T)",
        f"  {'eq.':<5} {'holds':<7} {'lhs':>10}    {'rhs':>10}  condition",
    ]
    for c in report.conditions:
        mark = "yes" if c["holds"] else "NO  <<"
        lines.append(f"  {c['equation']:<5} {mark:<7} {_g(c['lhs']):>10} {c['relation']:>2} "
                     f"{_g(c['rhs']):>10}  {c['description']}")
    lines += [
        "",
        f"Automatic gains (pvfc.auto, used when controller.Kv / controller.A are omitted): "
        f"K_v = {_g_list(g['Kv_auto'])} N m, A = {_g(g['A_auto'])} 1/s",
    ] if "Kv_auto" in g else []
    r = report.recommendation
    lines += ["", "The paper's sufficient gains (Appendix A, A = eps_a^2 I, K_v = k_v I, margin "
              f"x{r['safety']:g}): sufficient, not necessary, and very conservative (sampled "
              "bounds of the whole path; gains far below them converge, e.g. the paper's own)"]
    if r["k_v"] is None:
        lines.append(f"  none: {r.get('reason', '')}")
    else:
        for k, v in r["thresholds"].items():
            lines.append(f"  threshold {k:<14} {_g(v):>10}")
        lines += [
            f"  k_v   = {_g(r['k_v'])} N m",
            f"  eps_a = {_g(r['eps_a'])}, A = eps_a^2 = {_g(r['A'])} 1/s (binding: "
            f"{r['binding']})",
            f"  alpha interval at these gains: ({_g(r['alpha_interval'][0])}, "
            f"{_g(r['alpha_interval'][1])}); conditions hold: {r['conditions_hold']}",
            f"  joint loop at these gains (linearised, m = lambda_min{{M}}): omega_n = "
            f"{_g(r['natural_frequency'])} rad/s, damping ratio {_g(r['damping_ratio'])}",
        ]
        if r.get("usable", True):
            lines.append("  --set " + " --set ".join(r["overrides"]))
        else:
            lines.append("  not usable on an arm: " + "; ".join(r.get("why_not", []))
                         + ". Keep the automatic gains (omit controller.Kv and controller.A) "
                         "or the scenario's; the conditions above show how far they are from "
                         "the sufficient ones.")
    lines += ["", "Notes"]
    lines += [f"  - {note}" for note in report.notes]
    return "\n".join(lines)


def _g_list(values: list[float]) -> str:
    if len(set(values)) == 1:
        return _g(float(values[0]))
    return "[" + ", ".join(_g(float(v)) for v in values) + "]"


def write_json(report: TuningReport, path: str | Path) -> Path:
    """Write :meth:`TuningReport.as_dict` as JSON to ``path`` (strict JSON: no NaN/inf).

    Raises:
        ConfigError: the folder does not exist or the file cannot be written.
    """
    p = Path(path)
    if not p.parent.is_dir():
        raise ConfigError(f"--json {p}: folder {p.parent} does not exist")
    try:
        p.write_text(json.dumps(report.as_dict(), indent=2, allow_nan=False) + "\n")
    except OSError as exc:
        raise ConfigError(f"--json {p}: cannot write the file: {exc.strerror}") from None
    return p


def main(args: Any) -> int:
    """``pvfc tune [SCENARIO] [--set K=V] [--json FILE] [--samples N] [--d D]``.

    Prints the report as a table on stdout and writes it as JSON when ``--json`` is given.

    Returns:
        0 (a report whose conditions fail is still a successful run of the tool).

    Raises:
        PvfcError: (typed) bad input; the CLI prints it on one line and exits 2.
    """
    if args.json is not None and not Path(args.json).parent.is_dir():
        raise ConfigError(f"--json {args.json}: folder {Path(args.json).parent} does not exist")
    _check_int(args.samples, "--samples", 2, budget.MAX_TUNE_SAMPLES)  # before any work
    scn = load_scenario(args.scenario, args.overrides,
                        allow_python=getattr(args, "allow_python", False))
    if not scn.name and args.scenario:
        scn = scn.model_copy(update={"name": Path(args.scenario).stem})
    report = tune(scn, samples=args.samples, d=args.d)
    print(format_report(report))
    if args.json is not None:
        write_json(report, args.json)
    return 0

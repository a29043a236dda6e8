"""What pvfc chooses when a scenario leaves it open: gains, start posture, field placement.

Every choice is deterministic and recorded in ``summary["chosen"]`` (``source: "auto"``).

**Gains** (:func:`auto_gains`), when ``controller.Kv`` / ``controller.A`` are not given:

- K_v,i = kappa M_ii(q0), kappa = :data:`KAPPA` = 25 1/s. For small xi, K_v tanh(xi) ~ K_v xi,
  so joint i's velocity loop M_ii xi' ~ -K_v,i xi has the bandwidth K_v,i / M_ii = kappa on
  every joint, five times a field's usual convergence rate (approach_speed / width = 5 1/s);
  K_v T / M = kappa T = 0.025 << 1 at T = 1 ms keeps the sampled loop far from instability.
  One improvement, shown by the SO-100's jaw (M_ii = 2e-5 kg m^2 beside 0.018 at the shoulder,
  ``tests/test_arms.py``): a very light joint is driven through M^-1 by the heavy joints' loop
  torques, and with its own tiny gain its speed overshot its limit by 16 % at the start; its
  M_ii is floored at :data:`INERTIA_FLOOR` x the heaviest joint's (the overshoot fell to 0.64 x
  the limit), and in sampled mode K_v,i T / M_ii <= :data:`KT_OVER_M` keeps each joint's
  sampled loop stable.
- **The sampled loop's bound** (sampled mode): the joints are coupled through M(q), so the
  per-joint guard is not enough (a 5-link chain with continuous joints had mu_max = 4.17 at
  1 kHz; at T = 20 ms xarm7 had 11.7). The gains are lowered (:func:`bound_gains`: the joints
  of the fastest mode most) until mu_max, the largest eigenvalue of T M(q)^-1 K_v over the
  start posture and the field's region (inverse kinematics along its curve,
  :func:`gain_postures`; the worst :data:`MU_REFINE` of these climbed to the largest mu
  within :data:`MU_NEIGHBOURHOOD` of each joint), is at most :data:`MU_AIM` x mu_bound,
  mu_bound = :data:`MU_STABLE` / (1 + :data:`MU_MARGIN`) = 4/3 (:func:`mu_max`). Not over
  the whole joint space: mu(q) varies a lot (0.17 median, 0.94 largest over random Panda
  postures at T = 4 ms) and the smallest eigenvalue, the slowest mode, falls with the largest
  (their ratio is set by M: ~1/170 on the 5-link chain whatever the diagonal K_v), so a
  whole-space bound (and a margin of 1) made that chain too slow to converge at 1 kHz.
  ``pvfc inspect`` prints mu_max; ``summary["chosen"]["Kv"]["mu_max"]`` records it.

  *Why mu < 2.* Linearise (19) on the plant (2) about the tracked motion (the feedforward
  cancels the model, tanh(xi) ~ xi, friction left out: it only adds damping). With
  omega_tilde = omega_d - qdot, the torque K_v xi_k is held over the period [t_k, t_k + T], so
  omega_tilde_{k+1} = omega_tilde_k - T M^-1 K_v xi_k. T M^-1 K_v is similar to the symmetric
  positive-definite T K_v^1/2 M^-1 K_v^1/2, so it has n real eigenvalues mu > 0 and n
  independent modes; the filter's gain A is the same on every joint (A = alpha / T), so each
  mode decouples. Per mode, with e = omega_tilde and the measured increment
  q_k - q_{k-1} = T (qdot_{k-1} + qdot_k) / 2 (constant acceleration under a held torque):

  * an ideal velocity measurement (xi = e): e_{k+1} = (1 - mu) e_k, stable iff 0 < mu < 2;
  * the filter, implicit form (the default), a = alpha: xi_k (1 + a) = xi_{k-1} +
    a (e_{k-1} + e_k) / 2, i.e. (e, xi)_{k} = F (e, xi)_{k-1} with
    F = [[1, -mu], [a / (1 + a), (1 - a mu / 2) / (1 + a)]],
    det F = (1 + a mu / 2) / (1 + a), trace F = 1 + (1 - a mu / 2) / (1 + a). Jury's test
    (|det F| < 1, |trace F| < 1 + det F) holds iff 0 < mu < 2, for every a = A T > 0;
  * the filter, Euler form: F = [[1, -mu], [a, 1 - a - a mu / 2]], stable iff mu < 2 and
    a < 2.

  So A T does not move the bound of the implicit filter (nor of the Euler one while A T < 2),
  it sets how fast the modes decay near it: the spectral radius is sqrt(det F) =
  sqrt((1 + a mu / 2) / (1 + a)) while the poles are complex, 0.94 per sample at a = 0.3 and
  mu = 1, 0.994 at mu = 1.9, 1 at mu = 2: at the bound the loop stops converging, beyond it
  the tanh keeps the oscillation bounded (torque chatter of +-K_v, exit 3). The margin
  MU_MARGIN = 0.5 (mu <= 4/3) leaves room for the model error of a real arm: a plant whose
  inertia is 1/1.5 of the model's along a mode still has mu < 2 there. Checked in
  ``tests/test_gain_bound.py``: the linearised loop's spectral radius against these closed
  forms, and closed-loop runs at the automatic gains (converge) and at 1.2 x the bound
  mu = 2 (do not). A measurement delay (``sensor.delay``) is not in this analysis and lowers
  the bound.
- **Above the friction** (issue 28, :func:`friction_floor`): where the model has Coulomb
  friction F_c (declared, or identified: ``robot.dynamics``), K_v,i tanh(omega_ref) >= m F_r,i
  with m = :data:`FRICTION_MARGIN` = 2, omega_ref = v / R (the field's nominal speed over the
  arm's reach, :data:`OMEGA_REF_DEFAULT` without a field) and F_r,i the friction the feedback
  must carry: F_c,i where the law does not compensate it, :data:`FRICTION_RESIDUAL` x F_c,i
  where it does. In sampled mode the joints at that floor keep it and the others give way to
  mu_max (:func:`bound_gains` ``floor=``); where both cannot hold :class:`FrictionGainError`
  (exit 2) names the joint. Derivation: docs/dynamics.md, "Gains above the friction".
- A = alpha / T, alpha = :data:`ALPHA` = 0.3 in sampled mode (A T < 1: the filter stays a
  filter, not a backward difference), A = :data:`A_CONTINUOUS` = 300 1/s in continuous mode;
  with an encoder of c counts per revolution, one count Delta = 2 pi / c moves the filter's
  estimate by ~A Delta [rad/s], so A is capped at :data:`XI_PER_COUNT` / Delta: a single count
  then keeps xi within tanh's linear range (tanh(0.25) = 0.98 x 0.25). The same bandwidth rule
  derives every estimator's defaults (issue 26, :mod:`pvfc.estimators.defaults`).

**Start posture** (:func:`start_posture`), when ``robot.q0`` is not given: the robot's reference
posture q_ref (the catalog's, or the middle of each joint range) if it is at least
:data:`LIMIT_MARGIN` of each range away from the limits, sigma_min(J(q_ref)) >= 2 epsilon and,
for a field placed by the scenario, its end effector well away from the field's undefined set
(:func:`field_start_ok`: the paper circle at q_ref of ``paper_2link`` put it at the centre);
otherwise the best of :data:`POSTURE_SAMPLES` postures drawn with a fixed seed from the middle
half of each range ([-pi/2, pi/2] for unlimited joints): the largest sigma_min(J), preferring
postures with the end effector above its base. A given q0 is checked (:func:`check_start`):
inside the limits, and sigma_min(J(q0)) >= epsilon.

**Field placement** (:func:`place_field`), for ``center: auto`` (any curve field with a centre,
and the ``position`` part of a pose field): in the curve's plane (the task plane of a 2-D task;
the plane through the start end-effector position p0 normal to ``normal`` for a 3-D curve), the
centre lies 1.5 x the curve's size (radius, largest semi-axis) from p0, towards the arm's base
(the first moving joint's origin), so the arm starts half a size outside the curve. If that
curve fails the reach check (reachable, undamped for non-redundant arms, every IK solution at
least :data:`PLACEMENT_JOINT_MARGIN` of each range inside the joint limits), the direction turns
in the plane by +90, -90, 180, +45, -45, +135, -135 degrees, in that order; if none fits the
placement is refused (:class:`pvfc.exceptions.UnreachableRegionError`, exit 2).
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pinocchio as pin

from pvfc._scenario import make_field
from pvfc.estimators.defaults import (  # noqa: F401  (their one definition: the bandwidth rule)
    ALPHA,
    XI_PER_COUNT,
    effective_resolution,
)
from pvfc.exceptions import (
    FieldParameterError,
    FieldRegionError,
    InvalidGainError,
    PvfcError,
    RobotError,
    UnreachableRegionError,
)
from pvfc.reach import check_reach
from pvfc.robot.checks import first_outside
from pvfc.robot.model import ConfigMap

#: joint velocity loop bandwidth K_v,i / M_ii [1/s]
KAPPA = 25.0
#: light joints get at least the gain of this fraction of the heaviest joint's inertia
INERTIA_FLOOR = 0.01
#: ... but K_v,i T / M_ii stays at most this (sampled mode)
KT_OVER_M = 0.5
#: the sampled loop's stability bound on the eigenvalues mu of T M(q)^-1 K_v (module docstring)
MU_STABLE = 2.0
#: the automatic gains keep mu_max <= MU_STABLE / (1 + MU_MARGIN)
MU_MARGIN = 0.5
#: the bound the automatic gains keep, MU_STABLE / (1 + MU_MARGIN)
MU_BOUND = MU_STABLE / (1.0 + MU_MARGIN)
#: over the sampled postures, the gains aim at this fraction of MU_BOUND
MU_AIM = 0.9
#: curve points whose inverse kinematics enter mu_max's sample (the field's region)
MU_REGION_POINTS = 12
#: the worst sampled postures refined to a local maximum of mu (:func:`mu_max`)
MU_REFINE = 3
#: at most this many pattern-search sweeps per step size
MU_REFINE_SWEEPS = 3
#: ... within this distance of each joint's sampled position [rad] (the arm's excursions
#: about the postures it is planned to pass through)
MU_NEIGHBOURHOOD = 0.1
#: steps of the mode-weighted lowering of the gains (:func:`bound_gains`)
MU_ITERATIONS = 40
#: the automatic K_v,i tanh(omega_ref) is at least this x the friction the feedback carries
FRICTION_MARGIN = 2.0
#: the share of a compensated Coulomb friction the feedback must still be able to carry (the
#: compensation's error: a joint's friction drifts with temperature and load)
FRICTION_RESIDUAL = 0.25
#: the representative joint speed omega_ref [rad/s] without a field (a tip speed of 0.2 reach/s,
#: the arms table's fields)
OMEGA_REF_DEFAULT = 0.2
#: A in continuous mode [1/s]
A_CONTINUOUS = 300.0
#: the reference posture is used when it is this fraction of each range inside the limits
LIMIT_MARGIN = 0.1
#: a start must be admissible for the field this many field sizes around it
FIELD_CLEARANCE = 0.2
#: postures sampled when q_ref does not qualify
POSTURE_SAMPLES = 256
#: the centre's distance from p0, in curve sizes
PLACEMENT_DISTANCE = 1.5
#: directions tried, degrees from "towards the base", in order
PLACEMENT_TURNS = (0.0, 90.0, -90.0, 180.0, 45.0, -45.0, 135.0, -135.0)
#: IK solutions of an automatic placement stay this fraction of each range inside the limits
PLACEMENT_JOINT_MARGIN = 0.02
#: field types whose ``center`` may be ``auto``
CENTER_TYPES = ("circle", "ellipse", "superellipse", "cassini", "paper_circle", "circle3d",
                "ellipse3d")


class FrictionGainError(InvalidGainError):
    """The automatic K_v cannot stand above a joint's Coulomb friction within mu_max (exit 2)."""


def representative_speed(robot, field=None) -> float:
    """omega_ref = v / R [rad/s]: the field's nominal speed v [m/s] over the arm's reach R [m].

    The joint speed that moves the tip at v on the arm's longest lever; joints on shorter
    levers move faster, so it errs on the slow side (the rule then asks more of the gains).
    :data:`OMEGA_REF_DEFAULT` without a field or with a field at rest (an attractor).
    """
    v = float(getattr(field, "nominal_speed", 0.0) or 0.0) if field is not None else 0.0
    R = arm_reach(robot) if v > 0 else 0.0
    return v / R if v > 0 and R > 0 else OMEGA_REF_DEFAULT


def friction_floor(robot, field=None, coulomb: Any = None) -> np.ndarray:
    """The least automatic K_v,i [N m] the Coulomb friction asks for (n,) (module docstring).

    K_v,i = m F_r,i / tanh(omega_ref): F_r,i = F_c,i (the robot's) where the law's compensation
    ``coulomb`` (n,) [N m] is 0 on joint i, :data:`FRICTION_RESIDUAL` x F_c,i where it is on
    (default: on wherever F_c > 0, the controller's default). Zero without friction.
    """
    fc = np.broadcast_to(np.asarray(getattr(robot, "F_c", 0.0), dtype=float), (robot.n,))
    if not np.any(fc > 0):
        return np.zeros(robot.n)
    comp = fc if coulomb is None else np.broadcast_to(np.asarray(coulomb, float), (robot.n,))
    carried = np.where(comp > 0, FRICTION_RESIDUAL * fc, fc)
    return FRICTION_MARGIN * carried / math.tanh(representative_speed(robot, field))


def _allowed_gain(robot, Kv: np.ndarray, i: int, period: float, postures: np.ndarray) -> float:
    """The largest K_v,i [N m] with the other gains as they are and mu_max <= MU_BOUND.

    mu is increasing in K_v,i; bisection below the diagonal ceiling MU_BOUND / (T (M^-1)_ii)
    (the largest eigenvalue of T K^1/2 M^-1 K^1/2 is at least its diagonal entry).
    """
    qs = np.atleast_2d(postures)
    minv = max(float(np.linalg.inv(robot.mass(q))[i, i]) for q in qs)
    lo, hi = 0.0, MU_BOUND / (period * minv)
    K = np.asarray(Kv, dtype=float).copy()
    for _ in range(20):
        K[i] = 0.5 * (lo + hi)
        if mu_max(robot, K, period, qs, refine=MU_REFINE) <= MU_BOUND:
            lo = K[i]
        else:
            hi = K[i]
    return lo


def _friction_error(robot, plain: np.ndarray, raised: np.ndarray, floor: np.ndarray,
                    period: float, postures: np.ndarray, field=None) -> FrictionGainError:
    """The refusal: the friction-bound joint furthest from what the bound allows, or the set.

    Each joint's allowance is taken with the other joints at ``plain`` (the gains bounded
    without the floor): a joint whose floor is above it cannot hold whatever the others do.
    When every floor holds alone but not together (``raised``, the gains with every floor, keep
    mu_max above the bound), the joints at their floor are named together.
    """
    bound = np.flatnonzero(floor > plain)
    allowed = {int(i): _allowed_gain(robot, plain, int(i), period, postures) for i in bound}
    i = max(bound, key=lambda j: floor[j] / max(allowed[int(j)], 1e-300))
    omega = representative_speed(robot, field)
    rule = (f"K_v tanh(omega_ref) >= {FRICTION_MARGIN:g} x the friction the feedback carries, "
            f"omega_ref = {omega:.3g} rad/s")
    change = ("use a shorter simulation.control_period, declare the joints' armature "
              "(robot.armature, or measure it: pvfc identify), or give controller.Kv")
    bound_text = f"the sampled loop's bound (mu_max <= {MU_BOUND:.3g} at T = {period:g} s)"
    if floor[i] > allowed[int(i)]:
        fc = float(np.asarray(robot.F_c, dtype=float)[i])
        return FrictionGainError(
            f"joint {robot.joint_names[i]!r}: its Coulomb friction F_c = {fc:.3g} N m asks for "
            f"an automatic K_v >= {floor[i]:.3g} N m ({rule}), but {bound_text} allows at most "
            f"{allowed[int(i)]:.3g} N m there; {change}")
    mu = mu_max(robot, raised, period, postures, refine=MU_REFINE)
    names = ", ".join(f"{robot.joint_names[j]!r} ({floor[j]:.3g} N m)" for j in bound)
    return FrictionGainError(
        f"joints {names}: each friction floor of the automatic K_v ({rule}) fits {bound_text} "
        f"alone, not together (mu_max = {mu:.3g}); {change}")


def auto_gains(robot, q0: np.ndarray, mode: str, period: float,
               encoder_counts: int | list[int] | None, noise_std: Any = 0.0,
               postures: np.ndarray | None = None, field=None, coulomb: Any = None,
               check_friction: bool = True) -> tuple[np.ndarray, float]:
    """The automatic (K_v [N m], A [1/s]) of the module docstring.

    Args:
        robot: the :class:`pvfc.robot.Robot`.
        q0: start posture [rad].
        mode: ``"sampled"`` or ``"continuous"``.
        period: control period T [s].
        encoder_counts: counts per revolution (None: ideal; a list: the coarsest is used).
        noise_std: measurement noise sigma [rad]: not used (the bandwidth rule of
            :func:`pvfc.estimators.defaults.bandwidth` counts the resolution only).
        postures: the postures (k, n) [rad] over which the sampled loop's bound mu_max is
            kept (default :func:`gain_postures` without a field: q0 and random postures).
        field: the field (its nominal speed sets omega_ref of :func:`friction_floor`).
        coulomb: the law's Coulomb compensation (n,) [N m] (default: the robot's F_c).
        check_friction: raise where the friction floor and mu_max cannot both hold (else
            return the bounded gains without the floor there; ``pvfc inspect``).

    Raises:
        FrictionGainError: (sampled mode, ``check_friction``) a joint's friction floor is
            above what mu_max <= MU_BOUND allows.
    """
    M = np.diag(robot.mass(q0)).copy()
    Kv = KAPPA * np.maximum(M, INERTIA_FLOOR * float(M.max()))
    floor = friction_floor(robot, field, coulomb)
    if mode != "continuous":
        Kv = np.minimum(Kv, KT_OVER_M * M / period)
        if postures is None:
            postures = gain_postures(robot, q0)
        if np.any(floor > Kv):
            raised = bound_gains(robot, Kv, period, postures, MU_AIM * MU_BOUND, floor=floor)
            if mu_max(robot, raised, period, postures, refine=MU_REFINE) > MU_BOUND * (1 + 1e-9):
                plain = bound_gains(robot, Kv, period, postures, MU_AIM * MU_BOUND)
                if check_friction:
                    raise _friction_error(robot, plain, raised, floor, period, postures, field)
                raised = plain
            Kv = raised
        else:
            Kv = bound_gains(robot, Kv, period, postures, MU_AIM * MU_BOUND)
    else:
        Kv = np.maximum(Kv, floor)
    A = A_CONTINUOUS if mode == "continuous" else ALPHA / period
    delta = None
    if encoder_counts is not None:
        counts = min(encoder_counts) if isinstance(encoder_counts, list) else encoder_counts
        delta = 2.0 * math.pi / counts
    de = effective_resolution(delta, noise_std)
    if de > 0:
        A = min(A, XI_PER_COUNT / de)
    return Kv, float(A)


def mu_max(robot, Kv: np.ndarray, period: float, postures: np.ndarray, refine: int = 0
           ) -> float:
    """Largest eigenvalue mu of T M(q)^-1 K_v over ``postures`` (module docstring).

    The sampled loop (19) with the torque held over T is stable while mu < 2 in every mode.
    mu(q) can peak sharply (on the Panda at T = 4 ms the median over random postures is a
    fifth of the largest), so ``refine`` > 0 climbs from the ``refine`` worst postures by a
    pattern search within :data:`MU_NEIGHBOURHOOD` of each (each joint +-delta, delta halved
    from MU_NEIGHBOURHOOD / 2 to MU_NEIGHBOURHOOD / 16, inside the limits; at most
    :data:`MU_REFINE_SWEEPS` sweeps over the joints per delta).

    Args:
        robot: the :class:`pvfc.robot.Robot`.
        Kv: the joint velocity gains (n,) [N m] (or a scalar).
        period: control period T [s].
        postures: joint positions (k, n) [rad].
        refine: how many of the worst postures to refine (0: the samples' maximum).

    Returns:
        mu_max (dimensionless).
    """
    k = np.sqrt(np.broadcast_to(np.asarray(Kv, dtype=float), (robot.n,)))
    kk = np.outer(k, k)
    model = robot.model
    data = model.createData()
    cmap = ConfigMap(model)

    def mu(q: np.ndarray) -> float:
        # T K^1/2 M^-1 K^1/2 is symmetric and similar to T M^-1 K
        Mi = pin.computeMinverse(model, data, cmap.to_config(q))
        Mi = np.triu(Mi) + np.triu(Mi, 1).T
        return float(np.linalg.eigvalsh(Mi * kk)[-1])

    qs = np.atleast_2d(np.asarray(postures, dtype=float))
    vals = np.array([mu(q) for q in qs])
    best = float(vals.max()) if vals.size else 0.0
    for i in np.argsort(-vals)[:refine]:
        q, v = qs[i].copy(), float(vals[i])
        lo = np.maximum(robot.position_lower, q - MU_NEIGHBOURHOOD)
        hi = np.minimum(robot.position_upper, q + MU_NEIGHBOURHOOD)
        delta = 0.5 * MU_NEIGHBOURHOOD
        while delta >= MU_NEIGHBOURHOOD / 16:
            for _ in range(MU_REFINE_SWEEPS):
                moved = False
                for j in range(robot.n):
                    for sgn in (1.0, -1.0):
                        t = q.copy()
                        t[j] = min(max(t[j] + sgn * delta, lo[j]), hi[j])
                        vt = mu(t)
                        if vt > v:
                            q, v, moved = t, vt, True
                            break  # this joint moved: on to the next
                if not moved:
                    break
            delta *= 0.5
        best = max(best, v)
    return period * best


def _worst_mode(robot, Kv: np.ndarray, postures: np.ndarray) -> tuple[float, np.ndarray]:
    """(lambda_max of K^1/2 M^-1 K^1/2 [1/s] over the postures, its unit eigenvector (n,))."""
    k = np.sqrt(Kv)
    best, vec = -1.0, np.zeros(robot.n)
    for q in postures:
        ev, V = np.linalg.eigh(np.linalg.solve(robot.mass(q), np.diag(k)) * k[:, None])
        if ev[-1] > best:
            best, vec = float(ev[-1]), V[:, -1]
    return best, vec


def bound_gains(robot, Kv: np.ndarray, period: float, postures: np.ndarray, target: float,
                floor: np.ndarray | None = None) -> np.ndarray:
    """Lower the gains K_v (n,) [N m] until mu_max over ``postures`` is at most ``target``.

    The joints taking part in the fastest mode give way, not all of them alike: with u the
    unit eigenvector of that mode, d log mu / d log K_v,i = u_i^2, so the step
    log K_v,i += u_i^2 log(target / mu) / sum_j u_j^4 reaches the target to first order
    with the least change to the joints outside the mode (on TIAGo a uniform factor cut the
    19 kg torso's gain 17 times for the wrist's sake). At most :data:`MU_ITERATIONS` steps
    (each only lowers gains, so mu only falls), then one common factor for what is left,
    with mu refined around the worst postures (:func:`mu_max`).

    ``floor`` (n,) [N m] (issue 28, gains above the friction): no gain goes below it; the
    joints at their floor take no share of a step (the others of the mode give way, the step
    log K_v,i += w_i log(target / mu) / sum_j u_j^2 w_j with w_i = u_i^2 off the floor, 0 on
    it), and the common factor spares them too. The result may then stay above ``target``:
    the caller checks (:func:`auto_gains`).
    """
    Kv = np.asarray(Kv, dtype=float).copy()
    qs = np.atleast_2d(np.asarray(postures, dtype=float))
    if floor is not None:
        floor = np.asarray(floor, dtype=float)
        Kv = np.maximum(Kv, floor)
    for _ in range(MU_ITERATIONS):
        lam, u = _worst_mode(robot, Kv, qs)
        mu = period * lam
        if mu <= target:
            break
        w = u * u
        if floor is None:
            Kv *= np.exp(w * math.log(target / mu) / float(np.sum(w * w)))
            continue
        w = np.where(Kv <= floor * (1 + 1e-12), 0.0, w)
        share = float(np.sum(u * u * w))
        if share <= 1e-12:
            break  # the fastest mode is the floored joints' own
        Kv = np.maximum(Kv * np.exp(w * math.log(target / mu) / share), floor)
    mu = mu_max(robot, Kv, period, qs, refine=MU_REFINE)
    if mu > target:
        Kv = Kv * (target / mu) if floor is None else np.maximum(Kv * (target / mu), floor)
    return Kv


def gain_postures(robot, q0: np.ndarray, field=None, epsilon: float = 0.0) -> np.ndarray:
    """The postures (k, n) [rad] over which the automatic gains keep mu_max.

    The start posture q0 and the inverse kinematics of :data:`MU_REGION_POINTS` points of the
    field's curve (continuation from q0, :func:`pvfc.reach.check_reach`; left out when the
    curve is not reachable: a run then stops at its own check).
    """
    qs = [np.asarray(q0, dtype=float)]
    if field is not None:
        try:
            qs += list(check_reach(robot, field, q0, epsilon, points=MU_REGION_POINTS).q)
        except PvfcError:
            pass
    return np.array(qs)


def sigma_min(robot, q: np.ndarray) -> float:
    """Smallest singular value of the task Jacobian J(q) [m] (pose tasks: mixed units)."""
    return float(np.linalg.svd(robot.jacobian(q), compute_uv=False)[-1])


def _margins_ok(robot, q: np.ndarray, margin: float) -> bool:
    lo, hi = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    fin = np.isfinite(lo) & np.isfinite(hi)
    span = np.where(fin, hi - lo, 0.0)
    return bool(np.all(~fin | ((q >= lo + margin * span) & (q <= hi - margin * span))))


def field_start_ok(field, y: np.ndarray) -> bool:
    """Whether a start at task position y (m,) is well away from the field's undefined set.

    The field must be defined at y (its velocity evaluates, finite) and :meth:`admissible`
    there and at y +- :data:`FIELD_CLEARANCE` x the field's size along each position axis (so
    the paper circle's centre, where the field is undefined, is kept at least 0.2 radii away).
    """
    try:
        y = np.asarray(y, dtype=float)
        if not np.all(np.isfinite(field.velocity(y))):
            return False
        size = float(getattr(field, "size", 0.0) or 0.0)
        pts = [y]
        dim = min(y.size, 3)
        for i in range(dim):
            for sgn in (1.0, -1.0):
                z = y.copy()
                z[i] += sgn * FIELD_CLEARANCE * size
                pts.append(z)
        return all(bool(field.admissible(z)) for z in pts)
    except (PvfcError, ArithmeticError, ValueError):
        return False


def start_posture(robot, epsilon: float, field=None) -> np.ndarray:
    """The automatic start posture (module docstring), shape (n,) [rad].

    Args:
        robot: the :class:`pvfc.robot.Robot`.
        epsilon: the pseudoinverse's damping threshold [m].
        field: the field, when its place is given (not ``center: auto``): a posture qualifies
            only where :func:`field_start_ok` holds at its end-effector position.

    Raises:
        RobotError: no sampled posture has sigma_min(J) >= 2 epsilon (and, with a field,
            starts away from its undefined set).
    """
    need = 2.0 * max(epsilon, 1e-6)

    def ok_field(q: np.ndarray) -> bool:
        return field is None or field_start_ok(field, robot.h(q))

    qr = np.asarray(robot.q_ref, dtype=float)
    if _margins_ok(robot, qr, LIMIT_MARGIN) and sigma_min(robot, qr) >= need and ok_field(qr):
        return qr.copy()
    lo, hi = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    fin = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(fin, 0.5 * (np.where(fin, lo, 0) + np.where(fin, hi, 0)), 0.0)
    half = np.where(fin, 0.25 * (np.where(fin, hi, 0) - np.where(fin, lo, 0)), 0.5 * math.pi)
    rng = np.random.default_rng(0)
    base_z = float(base_position(robot)[2])
    best, best_score = None, -1.0
    for _ in range(POSTURE_SAMPLES):
        q = mid + rng.uniform(-1.0, 1.0, robot.n) * half
        s = sigma_min(robot, q)
        score = s if robot.ee_position(q)[2] >= base_z else 0.5 * s
        if score > best_score and ok_field(q):
            best, best_score = q, score
    if best is None or sigma_min(robot, best) < need:
        where = (" where the field is defined and at least "
                 f"{FIELD_CLEARANCE:g} field sizes from its undefined set") if field else ""
        raise RobotError(
            f"robot {robot.name!r}: no start posture with sigma_min(J) >= {need:g} m{where} "
            f"found among {POSTURE_SAMPLES} postures inside the joint limits; give robot.q0"
        )
    return best


def check_start(robot, q0: np.ndarray, epsilon: float) -> None:
    """Refuse a given q0 outside the joint limits or singular for the task (exit 2).

    Raises:
        RobotError: q0 outside [lower, upper], or sigma_min(J(q0)) < epsilon (damping on) or
            J(q0) rank deficient (damping off).
    """
    lo, hi = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    i = first_outside(q0, lo, hi)
    if i is not None:
        raise RobotError(
            f"robot.q0[{i}] (joint {robot.joint_names[i]!r}) = {q0[i]:.6g} rad is outside its "
            f"limits [{lo[i]:.6g}, {hi[i]:.6g}] rad; give a q0 inside the limits (`pvfc inspect` "
            "lists them) or omit robot.q0 to let pvfc choose one"
        )
    s = sigma_min(robot, q0)
    tol = epsilon if epsilon > 0 else 1e-9
    if s < tol:
        raise RobotError(
            f"robot.q0 = {np.round(q0, 6).tolist()} is singular for the task: sigma_min(J(q0)) = "
            f"{s:.3g} m < controller.damping.epsilon = {epsilon:g} m; move q0 away from the "
            "singularity (bend the elbow, turn the wrist) or omit robot.q0 to let pvfc choose"
        )


def base_position(robot) -> np.ndarray:
    """World position of the first moving joint's origin (the arm's base), shape (3,) [m]."""
    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    return np.asarray(data.oMi[1].translation, dtype=float).copy()


def arm_reach(robot, samples: int = 64) -> float:
    """Largest distance from the base (first joint origin) to the end effector [m] (sampled)."""
    rng = np.random.default_rng(0)
    base = base_position(robot)
    qs = [np.asarray(robot.q_ref, float)] + [robot.random_q(rng) for _ in range(samples)]
    return float(max(np.linalg.norm(robot.ee_position(q) - base) for q in qs))


# ---------------------------------------------------------------------------- field placement
def wants_auto_center(spec: dict[str, Any]) -> bool:
    """Whether a field mapping asks for ``center: auto`` (itself or its pose ``position``)."""
    if spec.get("center") == "auto":
        return True
    pos = spec.get("position")
    return isinstance(pos, dict) and pos.get("center") == "auto"


def _plane(robot, spec: dict[str, Any], p0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two orthonormal in-plane directions (e1 towards the base, e2), in task position coords."""
    base = base_position(robot)
    if p0.size == 2:
        rows = list(robot.task.rows)[:2]
        b = base[rows]
        d = b - p0
        e1 = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-9 else np.array([1.0, 0.0])
        return e1, np.array([-e1[1], e1[0]])
    n = np.asarray(spec.get("normal", (0.0, 0.0, 1.0)), dtype=float)
    n = n / np.linalg.norm(n)
    d = base - p0
    d = d - (d @ n) * n
    if np.linalg.norm(d) < 1e-9:
        d = np.cross(n, [1.0, 0.0, 0.0])
        if np.linalg.norm(d) < 1e-9:
            d = np.cross(n, [0.0, 1.0, 0.0])
    e1 = d / np.linalg.norm(d)
    return e1, np.cross(n, e1)


def _task_part(robot, p: np.ndarray, dim: int) -> np.ndarray:
    """The task-position coordinates of a world point (the task's rows for a 2-D task)."""
    return p[list(robot.task.rows)[:2]] if dim == 2 else p


def place_field(spec: dict[str, Any], robot, q0: np.ndarray, epsilon: float
                ) -> tuple[dict[str, Any], list[float]]:
    """Resolve ``center: auto`` (module docstring).

    Returns:
        (the field mapping with the centre filled in, the centre [m]).

    Raises:
        FieldParameterError: ``center: auto`` on a field type without a centre.
        UnreachableRegionError: no direction gives a curve inside the workspace.
    """
    spec = copy.deepcopy(spec)
    holder, key = (spec, "field") if spec.get("center") == "auto" else (spec["position"],
                                                                         "field.position")
    t = holder.get("type")
    if t not in CENTER_TYPES:
        raise FieldParameterError(
            f"{key}.center: 'auto' places curve fields with a centre ({', '.join(CENTER_TYPES)});"
            f" field type {t!r} needs an explicit centre"
        )
    y0 = robot.h(q0)
    dim = 2 if t in ("circle", "ellipse", "superellipse", "cassini", "paper_circle") else 3
    p0 = y0[:dim]
    holder["center"] = p0.tolist()
    size = float(make_field(spec).size)
    e1, e2 = _plane(robot, holder, p0)
    base = base_position(robot)
    reach = arm_reach(robot)
    tried = []
    for turn in PLACEMENT_TURNS:
        a = math.radians(turn)
        d = math.cos(a) * e1 + math.sin(a) * e2
        c = p0 + PLACEMENT_DISTANCE * size * d
        holder["center"] = [float(x) for x in c]
        field = make_field(spec)
        pts = np.asarray(field.curve_points(64), dtype=float)[:, :dim]
        far = float(np.max(np.linalg.norm(pts - _task_part(robot, base, dim), axis=1)))
        if far > reach:  # cheaper than the inverse kinematics of the reach check
            tried.append(f"{turn:+g} deg: a point {far:.3g} m from the base, beyond the sampled "
                         f"reach {reach:.3g} m")
            continue
        try:
            check_reach(robot, field, q0, epsilon, joint_margin=PLACEMENT_JOINT_MARGIN)
        except FieldRegionError as exc:
            tried.append(f"{turn:+g} deg: {str(exc).split(';')[0]}")
            continue
        return spec, holder["center"]
    raise UnreachableRegionError(
        f"{key}.center: auto: no placement of the curve (size {size:g} m, centre "
        f"{PLACEMENT_DISTANCE:g} sizes from the start end-effector position "
        f"{np.round(p0, 4).tolist()} m) is reachable inside the joint limits from robot.q0 "
        f"({len(tried)} directions tried; first: {tried[0] if tried else '-'}); shrink the "
        "curve, give robot.q0, or give an explicit centre"
    )

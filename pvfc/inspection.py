"""``pvfc inspect ROBOT_OR_URDF_OR_SCENARIO``: what pvfc knows about an arm before a run.

For a catalog name, a URDF file or a scenario file: the joints (type; position, velocity and
effort limits), the frames, the start posture (the scenario's ``robot.q0``, else the one pvfc
would choose, :func:`pvfc.auto.start_posture`), the end-effector pose and sigma_min(J) there,
diag M(q0) and g(q0), the reachable workspace's extent (end-effector positions over
:data:`WORKSPACE_SAMPLES` seeded postures inside the limits), the automatic gains
(:func:`pvfc.auto.auto_gains`) and a suggested field placement (a circle of radius 0.08 x the
reach, ``center: auto``). The model passes the controllable-model check on the way
(:func:`pvfc.robot.checks.check_controllable`, called by the loader): a model that fails it
exits 2 with the reason.

Units: [rad], [m], [rad/s], [N m], [kg m^2]; positions in the robot's world frame.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pvfc import auto
from pvfc._limits import short
from pvfc._scenario import _joint_vector, load_robot_from
from pvfc.config import load_scenario
from pvfc.exceptions import ConfigError, PvfcError
from pvfc.robot import load_robot
from pvfc.robot.model import ConfigMap

#: postures sampled for the workspace extent
WORKSPACE_SAMPLES = 512


def _joint_types(robot) -> list[str]:
    model = robot.model
    out = []
    for j in range(1, model.njoints):
        short = model.joints[j].shortname()
        if "RUBX" in short or "RUBY" in short or "RUBZ" in short or "RevoluteUnbounded" in short:
            out.append("continuous")
        elif short.startswith("JointModelP"):
            out.append("prismatic")
        else:
            out.append("revolute")
    return out


#: units of a joint's position, velocity, effort (and of M_ii, K_v): revolute, prismatic
_UNITS = {False: {"position": "rad", "velocity": "rad/s", "effort": "N m", "inertia": "kg m^2"},
          True: {"position": "m", "velocity": "m/s", "effort": "N", "inertia": "kg"}}


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(float(x)) else None


def inspect_target(target: str, ee_frame: str | None = None, task: str | None = None,
                   overrides: list[str] | None = None, *,
                   allow_python: bool = False) -> dict[str, Any]:
    """The report of ``pvfc inspect`` as a JSON-ready mapping (module docstring).

    Args:
        target: a catalog name, a ``.urdf`` path or a scenario ``.yaml`` path.
        ee_frame: end-effector frame (URDF or catalog robot; a scenario gives its own).
        task: task axes (URDF or catalog robot).
        overrides: ``--set`` overrides of a scenario (refused for a robot or URDF target).
        allow_python: a scenario's ``type: python`` field may name code outside pvfc (see
            :func:`pvfc.config.check_python_fields`).

    Raises:
        PvfcError: unknown robot, unreadable file, a model that fails the controllable check,
            ``--set`` with a target that is not a scenario.
    """
    mode, period, counts, eps, q0 = "sampled", 1e-3, None, 0.02, None
    p = Path(target)
    is_scenario = p.suffix in (".yaml", ".yml")
    if overrides and not is_scenario:
        raise ConfigError(f"--set {short(overrides[0])}: overrides apply to a scenario target "
                          f"(.yaml), not to {short(target)}; use --ee-frame / --task for a "
                          "robot or a URDF")
    if is_scenario:
        scn = load_scenario(p, overrides or [], allow_python=allow_python)
        robot = load_robot_from(scn.robot)
        mode, period = scn.simulation.mode, scn.simulation.control_period
        counts, eps = scn.sensor.encoder_counts, scn.controller.damping.epsilon
        q0 = _joint_vector(scn.robot.q0, robot.n, "robot.q0")
        kind = "scenario"
    elif p.suffix == ".urdf" or p.is_file():
        robot = load_robot(urdf=p, ee_frame=ee_frame, task=task)
        kind = "urdf"
    else:
        robot = load_robot(target, ee_frame=ee_frame, task=task)
        kind = "catalog"
    source = "scenario"
    if q0 is None:
        q0, source = auto.start_posture(robot, eps), "auto"
    else:
        auto.check_start(robot, q0, eps)
    types = _joint_types(robot)
    joints = [
        {"name": n, "type": t, "lower": _num(lo), "upper": _num(hi), "velocity": _num(v),
         "effort": _num(e), "units": _UNITS[t == "prismatic"]}
        for n, t, lo, hi, v, e in zip(robot.joint_names, types, robot.position_lower,
                                      robot.position_upper, robot.velocity_limit,
                                      robot.effort_limit, strict=True)
    ]
    frames = [f.name for f in robot.model.frames
              if f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)]
    # end-effector pose at q0
    data = robot.model.createData()
    qc = ConfigMap(robot.model).to_config(q0)
    pin.framesForwardKinematics(robot.model, data, qc)
    pose = data.oMf[robot.ee_frame_id]
    rpy = pin.rpy.matrixToRpy(pose.rotation)
    rng = np.random.default_rng(0)
    pts = np.array([robot.ee_position(robot.random_q(rng)) for _ in range(WORKSPACE_SAMPLES)]
                   + [robot.ee_position(q0)])
    base = auto.base_position(robot)
    reach = float(np.max(np.linalg.norm(pts - base, axis=1)))
    postures = auto.gain_postures(robot, q0)
    try:
        Kv, A = auto.auto_gains(robot, q0, mode, period, counts, postures=postures)
        friction_error = None
    except auto.FrictionGainError as exc:  # reported, not raised: inspect describes the arm
        friction_error = str(exc)
        Kv, A = auto.auto_gains(robot, q0, mode, period, counts, postures=postures,
                                check_friction=False)
    mu = auto.mu_max(robot, Kv, period, postures, auto.MU_REFINE) if mode != "continuous" else None
    # a suggested placement: a circle of radius 0.08 R with center: auto
    r = round(0.08 * reach, 3)
    spec = ({"type": "circle3d", "center": "auto", "normal": [0.0, 0.0, 1.0], "radius": r}
            if robot.m == 3 and robot.task.kind == "position"
            else {"type": "circle", "center": "auto", "radius": r} if robot.m == 2 else None)
    placement: dict[str, Any] | None = None
    if spec is not None:
        try:
            resolved, center = auto.place_field(spec, robot, q0, eps)
            placement = {"field": {**resolved, "center": [round(c, 4) for c in center]}}
        except PvfcError as exc:
            placement = {"field": spec, "error": " ".join(str(exc).split())}
    return {
        "robot": {"name": robot.name, "input": kind, "dof": robot.n, "ee_frame": robot.ee_frame,
                  "task": "pose" if robot.task.kind == "pose" else "".join(robot.task.axes),
                  "source": robot.source, "locked_joints": list(robot.locked_joints)},
        "joints": joints,
        "frames": frames,
        "q0": {"value": q0.tolist(), "source": source},
        "ee_position": np.asarray(pose.translation).tolist(),
        "ee_rpy": np.asarray(rpy).tolist(),
        "sigma_min": auto.sigma_min(robot, q0),
        "damping_epsilon": eps,
        "mass_diagonal": np.diag(robot.mass(q0)).tolist(),
        "gravity": np.asarray(robot.gravity(q0)).tolist(),
        "workspace": {"min": pts.min(axis=0).tolist(), "max": pts.max(axis=0).tolist(),
                      "reach": reach, "base": base.tolist(), "samples": WORKSPACE_SAMPLES},
        "friction": {**friction_report(robot, Kv), "error": friction_error},
        "auto_gains": {"Kv": Kv.tolist(), "A": A, "mode": mode, "control_period": period,
                       "encoder_counts": counts, "mu_max": mu, "mu_bound": auto.MU_BOUND,
                       "mu_postures": len(postures)},
        "suggested_placement": placement,
    }


#: K_v,i / F_c,i below this is named: the automatic gains' rule (pvfc.auto.friction_floor,
#: docs/dynamics.md "Gains above the friction") keeps K_v,i tanh(omega_ref) >= 2 x the friction
#: the feedback carries, so a margin below 2 cannot carry even the whole friction at saturation
FRICTION_MARGIN = auto.FRICTION_MARGIN


def friction_report(robot, Kv: np.ndarray) -> dict[str, Any]:
    """The joints' friction and armature beside the gains: the friction margin K_v,i / F_c,i.

    K_v tanh(xi) is the law's only feedback and saturates at K_v: where the Coulomb friction
    F_c (declared, or identified: ``robot.dynamics``) is not cancelled, a joint with K_v below
    F_c stalls. The margin is None where F_c = 0. ``floor`` is the automatic rule's least K_v
    (:func:`pvfc.auto.friction_floor`, compensation on, no field: omega_ref =
    :data:`pvfc.auto.OMEGA_REF_DEFAULT`).
    """
    fc = np.asarray(robot.F_c, dtype=float)
    kv = np.broadcast_to(np.asarray(Kv, dtype=float), fc.shape)
    margin = [None if f <= 0 else float(k / f) for k, f in zip(kv, fc, strict=True)]
    low = [j for j, m in zip(robot.joint_names, margin, strict=True)
           if m is not None and m < FRICTION_MARGIN]
    return {"coulomb": fc.tolist(), "viscous": np.asarray(robot.F_v).tolist(),
            "armature": np.asarray(robot.armature).tolist(), "margin": margin,
            "floor": auto.friction_floor(robot).tolist(),
            "margin_needed": FRICTION_MARGIN, "below_margin": low}


def _f(x: Any, fmt: str = ".4g") -> str:
    if x is None:
        return "-"
    if isinstance(x, list):
        return "[" + ", ".join(_f(v, fmt) for v in x) + "]"
    if isinstance(x, float):
        return format(x, fmt)
    return str(x)


def _w(x: Any, unit: str, width: int) -> str:
    """A value with its unit, right-aligned in ``width`` characters ("-": none)."""
    text = "-" if x is None else f"{_f(x)} {unit}"
    return f"{text:>{width}}"


def format_report(rep: dict[str, Any]) -> str:
    """The report as a human-readable table."""
    r = rep["robot"]
    lines = [f"robot {r['name']} ({r['input']}): {r['dof']} DOF, end effector {r['ee_frame']}, "
             f"task {r['task']}", f"  source: {r['source']}", "",
             "joint                           type              lower        upper     "
             "velocity       effort"]
    for j in rep["joints"]:
        u = j.get("units") or _UNITS[False]
        lines.append(f"  {j['name']:<30}{j['type']:<12}{_w(j['lower'], u['position'], 13)}"
                     f"{_w(j['upper'], u['position'], 13)}{_w(j['velocity'], u['velocity'], 13)}"
                     f"{_w(j['effort'], u['effort'], 13)}")
    if rep["robot"].get("locked_joints"):
        lines.append(f"  locked: {', '.join(rep['robot']['locked_joints'])}")
    units = [j.get("units") or _UNITS[False] for j in rep["joints"]]
    mixed = any(j["type"] == "prismatic" for j in rep["joints"])

    def vec(values: list[Any], kind: str, unit: str) -> str:
        """A per-joint vector: ``[...] unit``, or each value with its unit when prismatic."""
        if not mixed or len(values) != len(units):
            return f"{_f(values, '.4g' if kind != 'effort_gain' else '.3g')} {unit}"
        key = "effort" if kind == "effort_gain" else kind
        return "[" + ", ".join(f"{_f(v)} {u[key]}" for v, u in zip(values, units, strict=True)) \
            + "]"

    fr = rep["frames"]
    lines += ["", f"frames ({len(fr)}): " + ", ".join(fr[-12:]) + (" ..." if len(fr) > 12 else "")]
    w = rep["workspace"]
    g = rep["auto_gains"]
    lines += [
        "",
        f"start posture q0 ({rep['q0']['source']}): {vec(rep['q0']['value'], 'position', 'rad')}",
        f"end effector at q0: position {_f(rep['ee_position'])} m, rpy {_f(rep['ee_rpy'])} rad",
        f"sigma_min(J(q0)) = {rep['sigma_min']:.4g} m (damping threshold epsilon = "
        f"{rep['damping_epsilon']:g} m)",
        f"diag M(q0): {vec(rep['mass_diagonal'], 'inertia', 'kg m^2')}",
        f"g(q0): {vec(rep['gravity'], 'effort', 'N m')}",
        f"workspace ({w['samples']} postures): x {_f(w['min'][0])}..{_f(w['max'][0])}, "
        f"y {_f(w['min'][1])}..{_f(w['max'][1])}, z {_f(w['min'][2])}..{_f(w['max'][2])} m; "
        f"reach {w['reach']:.4g} m from the base at {_f(w['base'])}",
        f"automatic gains ({g['mode']}, T = {g['control_period']:g} s, encoder "
        f"{g['encoder_counts'] or 'ideal'}): Kv = {vec(g['Kv'], 'effort_gain', 'N m')}, "
        f"A = {g['A']:.4g} 1/s",
    ]
    if g.get("mu_max") is not None:
        lines.append(f"sampled-loop bound: mu_max = max eig(T M(q)^-1 Kv) = {g['mu_max']:.3g} over "
                     f"{g['mu_postures']} postures (automatic gains keep <= {g['mu_bound']:g}; "
                     "the loop is unstable from 2)")
    fr = rep.get("friction")
    if fr is not None and any(fr["coulomb"]):
        lines.append(
            f"Coulomb friction F_c [N m]: {_f(fr['coulomb'], '.3g')}; friction margin K_v / F_c: "
            f"{_f(fr['margin'], '.3g')}" + (
                f" (below {fr['margin_needed']:g} on {', '.join(fr['below_margin'])}: even "
                "saturated, the feedback cannot carry twice the friction there; the "
                "compensation must cancel it)" if fr["below_margin"] else "")
            + f"; the automatic rule's least K_v: {_f(fr['floor'], '.3g')} N m")
    if fr is not None and fr.get("error"):
        lines.append(f"automatic gains below the friction: {fr['error']}")
    if fr is not None and any(fr["armature"]):
        lines.append(f"armature [kg m^2]: {_f(fr['armature'], '.3g')}")
    pl = rep["suggested_placement"]
    if pl is not None:
        lines.append("suggested field: " + json.dumps(pl["field"])
                     + (f"  (refused: {pl['error']})" if "error" in pl else ""))
    return "\n".join(lines)

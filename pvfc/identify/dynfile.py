"""``dynamics.yaml``: the identified dynamics of an arm, written by ``pvfc identify``.

Read back by ``robot.dynamics: PATH`` (:func:`read_dynamics`, then
:func:`apply_dynamics`). The file is YAML, versioned (``format: pvfc-dynamics-1``), and names
every joint and link::

    format: pvfc-dynamics-1
    robot: panda
    parameters: drive            # what was fitted: all | drive
    condition_number: 12.3       # of the scaled regressor (see pvfc.identify.fit)
    coulomb_smoothing: 0.001     # eps [rad/s] of the friction's sign tanh(q' / eps) (the plant's)
    joints:
      panda_joint1:
        armature: {value: 0.195, std_error: 0.001}   # [kg m^2]
        viscous: {value: 0.21, std_error: 0.002}     # [N m s/rad]
        coulomb: {value: 1.13, std_error: 0.004}     # [N m]
    links:                       # Pinocchio's 10 dynamic parameters of each moving body
      panda_link1:               # (m [kg], m c [kg m], I about the joint frame [kg m^2])
        m: {value: 4.97, std_error: null}            # null: not identified (kept as the model's)
        ...
    unidentifiable: {structural: [...], unexcited: [...]}

It is a file a user hands pvfc, so reading it is bounded and every refusal is a
:class:`~pvfc.exceptions.DynamicsFileError` (exit 2) naming the file, the key and what is valid:
size cap :data:`MAX_BYTES`, pvfc's YAML loader (aliases, depth and size capped), the format
string, joints and links by name (unknown or missing ones refused), finite numbers, armature
and friction >= 0, and the resulting model must pass the controllable-model check.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from pvfc.exceptions import DynamicsFileError

FORMAT = "pvfc-dynamics-1"
#: largest dynamics file read [bytes] (a 7-joint file is ~10 kB)
MAX_BYTES = 1 << 20
_DRIVE_UNITS = {"armature": "kg m^2", "viscous": "N m s/rad", "coulomb": "N m"}


def _entry(value: float, se: float) -> dict[str, Any]:
    return {"value": float(value), "std_error": None if not math.isfinite(se) else float(se)}


def dynamics_document(robot: Any, fit: Any, mode: str, source: dict[str, Any],
                      coulomb_smoothing: float | None = None) -> dict[str, Any]:
    """The mapping written as ``dynamics.yaml`` for a :class:`pvfc.identify.fit.Fit`.

    ``coulomb_smoothing``: the eps [rad/s] of the smooth sign that models the plant's Coulomb
    friction (declared by the plant, :attr:`pvfc.sim.plant_base.PlantBase.friction_smoothing`:
    the smoothing of the data hides it from the fit); None leaves it out.
    """
    from pvfc.identify.fit import DRIVE, INERTIAL
    from pvfc.sim.mismatch import moving_links

    n = robot.n
    th, se = fit.theta, fit.std_error
    joints = {}
    for i, name in enumerate(robot.joint_names):
        joints[name] = {kind: _entry(th[(10 + k) * n + i], se[(10 + k) * n + i])
                        for k, kind in enumerate(DRIVE)}
    links = {}
    for i, link in enumerate(moving_links(robot)):
        links[link] = {p: _entry(th[10 * i + k], se[10 * i + k]) for k, p in enumerate(INERTIAL)}
    return {
        "format": FORMAT,
        "robot": robot.name,
        "parameters": mode,
        "condition_number": (float(fit.condition_number)
                             if math.isfinite(fit.condition_number) else None),
        "rows": int(fit.rows),
        "residual_rms": {j: float(v) for j, v in zip(robot.joint_names, fit.residual_rms,
                                                     strict=True)},
        "physically_projected": bool(fit.projected),
        **({} if coulomb_smoothing is None else {"coulomb_smoothing": float(coulomb_smoothing)}),
        "source": source,
        "joints": joints,
        "links": links,
        "unidentifiable": {"structural": list(fit.structural),
                           "unexcited": list(fit.unexcited)},
    }


def write_dynamics(path: Path, document: dict[str, Any]) -> None:
    """Write ``document`` as YAML to ``path`` atomically (a reader sees all of it or nothing)."""
    import yaml

    from pvfc._atomic import atomic_open

    with atomic_open(path, "w") as fh:
        fh.write("# pvfc identify: identified dynamics (read back with robot.dynamics: PATH)\n")
        yaml.safe_dump(document, fh, sort_keys=False, default_flow_style=None, width=100)


class Dynamics:
    """What a dynamics file sets on a robot (each None when the file does not give it).

    Attributes:
        armature: (n,) [kg m^2]; F_v: (n,) [N m s/rad]; F_c: (n,) [N m];
        inertias: (n, 10) Pinocchio dynamic parameters per moving body, or None;
        coulomb_smoothing: eps [rad/s] of the smooth sign, or None;
        source: the file, for messages.
    """

    def __init__(self, armature, F_v, F_c, inertias, source: str,
                 coulomb_smoothing: float | None = None) -> None:
        self.armature, self.F_v, self.F_c, self.inertias = armature, F_v, F_c, inertias
        self.coulomb_smoothing = coulomb_smoothing
        self.source = source


def _number(value: Any, where: str) -> float:
    if isinstance(value, dict):
        if "value" not in value:
            raise DynamicsFileError(f"{where}: needs a 'value' (and optionally 'std_error')")
        unknown = set(value) - {"value", "std_error"}
        if unknown:
            raise DynamicsFileError(f"{where}: unknown key {sorted(unknown)[0]!r}; valid: value, "
                                    "std_error")
        value = value["value"]
    if isinstance(value, bool) or not isinstance(value, int | float):
        from pvfc._limits import short

        raise DynamicsFileError(f"{where}: must be a number; got {short(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise DynamicsFileError(f"{where}: must be finite; got {v}")
    return v


def read_dynamics(path: str | Path, robot: Any) -> Dynamics:
    """Read and validate a dynamics file for ``robot`` (module docstring).

    Args:
        path: the file (``robot.dynamics``).
        robot: the robot it is applied to (joint and link names).

    Raises:
        DynamicsFileError: anything that does not fit, one line naming the key.
    """
    from pvfc._limits import decode_text, load_yaml, read_capped, short
    from pvfc.exceptions import ConfigError
    from pvfc.identify.fit import DRIVE, INERTIAL
    from pvfc.sim.mismatch import moving_links

    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise DynamicsFileError(f"robot.dynamics: {short(src)} is not a file; give the "
                                "dynamics.yaml written by `pvfc identify`")
    try:
        text = decode_text(read_capped(p, MAX_BYTES, "dynamics file"), src)
        doc = load_yaml(text, src)
    except DynamicsFileError:
        raise
    except ConfigError as exc:
        raise DynamicsFileError(str(exc)) from None
    if not isinstance(doc, dict):
        raise DynamicsFileError(f"{src}: a dynamics file is a mapping with format: {FORMAT}")
    fmt = doc.get("format")
    if fmt != FORMAT:
        raise DynamicsFileError(f"{src}: format is {short(fmt)}; this pvfc reads {FORMAT!r}")
    n = robot.n
    joints = doc.get("joints")
    if not isinstance(joints, dict):
        raise DynamicsFileError(f"{src}: joints: needs a mapping joint name -> armature, "
                                "viscous, coulomb")
    valid = list(robot.joint_names)
    for name in joints:
        if name not in valid:
            raise DynamicsFileError(f"{src}: joints.{short(name)}: not a joint of "
                                    f"{robot.name!r}; valid: {', '.join(valid)}")
    missing = [j for j in valid if j not in joints]
    if missing:
        raise DynamicsFileError(f"{src}: joints: {', '.join(missing)} missing (the file must "
                                f"name every joint of {robot.name!r})")
    drive = {k: np.zeros(n) for k in DRIVE}
    for i, name in enumerate(valid):
        entry = joints[name]
        if not isinstance(entry, dict):
            raise DynamicsFileError(f"{src}: joints.{name}: needs a mapping with "
                                    f"{', '.join(DRIVE)}")
        unknown = set(entry) - set(DRIVE)
        if unknown:
            raise DynamicsFileError(f"{src}: joints.{name}.{short(sorted(map(str, unknown))[0])}"
                                    f": unknown key; valid: {', '.join(DRIVE)}")
        for kind in DRIVE:
            if kind not in entry:
                raise DynamicsFileError(f"{src}: joints.{name}.{kind}: missing "
                                        f"[{_DRIVE_UNITS[kind]}]")
            v = _number(entry[kind], f"{src}: joints.{name}.{kind}")
            if v < 0:
                raise DynamicsFileError(f"{src}: joints.{name}.{kind} = {v:g} "
                                        f"{_DRIVE_UNITS[kind]}; it must be >= 0")
            drive[kind][i] = v
    inertias = None
    links = doc.get("links")
    if links is not None:
        if not isinstance(links, dict):
            raise DynamicsFileError(f"{src}: links: needs a mapping link name -> parameters")
        names = moving_links(robot)
        for name in links:
            if name not in names:
                raise DynamicsFileError(f"{src}: links.{short(name)}: not a moving link of "
                                        f"{robot.name!r}; valid: {', '.join(names)}")
        inertias = np.array([np.asarray(robot.model.inertias[j].toDynamicParameters()).ravel()
                             for j in range(1, robot.model.njoints)])
        for i, name in enumerate(names):
            entry = links.get(name)
            if entry is None:
                continue
            if not isinstance(entry, dict):
                raise DynamicsFileError(f"{src}: links.{name}: needs a mapping of "
                                        f"{', '.join(INERTIAL)}")
            unknown = set(entry) - set(INERTIAL)
            if unknown:
                raise DynamicsFileError(
                    f"{src}: links.{name}.{short(sorted(map(str, unknown))[0])}: unknown key; "
                    f"valid: {', '.join(INERTIAL)}")
            for k, pname in enumerate(INERTIAL):
                if pname in entry:
                    inertias[i, k] = _number(entry[pname], f"{src}: links.{name}.{pname}")
            if inertias[i, 0] <= 0:
                raise DynamicsFileError(f"{src}: links.{name}.m = {inertias[i, 0]:g} kg; a "
                                        "moving body's mass is > 0")
    eps = doc.get("coulomb_smoothing")
    if eps is not None:
        eps = _number(eps, f"{src}: coulomb_smoothing")
        if eps <= 0:
            raise DynamicsFileError(f"{src}: coulomb_smoothing = {eps:g} rad/s; it must be > 0")
    return Dynamics(drive["armature"], drive["viscous"], drive["coulomb"], inertias, src, eps)


def apply_dynamics(robot: Any, dyn: Dynamics, *, keep_viscous: bool = False,
                   keep_coulomb: bool = False, keep_armature: bool = False) -> Any:
    """``robot`` with the file's armature, friction and inertias (the ``keep_*`` ones kept).

    Raises:
        DynamicsFileError: the resulting model is not physical (the controllable-model check).
    """
    from pvfc.exceptions import PvfcError

    try:
        return robot.with_dynamics(
            armature=None if keep_armature else dyn.armature,
            F_v=None if keep_viscous else dyn.F_v,
            F_c=None if keep_coulomb else dyn.F_c,
            inertias=dyn.inertias, coulomb_smoothing=(None if keep_coulomb
                                                      else dyn.coulomb_smoothing),
            label=f"{robot.name} with {dyn.source}")
    except PvfcError as exc:
        raise DynamicsFileError(f"robot.dynamics: {exc}") from None

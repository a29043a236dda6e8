"""Model error: a simulated arm that differs from the controller's model (``plant.mismatch``).

The law (19) cancels M, C, g and F_v with the controller's *nominal* model; the plant may carry
errors in every link's mass, rotational inertia and centre of mass, and in the joint friction:

* ``mass: e`` -- mass m -> (1 + e) m **and** the rotational inertia about the centre of mass
  scaled by the same factor (the body stays physical: a denser body of the same shape);
* ``inertia: e`` -- rotational inertia about the centre of mass -> (1 + e) I, mass kept;
* ``com: d`` -- centre of mass moved by d [m] (3,) in the link's frame (the child frame of its
  joint, as in the URDF), mass and rotational inertia about the centre of mass kept;
* ``friction: e`` -- each joint's F_v and F_c -> (1 + u) times, u uniform in +-e (random only);
  ``plant.friction_scale`` multiplies every joint's friction by one factor;
* ``armature: e`` -- each joint's rotor inertia I_a -> (1 + u) times, u uniform in +-e (random
  only; kind 4); ``plant.armature`` sets the plant's armature outright [kg m^2].

Each of mass / inertia / com is either a number a (random: one draw per moving link, uniform in
+-a, per axis for com) or a mapping link name -> value, with ``"*"`` for every moving link not
named. Links are the moving bodies of the reduced model (fixed children merged): a link merged
into its moving parent by a fixed joint names that body. Random draws come from
``numpy.random.default_rng([seed, kind])`` (kind 0 mass, 1 inertia, 2 com, 3 friction), in the
joint order, so changing one kind does not change the others' draws. Every mismatched model
passes the controllable-model check (:func:`pvfc.robot.checks.check_controllable`) at the
robot's reference posture, else :class:`~pvfc.exceptions.UncontrollableModelError` (exit 2).

Zero errors give the nominal inertias bit for bit (x * 1.0 and c + 0.0 are exact).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from pvfc.exceptions import ConfigError

KINDS = ("mass", "inertia", "com", "friction", "armature")


def moving_links(robot) -> list[str]:
    """Link names of the moving bodies, one per joint in pvfc's joint order."""
    import pinocchio as pin

    model = robot.model
    out = []
    for j in range(1, model.njoints):
        names = [f.name for f in model.frames
                 if f.type == pin.FrameType.BODY and f.parentJoint == j]
        out.append(names[0] if names else model.names[j])
    return out


def _link_index(robot) -> dict[str, int]:
    """Every BODY frame name -> index (0-based) of the moving body it belongs to."""
    import pinocchio as pin

    table = {}
    for f in robot.model.frames:
        if f.type == pin.FrameType.BODY and f.parentJoint > 0:
            table.setdefault(f.name, f.parentJoint - 1)
    return table


def _per_link(robot, value: Any, kind: str, seed: int, width: int) -> np.ndarray | None:
    """The (n, width) errors of one kind, or None when not given."""
    if value is None:
        return None
    n = robot.n
    if isinstance(value, Mapping):
        links = _link_index(robot)
        out = np.zeros((n, width))
        default = value.get("*")
        if default is not None:
            out[:] = np.broadcast_to(np.asarray(default, dtype=float), (width,))
        for name, v in value.items():
            if name == "*":
                continue
            if name not in links:
                raise ConfigError(
                    f"plant.mismatch.{kind}: {name!r} is not a moving link of {robot.name!r}; "
                    f"valid: '*', {', '.join(map(repr, moving_links(robot)))}"
                )
            arr = np.asarray(v, dtype=float).reshape(-1)
            if arr.size != width:
                raise ConfigError(f"plant.mismatch.{kind}.{name}: needs {width} value(s) "
                                  f"({'[dx, dy, dz] m' if width == 3 else 'relative error'}); "
                                  f"got {arr.tolist()}")
            out[links[name]] = arr
        return out
    a = float(value)
    if not np.isfinite(a) or a < 0:
        raise ConfigError(f"plant.mismatch.{kind}: a random amplitude must be finite and >= 0; "
                          f"got {value}")
    rng = np.random.default_rng([int(seed), KINDS.index(kind)])
    return rng.uniform(-a, a, size=(n, width))


def mismatched_robot(robot, mass=None, inertia=None, com=None, seed: int = 0):
    """The plant's robot: ``robot`` with per-link mass, inertia and centre-of-mass errors.

    Args:
        robot: the nominal :class:`pvfc.robot.Robot` (the controller's model).
        mass: relative mass error (number: random +-; mapping link -> value).
        inertia: relative rotational-inertia error (as mass).
        com: centre-of-mass offset [m] (number: random per axis +-; mapping link -> [dx, dy, dz]).
        seed: seed of the random draws.

    Returns:
        ``robot`` itself when no error is given, else a new Robot (same joints, limits, task).

    Raises:
        ConfigError: unknown link, wrong shape, relative error <= -1.
        UncontrollableModelError: the mismatched model is not physical.
    """
    import pinocchio as pin

    em = _per_link(robot, mass, "mass", seed, 1)
    ei = _per_link(robot, inertia, "inertia", seed, 1)
    ec = _per_link(robot, com, "com", seed, 3)
    if em is None and ei is None and ec is None:
        return robot
    for kind, e in (("mass", em), ("inertia", ei)):
        if e is not None and np.any(e <= -1.0):
            raise ConfigError(f"plant.mismatch.{kind}: a relative error must be > -1 (the body "
                              f"keeps a positive {kind}); got {e.min():.6g}")
    model = robot.model.copy()
    for i in range(robot.n):
        old = model.inertias[i + 1]
        fm = 1.0 + (float(em[i, 0]) if em is not None else 0.0)
        fi = fm * (1.0 + (float(ei[i, 0]) if ei is not None else 0.0))
        lever = np.array(old.lever) + (ec[i] if ec is not None else 0.0)
        model.inertias[i + 1] = pin.Inertia(old.mass * fm, lever, np.array(old.inertia) * fi)
    return robot.with_model(model, f"{robot.name}+mismatch",
                            label=f"{robot.name} (plant.mismatch)")


def plant_armature(robot, armature=None, random: float | None = None, seed: int = 0):
    """The plant's robot with its armature (n,) [kg m^2]: given, else the model's, x (1 + u).

    ``armature`` replaces the robot's (absolute, plant only); ``random`` draws u uniform in
    +-random per joint (kind ``armature``). Returns ``robot`` itself when neither is given.
    """
    if armature is None and random is None:
        return robot
    n = robot.n
    a = robot.armature if armature is None else armature
    try:
        a = np.broadcast_to(np.asarray(a, dtype=float), (n,)).copy()
    except ValueError:
        raise ConfigError(f"plant.armature: needs 1 or {n} values (one per joint) [kg m^2]; got "
                          f"{np.size(a)}") from None
    if random is not None:
        a = a * (1.0 + np.random.default_rng([int(seed), KINDS.index("armature")]).uniform(
            -random, random, n))
    return robot.with_dynamics(armature=a, name=f"{robot.name}+armature",
                               label=f"{robot.name} (plant.armature)")


def plant_friction(F: np.ndarray, scale: float = 1.0, random: float | None = None,
                   seed: int = 0) -> np.ndarray:
    """Plant friction (n,) = scale x (1 + u) x F with u uniform in +-random per joint (or 0)."""
    F = np.asarray(F, dtype=float)
    if random is None:
        return F if scale == 1.0 else F * scale
    u = np.random.default_rng([int(seed), KINDS.index("friction")]).uniform(
        -random, random, F.shape)
    return F * scale * (1.0 + u)

"""pvfc from Python: run a scenario, load one, build a controller with the automatic gains.

The three functions are re-exported by the package (``pvfc.run``, ``pvfc.load_scenario``,
``pvfc.make_controller``) and imported on first use, so ``import pvfc`` stays cheap::

    import pvfc

    result = pvfc.run("fields/paper_circle.yaml", {"simulation.duration": 1.0})
    print(result.summary["contour_error_rms"], result.summary["converged"])
    df = result.to_dataframe()          # needs pandas: pip install 'pvfc[pandas]'

Overrides are the dotted keys of ``pvfc run --set`` (``controller.Kv``, ``field.radius``,
``simulation.duration``...), with Python values instead of YAML text. Errors are the typed
:class:`~pvfc.exceptions.PvfcError` subclasses that the CLI reports as exit 2.
"""

from __future__ import annotations

import copy
import types
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pvfc._limits import short
from pvfc.exceptions import ConfigError

#: the default ``overrides`` (an immutable empty mapping, not a shared mutable ``{}``)
NO_OVERRIDES: Mapping[str, Any] = types.MappingProxyType({})

__all__ = ["load_scenario", "make_controller", "run"]


def _plain(value: Any) -> Any:
    """NumPy arrays and scalars as Python lists and numbers (what the scenario schema takes)."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _apply(data: dict[str, Any], overrides: Mapping[str, Any] | Sequence[str]) -> None:
    from pvfc.config import apply_overrides, set_key

    if isinstance(overrides, str):
        raise ConfigError(f"overrides: {short(overrides)} is one string; give a mapping "
                          "{'controller.Kv': 5.0, ...} (or a list of 'KEY=VALUE' strings)")
    if not isinstance(overrides, Mapping):
        items = list(overrides)
        if not all(isinstance(i, str) for i in items):
            raise ConfigError("overrides: give a mapping of dotted keys to values, e.g. "
                              "{'simulation.duration': 1.0}, or a list of 'KEY=VALUE' strings")
        apply_overrides(data, items)
        return
    for key, value in overrides.items():
        if not isinstance(key, str) or not key.strip() or any(
                not part for part in key.strip().split(".")):
            raise ConfigError(f"overrides: {short(key)} is not a dotted scenario key such as "
                              "'controller.Kv' or 'simulation.duration'")
        set_key(data, key.strip(), copy.deepcopy(_plain(value)), option="overrides")


def load_scenario(scenario: Any = None,
                  overrides: Mapping[str, Any] | Sequence[str] = NO_OVERRIDES):
    """Read (or take), override and validate a scenario.

    Args:
        scenario: a YAML file path (``str`` or :class:`~pathlib.Path`; relative ``robot.urdf``,
            ``package_dirs`` and a learned field's ``file`` resolve against its folder), a
            scenario mapping (as the YAML would parse; relative paths against the working
            directory), a :class:`pvfc.config.Scenario`, or ``None``: the paper's example
            (``fields/paper_circle.yaml``).
        overrides: dotted keys as ``--set`` takes them -> Python values, e.g.
            ``{"controller.Kv": 5.0, "simulation.duration": 1.0}`` (NumPy arrays become
            lists); a list of ``"KEY=VALUE"`` strings is parsed as ``--set`` would (YAML).

    Returns:
        The validated :class:`pvfc.config.Scenario`.

    Raises:
        ConfigError: a missing or malformed file, an unknown key, a wrong type or range (the
            message names the key path and what is valid).
    """
    from pvfc import config

    if scenario is None or isinstance(scenario, str | Path):
        if not overrides:
            return config.load_scenario(scenario)
        path = config.data_dir("fields") / "paper_circle.yaml" if scenario is None \
            else Path(scenario)
        data = config.read_yaml(path)
        config._resolve_paths(data, Path(path).resolve().parent)
        source = Path(path).name
    elif isinstance(scenario, config.Scenario):
        data, source = scenario.model_dump(mode="python"), scenario.name or "scenario"
    elif isinstance(scenario, Mapping):
        data, source = copy.deepcopy(_plain(dict(scenario))), "scenario"
    else:
        raise ConfigError(f"scenario: {short(scenario)} ({type(scenario).__name__}) is not a "
                          "scenario; give a YAML path, a mapping, a pvfc.config.Scenario or None "
                          "(the paper's example)")
    _apply(data, overrides)
    return config.parse_scenario(data, source=source)


def run(scenario_or_path: Any = None,
        overrides: Mapping[str, Any] | Sequence[str] = NO_OVERRIDES, *,
        out: str | Path | None = None,
        progress: Callable[[float], None] | None = None):
    """Run a scenario as ``pvfc run`` does and return its :class:`~pvfc.result.Result`.

    Args:
        scenario_or_path: as :func:`load_scenario` takes it (a path, a mapping, a
            ``Scenario``, or ``None`` for the paper's example).
        overrides: dotted keys -> values, as :func:`load_scenario`.
        out: an output folder: the run's files are written there as ``pvfc run --out`` writes
            them (``summary.json``, ``trajectory.csv``, plots...); ``None`` writes nothing.
        progress: called with the fraction done in [0, 1] during the simulation.

    Returns:
        The run's :class:`~pvfc.result.Result`, with ``result.summary`` the ``summary.json``
        mapping (``converged``, ``verdict``, ``contour_error_rms`` [m], what pvfc chose under
        ``chosen``...). A run that diverged or failed its verdict is returned too
        (``result.diverged``, ``result.summary["verdict"]["passed"]``): only bad input raises.

    Raises:
        PvfcError: bad input (scenario, robot, field, gains, output folder), before anything
            is simulated or written.
        OSError: the outputs could not be written into ``out``.
    """
    from pvfc import runner

    scn = load_scenario(scenario_or_path, overrides)
    outcome = runner.run(scn, out, progress)
    outcome.result.summary = outcome.summary
    return outcome.result


def make_controller(robot, field, control_period: float, *, estimator: Any = "filter",
                    q0: Any = None, mode: str = "sampled", encoder_counts: Any = None,
                    Kv: Any = None, A: Any = None, **options: Any):
    """A :class:`~pvfc.controller.VelocityFieldController` with ``pvfc run``'s automatic gains.

    The gains are those ``pvfc run`` picks when a scenario omits ``controller.Kv`` and
    ``controller.A`` (:func:`pvfc.auto.auto_gains`): K_v = 25 1/s x M_ii(q0) [N m], capped
    at 0.5 M_ii / T in sampled mode, and A = 0.3 / T [1/s] (300 1/s continuous), capped by the
    encoder resolution.

    Args:
        robot: a :class:`pvfc.robot.Robot` (e.g. ``pvfc.robot.load_robot("panda")``).
        field: a :class:`pvfc.fields.Field` of the robot's task dimension.
        control_period: the control period T of your loop [s].
        estimator: an estimator type (``"filter"``, ``"dirty_derivative"``, ... see
            ``pvfc estimators``; built with A for the two that take it) or an
            :class:`pvfc.estimators.Estimator` (used as is).
        q0: the posture the gains are computed at [rad] (your arm's start); ``None``: the
            start posture pvfc would choose (:func:`pvfc.auto.start_posture`).
        mode: ``"sampled"`` (a loop at period T) or ``"continuous"``.
        encoder_counts: counts per revolution of your encoders (None: ideal), caps A.
        Kv: give K_v [N m] yourself (scalar or per joint) instead of the automatic one.
        A: give the estimator gain A [1/s] yourself instead of the automatic one.
        **options: the controller's keyword options (``torque_limit``, ``damping``,
            ``velocity_limit``, ``nullspace_gain``...).

    Raises:
        PvfcError: a non-positive or non-finite control period, a q0 of the wrong length or
            where the law is undefined, bad gains or options.
    """
    import math

    from pvfc import auto, estimators
    from pvfc.controller import VelocityFieldController
    from pvfc.dls import DEFAULT_DAMPING, Damping

    try:
        period = float(control_period)
    except (TypeError, ValueError):
        period = float("nan")
    if not (math.isfinite(period) and period > 0):
        raise ConfigError(f"control_period: {short(control_period)} must be a period > 0 [s]")
    if mode not in ("sampled", "continuous"):
        raise ConfigError(f"mode: {short(mode)}; valid: 'sampled', 'continuous'")
    eps = Damping(*options.get("damping", DEFAULT_DAMPING)).epsilon
    if q0 is None:
        q0 = auto.start_posture(robot, eps)
    else:
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (robot.n,) or not np.all(np.isfinite(q0)):
            raise ConfigError(f"q0: needs {robot.n} finite values (one per joint) [rad]; got "
                              f"{short(q0.tolist())}")
    Kv_auto, A_auto = auto.auto_gains(robot, q0, mode, period, encoder_counts, field=field,
                                      coulomb=options.get("coulomb"), check_friction=Kv is None)
    Kv = Kv_auto if Kv is None else Kv
    A = A_auto if A is None else A
    if isinstance(estimator, str):
        spec: dict[str, Any] = {"type": estimator}
        if estimator in ("filter", "dirty_derivative"):
            spec["A"] = A
        est = estimators.make(spec, robot.n,
                              continuous_joints=getattr(robot, "continuous", None))
    else:
        est = estimator
    return VelocityFieldController(robot, field, est, Kv, **options)

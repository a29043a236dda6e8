"""The cells of a sweep: planning them from a grid, running one in-process.

A cell is one grid point with one initial state (:class:`CellSpec`); :func:`plan_cells` lists
and validates them, :func:`run_cell` runs one through :func:`pvfc.runner.run` and returns its
``results.csv`` row (the Dask task of :mod:`pvfc.sweep.execution`, also callable in a plain
loop).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import logging
import math
import os
import socket
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from pvfc import budget
from pvfc._resources import data_dir
from pvfc.auto import start_posture
from pvfc.config import (
    apply_overrides,
    check_python_fields,
    parse_scenario,
    read_yaml,
    set_key,
)
from pvfc.exceptions import ConfigError, DivergenceError, PvfcError, SweepError
from pvfc.runner import load_robot_from, run
from pvfc.sweep.columns import DEFAULT_Q0_SPREAD, LIST_METRICS, SCALAR_METRICS
from pvfc.sweep.grid import canonical, check_grid, describe

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CellSpec:
    """One cell of a sweep: what :func:`run_cell` needs, picklable.

    Attributes:
        cell_id: stable id, 16 hex digits (see :func:`cell_id`).
        cell: run index in the sweep's order.
        combo: index of the grid point (the first grid key varies slowest).
        overrides: the grid overrides ``(key, value)``, in grid order.
        sample: index of the random initial state, or ``None`` for the scenario's own state.
        seed: the sweep's seed (used with ``sample``).
        q0_spread: half-width of the uniform q0 perturbation [rad] ([m] for prismatic joints).
        base: the scenario mapping with the sweep's ``--set`` overrides applied (before the
            grid overrides).
        source: the scenario's file name, for messages.
    """

    cell_id: str
    cell: int
    combo: int
    overrides: tuple[tuple[str, Any], ...]
    sample: int | None
    seed: int
    q0_spread: float
    base: dict[str, Any] = field(repr=False)
    source: str = ""


def cell_id(overrides: Mapping[str, Any], sample: int | None, seed: int = 0,
            q0_spread: float = DEFAULT_Q0_SPREAD) -> str:
    """Return the stable id of a cell: 16 hex digits of the SHA-256 of its overrides and sample.

    The key order of ``overrides`` does not matter; ``seed`` and ``q0_spread`` enter only when
    ``sample`` is not ``None`` (they define its initial state).
    """
    ident: dict[str, Any] = {"overrides": dict(sorted(overrides.items()))}
    if sample is not None:
        ident.update(sample=int(sample), seed=int(seed), q0_spread=float(q0_spread))
    digest = hashlib.sha256(canonical(ident).encode()).hexdigest()
    return digest[:16]


def _set_key(data: dict[str, Any], key: str, value: Any) -> None:
    """Set a dotted key in a scenario mapping, creating sections (like ``--set``)."""
    set_key(data, key, copy.deepcopy(value), option="--grid")


def _cell_mapping(spec: CellSpec) -> dict[str, Any]:
    data = copy.deepcopy(spec.base)
    for key, value in spec.overrides:
        _set_key(data, key, value)
    return data


def _base_mapping(scenario_path: str | Path | None,
                  base_overrides: Sequence[str]) -> tuple[dict[str, Any], str, str | None]:
    if scenario_path is None:
        path = data_dir("fields") / "paper_circle.yaml"
        shown = None
    else:
        path = Path(scenario_path)
        shown = str(path)
    data = read_yaml(path)
    apply_overrides(data, list(base_overrides))
    return data, path.name, shown


def plan_cells(
    scenario_path: str | Path | None,
    grid: Mapping[str, Sequence[Any]],
    *,
    base_overrides: Sequence[str] = (),
    samples: int = 0,
    seed: int = 0,
    q0_spread: float = DEFAULT_Q0_SPREAD,
    allow_python: bool = False,
    max_cells: int | None = None,
) -> list[CellSpec]:
    """Return the cells of a sweep, validated, in run order.

    Every grid point is validated against the scenario schema here (cheaply, without loading a
    robot), so a misspelt key or an out-of-range value fails before any cluster starts.

    Args:
        scenario_path: scenario YAML, or ``None`` for the paper's example.
        grid: ``{dotted key: [values]}`` (see :func:`parse_grid`).
        base_overrides: ``KEY=VALUE`` strings applied before the grid (``--set``).
        samples: random initial states per grid point (0: the scenario's own state only).
        seed: seed of the random initial states.
        q0_spread: half-width of the uniform perturbation of q0 [rad].
        allow_python: a ``type: python`` field may name code outside pvfc
            (:func:`pvfc.config.check_python_fields`), in the scenario or a grid point.
        max_cells: most runs (grid points x max(1, samples)); default
            :data:`pvfc.budget.MAX_SWEEP_CELLS`.

    Raises:
        SweepError: bad grid, samples, seed or spread; more cells than ``max_cells``
            (checked before any cell is made).
        ConfigError: a scenario that does not load, or a grid point that does not validate
            (the message names the point).
    """
    grid = check_grid(grid)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise SweepError(f"samples = {samples!r}: must be an integer >= 0")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"seed = {seed!r}: must be an integer >= 0")
    if not (isinstance(q0_spread, (int, float)) and math.isfinite(q0_spread) and q0_spread >= 0):
        raise SweepError(f"q0_spread = {q0_spread!r}: must be a finite number >= 0 [rad]")
    cap = budget.MAX_SWEEP_CELLS if max_cells is None else max_cells
    if isinstance(cap, bool) or not isinstance(cap, int) or cap < 1:
        raise SweepError(f"--max-cells {cap!r}: must be an integer >= 1")
    total = math.prod(len(v) for v in grid.values()) * max(1, samples)
    if total > cap:
        raise SweepError(
            f"the sweep has {total:.4g} cells (grid points x max(1, --samples)), more than "
            f"the {cap} allowed (pvfc.budget); pass --max-cells {total} if you mean it"
            if total <= 10**12 else
            f"the sweep has {total:.4g} cells (grid points x max(1, --samples)), more than "
            f"the {cap} allowed (pvfc.budget); use fewer grid values or samples")
    base, source, _ = _base_mapping(scenario_path, base_overrides)
    check_python_fields(base.get("field"), source, allow_python)
    parse_scenario(copy.deepcopy(base), source=source)
    keys = list(grid)
    cells: list[CellSpec] = []
    sample_list: list[int | None] = list(range(samples)) if samples else [None]
    for combo, values in enumerate(itertools.product(*(grid[k] for k in keys))):
        overrides = tuple(zip(keys, values, strict=True))
        probe = CellSpec("", 0, combo, overrides, None, seed, float(q0_spread), base, source)
        try:
            mapping = _cell_mapping(probe)
            check_python_fields(mapping.get("field"), "", allow_python)
            parse_scenario(mapping, source=source)
        except ConfigError as exc:
            text = str(exc).removeprefix(f"{source}: ")
            raise ConfigError(f"{source}: grid point {describe(overrides)}: {text}") from None
        for sample in sample_list:
            cid = cell_id(dict(overrides), sample, seed, q0_spread)
            cells.append(CellSpec(cid, len(cells), combo, overrides, sample, seed,
                                  float(q0_spread), base, source))
    return cells


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="microseconds")


def _perturbed_q0(scn, sample: int, seed: int, spread: float) -> list[float]:
    robot = load_robot_from(scn.robot)
    q0 = np.asarray(start_posture(robot, scn.controller.damping.epsilon) if scn.robot.q0 is None
                    else scn.robot.q0, dtype=float)
    if q0.shape != (robot.n,):
        raise ConfigError(f"robot.q0: needs {robot.n} values (one per joint); got {q0.size}")
    rng = np.random.default_rng([int(seed), int(sample)])
    q = q0 + rng.uniform(-spread, spread, size=robot.n)
    return robot.clip_to_limits(q).tolist()


def run_cell(spec: CellSpec) -> dict[str, Any]:
    """Run one cell and return its results row (a mapping of the ``results.csv`` columns).

    Loads the scenario mapping of ``spec``, applies the grid overrides, draws the initial state
    of a sample (see :mod:`pvfc.sweep`), and runs it with :func:`pvfc.runner.run` without
    writing anything. Top-level and picklable: this is the Dask task. It never raises for a
    failing cell: the exception is recorded in the row with ``status = "error"``.
    """
    started, t0, c0 = _now(), time.perf_counter(), time.process_time()
    row: dict[str, Any] = {
        "cell_id": spec.cell_id, "cell": spec.cell, "combo": spec.combo, "sample": spec.sample,
        "seed": spec.seed if spec.sample is not None else None, "status": "error", "error": "",
        "started_at": started, "worker": f"{socket.gethostname()}:{os.getpid()}",
        "overrides": dict(spec.overrides), **dict(spec.overrides),
    }
    try:
        scn = parse_scenario(_cell_mapping(spec), source=spec.source)
        if spec.sample is not None:
            scn.robot.q0 = row["q0"] = _perturbed_q0(scn, spec.sample, spec.seed, spec.q0_spread)
        outcome = run(scn, out_dir=None)
        summary = outcome.summary
        for key in (*SCALAR_METRICS, *LIST_METRICS, "diverged", "converged", "message", "q0"):
            row[key] = summary.get(key)
        v = summary.get("verdict") or {}
        row["passed"] = bool(v.get("passed", False))
        row["verdict"] = "; ".join(v.get("reasons", []))
        row["status"] = "diverged" if summary.get("diverged") else "ok"
    except DivergenceError as exc:  # runner.run returns diverged runs; this is in case
        metrics = getattr(getattr(exc, "result", None), "metrics", None)
        if metrics is not None:
            row.update({k: v for k, v in metrics.as_dict().items()
                        if k in (*SCALAR_METRICS, *LIST_METRICS)})
        row.update(status="diverged", diverged=True, message=str(exc))
    except Exception as exc:  # a failing cell is data, not the end of the sweep
        kind = "" if isinstance(exc, PvfcError) else " (unexpected)"
        row["error"] = f"{type(exc).__name__}{kind}: {exc}"
        log.debug("cell %s failed", spec.cell_id, exc_info=True)
    row["finished_at"] = _now()
    row["cell_time"] = time.perf_counter() - t0
    row["cpu_time"] = time.process_time() - c0
    return row


def _lost_row(spec: CellSpec, exc: BaseException) -> dict[str, Any]:
    """Return the row of a cell whose task Dask gave up on (its worker kept dying)."""
    return {
        "cell_id": spec.cell_id, "cell": spec.cell, "combo": spec.combo, "sample": spec.sample,
        "seed": spec.seed if spec.sample is not None else None, "status": "error",
        "error": f"{type(exc).__name__}: {exc}", "overrides": dict(spec.overrides),
        **dict(spec.overrides), "finished_at": _now(),
    }

r"""Parameter sweeps: a grid of scenario overrides, each point one run, executed on Dask.

``pvfc sweep [SCENARIO] --grid KEY=V1,V2,... [--grid ...] [--samples N --seed S] --out DIR``
runs the Cartesian product of the grid's overrides (values parsed as YAML scalars:
``controller.Kv=2,5,10``, ``sensor.encoder_counts=4096,65536,null``; a value may be a flow list,
``robot.q0=[0.5,1.2],[0.4,1.0]``, commas inside brackets do not split), on top of the scenario
and its ``--set`` overrides. Each grid point with each random initial state is one *cell*, one
closed-loop run through :func:`pvfc.runner.run` with nothing written.

Random initial states (``--samples N``): sample ``j`` (0..N-1) starts at the cell's ``robot.q0``
(the scenario's, or the robot's reference posture ``q_ref`` when it has none) plus a
perturbation drawn uniformly in +-``q0_spread`` (default 0.1 [rad], [m] for a prismatic joint)
on every joint, from ``numpy.random.default_rng([seed, j])``, then clipped to the joint
position limits (continuous joints are not clipped). The perturbation depends on the seed and
the sample index only, so sample ``j`` starts every grid point from the same offset: differences
between grid points come from the parameters, not from the draw (common random numbers). The
initial velocity stays the scenario's ``robot.qdot0``. With ``--samples 0`` (the default) every
grid point runs once from the scenario's own state.

Execution: a local cluster by default (``LocalCluster(n_workers, threads_per_worker=1,
processes=True, host="127.0.0.1", dashboard_address=None)``: loopback only, no dashboard (the
scheduler's remaining HTTP routes on a free loopback port, not 8787), one worker per core unless
``--workers``), closed when the sweep ends, fails or is interrupted;
``--scheduler ADDRESS`` uses an existing cluster as it is (its workers need pvfc installed; the
scenario travels with each task, so they need not see the scenario file). A cell that fails
(bad build, an exception in the run) or diverges is recorded with its status and does not stop
the sweep. A worker process that dies mid-cell is replaced by its nanny and the scheduler runs the
cell again on a live worker; a cell whose worker died ``distributed.scheduler.allowed-failures``
times in a row is recorded as an error.

Outputs in ``DIR``:

- ``results.csv``: one row per cell, appended as cells finish. Each row is one line written with
  a single ``write`` and flushed with ``fsync``; text fields never contain a newline. A reader
  (:func:`read_results`) drops a trailing line without its newline (a crash mid-write), so a
  crash never leaves a partial row that parses. Columns (see :data:`FIXED_COLUMNS`): ``cell_id``
  (16 hex digits of the SHA-256 of the cell's grid overrides, sample index, seed and spread),
  ``cell`` (run index), ``combo`` (grid point index), ``sample`` and ``seed`` (empty without
  samples), ``status`` (``ok``, ``diverged``, ``error``), ``error`` (exception type and message),
  ``started_at`` / ``finished_at`` (UTC, ISO 8601), ``cell_time`` (the cell's wall time incl.
  loading and building [s]), ``cpu_time`` (CPU time of the worker process meanwhile [s]: well
  below ``cell_time`` when the machine is oversubscribed), ``worker`` (host:pid), ``overrides``
  (the grid overrides as a JSON object), one column per grid key (the value as a YAML scalar),
  ``q0`` (the initial state run, JSON list [rad]), then the summary metrics of
  :class:`pvfc.result.Metrics` (scalars as numbers, empty when unknown; the per-joint lists
  ``torque_peak``, ``torque_chatter``, ``joint_drift``, ``joint_limits_violated`` as JSON lists,
  because the number of joints may change along a grid that sweeps ``robot.name`` and a CSV
  header is fixed before the first row) and the run's ``message``.
- ``sweep.json``: what the sweep was (scenario, base overrides, grid, samples, seed, spread,
  a fingerprint of the base scenario).
- ``<metric>.png``: the chosen metric (``--metric``, default ``contour_error_rms``; a per-joint
  metric is plotted as its maximum over the joints) over the grid, mean over samples: a line
  plot for one key (one line per value of the other keys), a heatmap for two keys, and for
  three or more keys a grid of heatmaps over the first two keys (or those picked by
  ``plot_keys``, CLI ``--plot KEY1,KEY2``), one panel per combination of the others. Cells
  without an ``ok`` run are grey and marked ``div`` / ``err``.

Resuming: running the same sweep again with the same ``--out`` reads ``results.csv``, skips
every cell whose ``cell_id`` already has a row (whatever its status) and appends only the others,
so nothing is re-run or duplicated. The grid may be extended (new values, new samples): new cells
run, old rows stay. Values are compared as parsed: ``5`` and ``5.0`` are different cells. A
different base scenario (file content or ``--set`` overrides) or a different set of grid keys in
a folder that has rows is refused with :class:`SweepError`. Only one sweep may write to a folder
at a time (an ``flock`` on ``DIR/.lock``).

The estimator study of the README (integration period x encoder resolution x estimator, 36
cells of the paper's example, plotted as one heatmap per estimator)::

    pvfc sweep --set simulation.mode=sampled \
        --grid simulation.control_period=0.001,0.0005,0.00025 \
        --grid sensor.encoder_counts=4096,65536,null \
        --grid estimator.type=filter,difference,dirty_derivative,velocity \
        --out out/estimator_sweep

Python API: :func:`parse_grid`, :func:`plan_cells`, :func:`run_cell`, :func:`run_sweep`,
:func:`read_results`, :func:`plot_sweep`.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import fcntl
import hashlib
import io
import itertools
import json
import logging
import math
import os
import re
import socket
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from pvfc._atomic import atomic_open
from pvfc._limits import short as _short
from pvfc.config import set_key
from pvfc.exceptions import ConfigError, DivergenceError, PvfcError, SweepError

log = logging.getLogger(__name__)

RESULTS_FILE = "results.csv"
MANIFEST_FILE = "sweep.json"
LOCK_FILE = ".lock"
DEFAULT_METRIC = "contour_error_rms"
DEFAULT_Q0_SPREAD = 0.1

#: columns before the grid keys
FIXED_COLUMNS = (
    "cell_id", "cell", "combo", "sample", "seed", "status", "error", "started_at",
    "finished_at", "cell_time", "cpu_time", "worker", "overrides",
)
#: scalar metrics of the run summary (``pvfc.result.Metrics``), in column order
SCALAR_METRICS = (
    "field_error_rms", "field_error_max", "field_error_initial", "contour_error_rms",
    "contour_error_max", "convergence_time", "saturated_fraction", "wall_time",
    "real_time_factor", "velocity_error_rms", "velocity_lag",
)
#: per-joint list metrics, stored as JSON lists
LIST_METRICS = ("torque_peak", "torque_chatter", "joint_drift", "joint_limits_violated")
#: columns after the grid keys
TAIL_COLUMNS = ("q0", *SCALAR_METRICS, *LIST_METRICS, "diverged", "converged", "message")
#: columns added since the first version: a folder written without them resumes with its own
#: header (their cells read as None)
ADDED_COLUMNS = frozenset({"converged", "velocity_error_rms", "velocity_lag"})
#: metrics that can be plotted (list metrics as their maximum over joints) and their units
PLOTTABLE = {
    "field_error_rms": "m/s", "field_error_max": "m/s", "field_error_initial": "m/s",
    "contour_error_rms": "m", "contour_error_max": "m", "convergence_time": "s",
    "saturated_fraction": "-", "wall_time": "s", "real_time_factor": "-", "cell_time": "s",
    "cpu_time": "s", "torque_peak": "N m", "torque_chatter": "N m", "joint_drift": "rad",
    "velocity_error_rms": "rad/s", "velocity_lag": "s",
}
_INT_COLUMNS = {"cell", "combo", "sample", "seed"}
_FLOAT_COLUMNS = {"cell_time", "cpu_time", *SCALAR_METRICS}
_JSON_COLUMNS = {"overrides", "q0", *LIST_METRICS}
STATUSES = ("ok", "diverged", "error")
#: the scheduler serves a few HTTP routes (health, metrics) even without a dashboard, by default
#: on port 8787: put them on a free loopback port instead
LOOPBACK_HTTP = {"dashboard_address": "127.0.0.1:0"}
#: failed cells listed on stderr by the CLI (the rest are in results.csv)
MAX_ERROR_LINES = 10
#: at most this many panels (or lines) in a plot; beyond, the other keys are averaged over
MAX_PANELS = 24

# YAML 1.2 floats such as 1e-4 (PyYAML, YAML 1.1, reads them as strings)
_FLOAT_RE = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$")


# --- grid -----------------------------------------------------------------------------------
def parse_value(text: str) -> Any:
    """Parse one grid value as a YAML scalar (or flow list/mapping).

    ``null`` is ``None``, ``4096`` an int, ``0.001`` and ``1e-4`` floats (YAML 1.2 style, which
    PyYAML alone would read as a string), ``filter`` a string, ``[0.5, 1.2]`` a list.

    Raises:
        SweepError: an empty value or malformed YAML.
    """
    raw = text.strip()
    if not raw:
        raise SweepError("empty grid value; write null for None")
    if _FLOAT_RE.match(raw) and not re.fullmatch(r"[-+]?[0-9]+", raw):
        return float(raw)
    from pvfc._limits import MAX_VALUE_CHARS, load_yaml

    if len(raw) > MAX_VALUE_CHARS:
        raise SweepError(f"grid value of {len(raw)} characters (at most {MAX_VALUE_CHARS})")
    try:
        return load_yaml(raw)
    except ConfigError as exc:
        raise SweepError(f"grid value {_short(raw)} is not valid YAML: {exc}") from None


def _split_values(text: str) -> list[str]:
    """Split ``V1,V2,...`` on commas outside brackets, braces and quotes."""
    parts, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    return parts


def _canonical(value: Any) -> str:
    try:
        return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError):
        raise SweepError(f"grid value {_short(value)} cannot be stored (only YAML scalars, lists "
                         "and mappings of finite numbers, strings, booleans and null)") from None


def parse_grid(items: Iterable[str]) -> dict[str, list[Any]]:
    """Parse ``--grid KEY=V1,V2,...`` options into ``{key: [values]}``.

    Args:
        items: strings ``KEY=V1,V2,...``; KEY a dotted scenario path (``controller.Kv``), each
            value a YAML scalar (see :func:`parse_value`); commas inside ``[...]``/``{...}`` or
            quotes do not split.

    Returns:
        The grid in the order given (the first key varies slowest).

    Raises:
        SweepError: a missing ``=``, an empty key or value, a key given twice, a value repeated
            within a key.
    """
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, rest = str(item).partition("=")
        key = key.strip()
        if not sep or not key or any(not p for p in key.split(".")):
            raise SweepError(f"--grid {_short(item)}: expected KEY=V1,V2,... with a dotted KEY, "
                             "e.g. controller.Kv=2,5,10")
        if key in grid:
            raise SweepError(f"--grid {key}: given twice; put all its values in one --grid")
        try:
            grid[key] = [parse_value(v) for v in _split_values(rest)]
        except SweepError as exc:
            raise SweepError(f"--grid {_short(item)}: {exc}") from None
    return _check_grid(grid)


def _check_grid(grid: Mapping[str, Sequence[Any]]) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for key, values in grid.items():
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise SweepError(f"grid key {_short(key)}: expected a dotted scenario path such as "
                             "controller.Kv")
        if key in FIXED_COLUMNS or key in TAIL_COLUMNS:
            raise SweepError(f"grid key {_short(key)}: clashes with a results.csv column")
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
            raise SweepError(f"grid key {str(key)[:100]}: needs a non-empty list of values; got "
                             f"{_short(values)}")
        seen: set[str] = set()
        for v in values:
            c = _canonical(v)
            if c in seen:
                raise SweepError(f"grid key {str(key)[:100]}: value {_short(v)} is given twice")
            seen.add(c)
        out[key] = list(values)
    return out


# --- cells ----------------------------------------------------------------------------------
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
    digest = hashlib.sha256(_canonical(ident).encode()).hexdigest()
    return digest[:16]


def _set_key(data: dict[str, Any], key: str, value: Any) -> None:
    """Set a dotted key in a scenario mapping, creating sections (like ``--set``)."""
    set_key(data, key, copy.deepcopy(value), option="--grid")


def _cell_mapping(spec: CellSpec) -> dict[str, Any]:
    data = copy.deepcopy(spec.base)
    for key, value in spec.overrides:
        _set_key(data, key, value)
    return data


def _describe(overrides: Sequence[tuple[str, Any]]) -> str:
    return " ".join(f"{k}={_format_scalar(v)}" for k, v in overrides) or "(no overrides)"


def _base_mapping(scenario_path: str | Path | None,
                  base_overrides: Sequence[str]) -> tuple[dict[str, Any], str, str | None]:
    from pvfc.config import apply_overrides, read_yaml

    if scenario_path is None:
        from pvfc._resources import data_dir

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

    Raises:
        SweepError: bad grid, samples, seed or spread.
        ConfigError: a scenario that does not load, or a grid point that does not validate
            (the message names the point).
    """
    from pvfc.config import parse_scenario

    grid = _check_grid(grid)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise SweepError(f"samples = {samples!r}: must be an integer >= 0")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"seed = {seed!r}: must be an integer >= 0")
    if not (isinstance(q0_spread, (int, float)) and math.isfinite(q0_spread) and q0_spread >= 0):
        raise SweepError(f"q0_spread = {q0_spread!r}: must be a finite number >= 0 [rad]")
    base, source, _ = _base_mapping(scenario_path, base_overrides)
    parse_scenario(copy.deepcopy(base), source=source)
    keys = list(grid)
    cells: list[CellSpec] = []
    sample_list: list[int | None] = list(range(samples)) if samples else [None]
    for combo, values in enumerate(itertools.product(*(grid[k] for k in keys))):
        overrides = tuple(zip(keys, values, strict=True))
        probe = CellSpec("", 0, combo, overrides, None, seed, float(q0_spread), base, source)
        try:
            parse_scenario(_cell_mapping(probe), source=source)
        except ConfigError as exc:
            text = str(exc).removeprefix(f"{source}: ")
            raise ConfigError(f"{source}: grid point {_describe(overrides)}: {text}") from None
        for sample in sample_list:
            cid = cell_id(dict(overrides), sample, seed, q0_spread)
            cells.append(CellSpec(cid, len(cells), combo, overrides, sample, seed,
                                  float(q0_spread), base, source))
    return cells


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="microseconds")


def _perturbed_q0(scn, sample: int, seed: int, spread: float) -> list[float]:
    import numpy as np

    from pvfc.auto import start_posture
    from pvfc.runner import load_robot_from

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
    of a sample (see the module docstring), and runs it with :func:`pvfc.runner.run` without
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
        from pvfc.config import parse_scenario
        from pvfc.runner import run

        scn = parse_scenario(_cell_mapping(spec), source=spec.source)
        if spec.sample is not None:
            scn.robot.q0 = row["q0"] = _perturbed_q0(scn, spec.sample, spec.seed, spec.q0_spread)
        outcome = run(scn, out_dir=None)
        summary = outcome.summary
        for key in (*SCALAR_METRICS, *LIST_METRICS, "diverged", "converged", "message", "q0"):
            row[key] = summary.get(key)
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


# --- results file ---------------------------------------------------------------------------
def _format_scalar(value: Any) -> str:
    """Format a grid value as a YAML scalar, the way it would be typed on the command line."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        reparsed = None
        with contextlib.suppress(SweepError):
            reparsed = parse_value(value)
        return value if reparsed == value else json.dumps(value)
    return _canonical(value)


def _format_cell(column: str, value: Any, grid_keys: set[str]) -> str:
    if column in grid_keys:
        return _format_scalar(value)
    if value is None:
        return ""
    if column in _JSON_COLUMNS:
        return json.dumps(value, separators=(",", ":"), allow_nan=True)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return " ".join(str(value).split()) if isinstance(value, str) else str(value)


def _encode_row(row: Mapping[str, Any], header: Sequence[str], grid_keys: set[str]) -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(
        [_format_cell(c, row.get(c), grid_keys) for c in header])
    text = buf.getvalue()
    if text.count("\n") != 1:  # _format_cell collapses whitespace; a newline here is a bug
        raise SweepError(f"row of cell {row.get('cell_id')} would span several lines")
    return text.encode()


def _decode_cell(column: str, text: str, grid_keys: set[str]) -> Any:
    if column in grid_keys:
        try:
            return parse_value(text)
        except SweepError:
            return text
    if text == "":
        return None
    try:
        if column in _INT_COLUMNS:
            return int(text)
        if column in _FLOAT_COLUMNS:
            return float(text)
        if column in _JSON_COLUMNS:
            return json.loads(text)
        if column in ("diverged", "converged"):
            return text == "true"
    except (ValueError, json.JSONDecodeError):
        return text
    return text


def _read_raw(path: Path) -> tuple[list[str] | None, list[list[str]], int]:
    """Header, complete data lines and the byte length of the complete lines."""
    data = path.read_bytes() if path.exists() else b""
    end = data.rfind(b"\n") + 1  # a trailing line without newline is a crash mid-write
    lines = data[:end].decode(errors="replace").splitlines()
    if not lines:
        return None, [], 0
    rows = list(csv.reader(lines))
    return rows[0], rows[1:], end


def read_results(path: str | Path, grid_keys: Iterable[str] | None = None) -> list[dict]:
    """Read a sweep's ``results.csv`` into typed rows, one per cell id (the last wins).

    A trailing line without its newline (a write cut by a crash) and lines with the wrong number
    of fields are dropped. Numbers become ``int``/``float``, JSON columns lists/mappings,
    ``diverged`` a bool, empty fields ``None``; grid-key columns are parsed as YAML scalars.

    Args:
        path: the CSV file (or the sweep folder holding it).
        grid_keys: the grid-key columns; by default the columns between ``overrides`` and
            ``q0``.
    """
    p = Path(path)
    if p.is_dir():
        p = p / RESULTS_FILE
    header, lines, _ = _read_raw(p)
    if header is None:
        return []
    keys = set(grid_keys) if grid_keys is not None else set(_grid_columns(header))
    by_id: dict[str, dict] = {}
    for fields_ in lines:
        if len(fields_) != len(header):
            log.warning("%s: dropping a malformed line (%d fields, %d expected)",
                        p, len(fields_), len(header))
            continue
        row = {c: _decode_cell(c, t, keys) for c, t in zip(header, fields_, strict=True)}
        if row.get("cell_id"):
            by_id.pop(row["cell_id"], None)
            by_id[row["cell_id"]] = row
    return list(by_id.values())


def _grid_columns(header: Sequence[str]) -> list[str]:
    try:
        return list(header[header.index("overrides") + 1: header.index("q0")])
    except ValueError:
        return []


class _ResultsFile:
    """``results.csv`` opened for appending one fsync'ed line per row, under an flock."""

    def __init__(self, out: Path, grid_keys: Sequence[str]) -> None:
        self.path = out / RESULTS_FILE
        self.grid_keys = set(grid_keys)
        self._lock_fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self._lock_fd)
            raise SweepError(f"{out}: another sweep is writing to this folder; wait for it or "
                             "choose another --out") from None
        self._fd = -1
        try:
            self._open(list(grid_keys))
        except BaseException:
            self.close()
            raise

    def _open(self, grid_keys: list[str]) -> None:
        wanted = [*FIXED_COLUMNS, *grid_keys, *TAIL_COLUMNS]
        header, lines, end = _read_raw(self.path)
        if header is not None and not lines and header != wanted:
            header, end = None, 0  # a header without rows: start the file afresh
        if header is not None and header != wanted:
            old = set(header) < set(wanted) and set(wanted) - set(header) <= ADDED_COLUMNS
            if set(header) != set(wanted) and not old:
                raise SweepError(
                    f"{self.path}: holds a sweep over the grid keys "
                    f"{', '.join(_grid_columns(header)) or '(none)'}, not "
                    f"{', '.join(grid_keys) or '(none)'}; use the same keys or another --out")
            wanted = header  # same keys, other order: keep the file's columns
        self.header = wanted
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        if os.fstat(self._fd).st_size != end:  # drop a partial last line (crash mid-write)
            os.ftruncate(self._fd, end)
        if header is None:
            os.ftruncate(self._fd, 0)
            self._write(self._line(self.header))

    @staticmethod
    def _line(fields_: Sequence[str]) -> bytes:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(fields_)
        return buf.getvalue().encode()

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        os.fsync(self._fd)

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row as one line and fsync it."""
        self._write(_encode_row(row, self.header, self.grid_keys))

    def close_file(self) -> None:
        """Close the file (the folder stays locked)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def close(self) -> None:
        """Close the file and release the folder's lock."""
        self.close_file()
        if self._lock_fd >= 0:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = -1


def _compact(path: Path) -> None:
    """Rewrite results.csv atomically when it holds duplicate ids or malformed lines."""
    header, lines, _ = _read_raw(path)
    if header is None:
        return
    good = [f for f in lines if len(f) == len(header) and f[0]]
    ids = [f[0] for f in good]
    if len(good) == len(lines) and len(set(ids)) == len(ids):
        return
    last = {cid: i for i, cid in enumerate(ids)}
    keep = [f for i, f in enumerate(good) if last[f[0]] == i]
    with atomic_open(path, newline="", fsync=True) as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        w.writerows(keep)


def _atomic_json(path: Path, data: Mapping[str, Any]) -> None:
    with atomic_open(path) as fh:
        json.dump(data, fh, indent=2)
        fh.write("\n")


def _check_manifest(out: Path, manifest: dict[str, Any], resuming: bool) -> None:
    path = out / MANIFEST_FILE
    if resuming and path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = {}
        fp = old.get("base_fingerprint")
        if fp is not None and fp != manifest["base_fingerprint"]:
            raise SweepError(
                f"{out}: holds a sweep of another base scenario (file content or --set "
                f"overrides differ from {old.get('scenario') or 'the paper example'} with "
                f"{old.get('base_overrides')}); choose another --out or delete {path.parent}")
    _atomic_json(path, manifest)


# --- Dask -----------------------------------------------------------------------------------
def default_workers() -> int:
    """Return the machine's usable cores (the local cluster's default number of workers)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def _client(scheduler: str | None, n_workers: int):
    """Yield a Dask client on ``scheduler``, or on a local loopback cluster closed on exit."""
    from distributed import Client

    if scheduler is not None:
        client = _connect(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    with local_cluster(n_workers) as cluster:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()


def _connect(scheduler: str, timeout: str = "10s"):
    """A Dask client on ``scheduler``; SweepError (one line) when it cannot be reached."""
    from distributed import Client

    try:
        return Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        text = " ".join(str(exc).split())[:200]
        raise SweepError(f"--scheduler {scheduler[:200]!r}: cannot connect ({type(exc).__name__}: "
                         f"{text}); give the address of a running Dask scheduler, e.g. "
                         "tcp://127.0.0.1:8786") from None


def _check_out(out: Path) -> None:
    """Refuse an output folder that cannot hold a sweep, before anything is written there."""
    from pvfc._outdir import check_output_dir

    try:
        check_output_dir(out, (RESULTS_FILE, MANIFEST_FILE, LOCK_FILE))
    except ConfigError as exc:
        raise SweepError(str(exc)) from None


@contextlib.contextmanager
def local_cluster(n_workers: int):
    """Yield the sweep's local Dask cluster (loopback, one thread per worker); closed on exit."""
    import dask
    from distributed import LocalCluster

    # The worker's statistical profiler samples the running task's stack every 10 ms from a
    # second thread, competing with the simulation for the GIL; the sweep has no dashboard to
    # show profiles, so it is off (the nannies pass the setting on to the workers).
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None,
                               scheduler_kwargs=LOOPBACK_HTTP)
    try:
        yield cluster
    finally:
        cluster.close()


@dataclass
class SweepReport:
    """What :func:`run_sweep` did.

    Attributes:
        rows: the rows of this sweep's cells, in cell order (read back from ``results.csv``,
            typed as by :func:`read_results`; resumed and new alike).
        counts: ``total`` cells, ``skipped`` (already in the file), ``ran`` now, and the rows
            by status: ``ok``, ``diverged``, ``error``.
        paths: ``results`` (CSV), ``manifest`` (JSON), ``plot`` (PNG, absent when there is
            nothing to plot).
        grid: the grid swept.
        metric: the plotted metric.
    """

    rows: list[dict[str, Any]]
    counts: dict[str, int]
    paths: dict[str, Path]
    grid: dict[str, list[Any]]
    metric: str


def _check_metric(metric: str) -> None:
    if metric not in PLOTTABLE:
        raise SweepError(f"--metric {metric!r}: not a plottable metric (valid: "
                         f"{', '.join(PLOTTABLE)})")


def run_sweep(
    scenario_path: str | Path | None,
    grid: Mapping[str, Sequence[Any]],
    *,
    base_overrides: Sequence[str] = (),
    samples: int = 0,
    seed: int = 0,
    out_dir: str | Path,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress: bool | Callable[[int, int], None] = False,
    metric: str = DEFAULT_METRIC,
    plot_keys: Sequence[str] | None = None,
    q0_spread: float = DEFAULT_Q0_SPREAD,
    retries: int = 2,
) -> SweepReport:
    """Run a parameter sweep on Dask, resuming from ``out_dir/results.csv`` (module docstring).

    Args:
        scenario_path: scenario YAML, or ``None`` for the paper's example.
        grid: ``{dotted key: [values]}`` (see :func:`parse_grid`); may be empty (one cell, or
            ``samples`` cells).
        base_overrides: ``KEY=VALUE`` strings applied before the grid (``--set``).
        samples: random initial states per grid point (0: the scenario's own state).
        seed: seed of the random initial states.
        out_dir: the sweep folder (created).
        scheduler: address of a running Dask scheduler to use as it is; ``None`` starts a local
            loopback cluster and closes it at the end (also on an error or an interrupt).
        n_workers: local cluster workers (default: one per core, at most one per cell to run).
        progress: show a tqdm bar on stderr, or a callable ``(done, total)`` called per row.
        metric: the metric plotted (a key of :data:`PLOTTABLE`).
        plot_keys: one or two grid keys for the plot axes (default: the first two).
        q0_spread: half-width of the uniform q0 perturbation of a sample [rad].
        retries: Dask retries of a task that raised (``run_cell`` itself records cell errors;
            this covers failures around it). A task whose worker died is rescheduled by Dask
            independently of this.

    Returns:
        The :class:`SweepReport`.

    Raises:
        SweepError: bad grid, options or output folder (another sweep's results, locked).
        ConfigError: a scenario or grid point that does not validate.
        KeyboardInterrupt: after closing the cluster; the rows written so far stay.
    """
    _check_metric(metric)
    grid = _check_grid(grid)
    keys = _plot_keys(grid, plot_keys)
    if scheduler is not None and n_workers is not None:
        raise SweepError("--workers applies to the local cluster only; an existing cluster "
                         "(--scheduler) is used as it is")
    if n_workers is not None and (isinstance(n_workers, bool) or not isinstance(n_workers, int)
                                  or n_workers < 1):
        raise SweepError(f"--workers {n_workers!r}: must be an integer >= 1")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise SweepError(f"retries = {retries!r}: must be an integer >= 0")
    cells = plan_cells(scenario_path, grid, base_overrides=base_overrides, samples=samples,
                       seed=seed, q0_spread=q0_spread)
    out = Path(out_dir)
    _check_out(out)
    if scheduler is not None:  # unreachable: fail before anything is written in out
        _connect(scheduler).close()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"--out {out}: cannot create the folder ({exc})") from None
    base, _, shown = _base_mapping(scenario_path, base_overrides)
    manifest = {
        "scenario": shown, "base_overrides": list(base_overrides),
        "base_fingerprint": hashlib.sha256(_canonical(base).encode()).hexdigest()[:16],
        "grid": grid, "samples": samples, "seed": seed, "q0_spread": q0_spread,
        "metric": metric, "cells": len(cells), "updated": _now(),
    }
    results = _ResultsFile(out, list(grid))
    counts = {"total": len(cells), "skipped": 0, "ran": 0}
    try:
        done = {r["cell_id"] for r in read_results(results.path, grid)}
        _check_manifest(out, manifest, resuming=bool(done))
        todo = [c for c in cells if c.cell_id not in done]
        counts["skipped"] = len(cells) - len(todo)
        if counts["skipped"]:
            log.info("%s: resuming, %d of %d cells already done", out, counts["skipped"],
                     len(cells))
        if todo:
            counts["ran"] = _execute(todo, results, len(cells), counts["skipped"], scheduler,
                                     n_workers, progress, retries)
        results.close_file()
        _compact(results.path)  # still under the folder's lock
    finally:
        results.close()
    by_id = {r["cell_id"]: r for r in read_results(results.path, grid)}
    rows = [by_id[c.cell_id] for c in cells if c.cell_id in by_id]
    for s in STATUSES:
        counts[s] = sum(r["status"] == s for r in rows)
    paths = {"results": results.path, "manifest": out / MANIFEST_FILE}
    plot = plot_sweep(rows, grid, metric, out / f"{metric}.png", keys=keys)
    if plot is not None:
        paths["plot"] = plot
    return SweepReport(rows, counts, paths, grid, metric)


def _execute(todo: list[CellSpec], results: _ResultsFile, total: int, skipped: int,
             scheduler: str | None, n_workers: int | None,
             progress: bool | Callable[[int, int], None], retries: int) -> int:
    """Run the cells on Dask, appending each row as it arrives; returns the rows written."""
    from concurrent.futures import CancelledError

    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    workers = min(n_workers or default_workers(), len(todo))
    bar = None
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=skipped, unit="cell", desc="sweep", file=sys.stderr,
                   dynamic_ncols=True)
    written = 0
    try:
        with _client(scheduler, workers) as client:
            if scheduler is not None and not client.scheduler_info().get("workers"):
                log.warning("the Dask scheduler at %s has no workers yet: cells wait for some",
                            scheduler)
            futures = {
                client.submit(run_cell, c, key=f"pvfc-cell-{c.cell_id}", pure=False,
                              retries=retries): c
                for c in todo
            }
            for fut in as_completed(futures):
                spec = futures.pop(fut)
                try:
                    row = fut.result()
                except CancelledError as exc:
                    raise SweepError(f"the Dask scheduler cancelled cell {spec.cell_id} "
                                     f"({exc!r}); run the sweep again to resume") from None
                except (KilledWorker, Exception) as exc:  # the task, not the cell, failed
                    row = _lost_row(spec, exc)
                results.append(row)
                written += 1
                if bar is not None:
                    bar.update(1)
                elif callable(progress):
                    progress(skipped + written, total)
                fut.release()
    finally:
        if bar is not None:
            bar.close()
    return written


# --- plot -----------------------------------------------------------------------------------
def _plot_keys(grid: Mapping[str, Sequence[Any]], keys: Sequence[str] | None) -> list[str]:
    if not keys:
        return list(grid)[:2]
    keys = [k.strip() for k in keys]
    if not 1 <= len(keys) <= 2 or len(set(keys)) != len(keys):
        raise SweepError(f"--plot {','.join(keys)}: give one or two distinct grid keys")
    for k in keys:
        if k not in grid:
            raise SweepError(f"--plot {k}: not a grid key (grid keys: "
                             f"{', '.join(grid) or 'none'})")
    return keys


def _metric_value(row: Mapping[str, Any], metric: str) -> float:
    v = row.get(metric)
    if isinstance(v, list):
        v = max((float(x) for x in v), default=float("nan"))
    try:
        v = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return v if math.isfinite(v) else float("nan")


@dataclass
class PlotTable:
    """The aggregated data of a sweep plot.

    Attributes:
        keys: the axis keys (one or two).
        facet_keys: the keys that make the panels (heatmaps) or lines (line plot).
        facets: one tuple of values of ``facet_keys`` per panel/line.
        values: ``{key: [values]}`` of the axis keys, in grid order.
        mean: array (panels, len(values[key2]) or 1, len(values[key1])) of the metric's mean
            over the ``ok`` runs of each grid point (NaN where none).
        status: same shape, ``"ok"``, ``"div"``, ``"err"`` or ``""`` (no row).
        averaged: keys averaged over because there were more than :data:`MAX_PANELS` panels.
    """

    keys: list[str]
    facet_keys: list[str]
    facets: list[tuple]
    values: dict[str, list[Any]]
    mean: Any
    status: Any
    averaged: list[str]


def sweep_table(rows: Sequence[Mapping[str, Any]], grid: Mapping[str, Sequence[Any]],
                metric: str, keys: Sequence[str] | None = None) -> PlotTable:
    """Aggregate rows onto the plot grid: mean of ``metric`` over samples (and averaged keys)."""
    import numpy as np

    axes = _plot_keys(grid, keys)
    others = [k for k in grid if k not in axes]
    averaged: list[str] = []
    while others and math.prod(len(grid[k]) for k in others) > MAX_PANELS:
        averaged.insert(0, others.pop())
    facets = list(itertools.product(*(grid[k] for k in others)))
    k1 = axes[0] if axes else None
    k2 = axes[1] if len(axes) > 1 else None
    v1 = list(grid[k1]) if k1 else [None]
    v2 = list(grid[k2]) if k2 else [None]
    idx1 = {_canonical(v): i for i, v in enumerate(v1)}
    idx2 = {_canonical(v): i for i, v in enumerate(v2)}
    idxf = {tuple(_canonical(v) for v in f): i for i, f in enumerate(facets)}
    shape = (len(facets), len(v2), len(v1))
    sums, nums = np.zeros(shape), np.zeros(shape)
    seen = np.zeros(shape + (3,), dtype=bool)
    for r in rows:
        ov = r.get("overrides") or {}
        try:
            i = idx1[_canonical(ov.get(k1))] if k1 else 0
            j = idx2[_canonical(ov.get(k2))] if k2 else 0
            f = idxf[tuple(_canonical(ov.get(k)) for k in others)]
        except (KeyError, SweepError):
            continue  # a row of a value no longer in the grid
        st = r.get("status")
        seen[f, j, i, STATUSES.index(st) if st in STATUSES else 2] = True
        val = _metric_value(r, metric)
        if st == "ok" and math.isfinite(val):
            sums[f, j, i] += val
            nums[f, j, i] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(nums > 0, sums / np.maximum(nums, 1), np.nan)
    status = np.full(shape, "", dtype=object)
    status[seen[..., 2]] = "err"
    status[seen[..., 1]] = "div"
    status[seen[..., 0]] = "ok"
    values = {k: list(grid[k]) for k in axes}
    return PlotTable(list(axes), others, facets, values, mean, status, averaged)


def _label(value: Any) -> str:
    return _format_scalar(value)


def _is_numeric_axis(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values) \
        and len(values) > 1


def plot_sweep(rows: Sequence[Mapping[str, Any]], grid: Mapping[str, Sequence[Any]],
               metric: str, path: str | Path, *, keys: Sequence[str] | None = None) -> Path | None:
    """Plot ``metric`` over the grid into a PNG (matplotlib Agg, imported here).

    One axis key: a line plot (log x for positive numbers spanning more than a decade; one line
    per combination of the other keys). Two axis keys: heatmaps with the values written in,
    one panel per combination of the other keys, one colour scale (logarithmic when the positive
    values span more than two decades). Grid points without an ``ok`` run are grey and marked
    ``div``/``err``. With no grid keys, a histogram of the metric over the samples.

    Returns:
        The PNG's path, or ``None`` when there is nothing to plot (no ok row with a finite
        value, or a single cell without grid keys).

    Raises:
        SweepError: an unknown metric or plot key, or a PNG that cannot be written.
    """
    _check_metric(metric)
    grid = _check_grid(grid)
    table = sweep_table(rows, grid, metric, keys)
    unit = PLOTTABLE[metric]
    mlabel = metric + ("" if unit == "-" else f" [{unit}]")
    hist: list[float] = []
    if not table.keys:
        hist = [v for r in rows if r.get("status") == "ok"
                and math.isfinite(v := _metric_value(r, metric))]
        if len(hist) < 2:
            return None
    elif not rows:
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    notes = []
    if table.keys and any(r.get("sample") is not None for r in rows):
        n = len({r.get("sample") for r in rows})
        notes.append(f"mean over the ok runs of {n} random initial states")
    if table.averaged:
        notes.append(f"mean over {', '.join(table.averaged)}")
    if not table.keys:
        vals = hist
        fig = Figure(figsize=(6, 4), layout="constrained")
        ax = fig.add_subplot()
        ax.hist(vals, bins=max(5, min(30, len(vals) // 2)))
        ax.set_xlabel(mlabel)
        ax.set_ylabel("runs")
        ax.set_title(f"{metric} over {len(vals)} random initial states")
    elif len(table.keys) == 1:
        fig = _line_plot(table, mlabel, Figure)
    else:
        fig = _heatmaps(table, mlabel, Figure)
    if notes:
        fig.suptitle("; ".join(notes), fontsize=9)
    out = Path(path)
    try:
        FigureCanvasAgg(fig).print_png(str(out))
    except OSError as exc:
        raise SweepError(f"{out}: cannot write the plot ({exc})") from None
    return out


def _line_plot(t: PlotTable, mlabel: str, Figure) -> Any:  # noqa: N803 - a class
    import numpy as np

    key = t.keys[0]
    vals = t.values[key]
    numeric = _is_numeric_axis(vals)
    x = np.array(vals, dtype=float) if numeric else np.arange(len(vals))
    fig = Figure(figsize=(7 + (3.5 if t.facet_keys else 0), 4.5), layout="constrained")
    ax = fig.add_subplot()
    styles = ("-", "--", ":", "-.")
    for f, facet in enumerate(t.facets):
        y = t.mean[f, 0, :]
        label = ", ".join(f"{k}={_label(v)}" for k, v in zip(t.facet_keys, facet, strict=True))
        ax.plot(x, y, marker="o", linestyle=styles[(f // 10) % len(styles)], label=label or None)
        for i, st in enumerate(t.status[f, 0, :]):
            if st in ("div", "err"):
                ax.annotate(st, (x[i], np.nanmax(t.mean) if np.isfinite(t.mean).any() else 0),
                            color="tab:red", ha="center", fontsize=8)
    if numeric and np.all(x > 0) and x.max() / x.min() > 10:
        ax.set_xscale("log")
    if not numeric:
        ax.set_xticks(x, [_label(v) for v in vals])
    ym = t.mean[np.isfinite(t.mean)]
    if ym.size and np.all(ym > 0) and ym.max() / ym.min() > 100:
        ax.set_yscale("log")
    ax.set_xlabel(key)
    ax.set_ylabel(mlabel)
    ax.grid(True, alpha=0.3)
    if t.facet_keys:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    return fig


def _heatmaps(t: PlotTable, mlabel: str, Figure) -> Any:  # noqa: N803 - a class
    import numpy as np
    from matplotlib.colors import LogNorm, Normalize

    k1, k2 = t.keys
    v1, v2 = t.values[k1], t.values[k2]
    n = len(t.facets)
    ncols = n if n <= 3 else math.ceil(math.sqrt(n))  # 4 panels: 2 x 2
    nrows = math.ceil(n / ncols)
    w = max(3.2, 0.8 * len(v1) + 1.6)
    h = max(2.8, 0.55 * len(v2) + 1.4)
    fig = Figure(figsize=(w * ncols + 1.2, h * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    finite = t.mean[np.isfinite(t.mean)]
    if finite.size and np.all(finite > 0) and finite.max() / finite.min() > 100:
        norm = LogNorm(finite.min(), finite.max())
    elif finite.size:
        lo, hi = float(finite.min()), float(finite.max())
        norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    else:
        norm = Normalize(0.0, 1.0)
    image = None
    for f in range(nrows * ncols):
        ax = axes[f // ncols][f % ncols]
        if f >= n:
            ax.set_visible(False)
            continue
        data = np.ma.masked_invalid(t.mean[f])
        cmap = _cmap()
        image = ax.imshow(data, cmap=cmap, norm=norm, origin="lower", aspect="auto")
        for j in range(len(v2)):
            for i in range(len(v1)):
                val, st = t.mean[f, j, i], t.status[f, j, i]
                if np.isfinite(val):
                    rgba = cmap(norm(val))
                    dark = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2] < 0.5
                    ax.text(i, j, f"{val:.3g}", ha="center", va="center", fontsize=7,
                            color="white" if dark else "black")
                else:
                    ax.text(i, j, st if st in ("div", "err") else "-", ha="center",
                            va="center", fontsize=8, color="tab:red")
        ax.set_xticks(range(len(v1)), [_label(v) for v in v1], fontsize=8)
        ax.set_yticks(range(len(v2)), [_label(v) for v in v2], fontsize=8)
        ax.set_xlabel(k1)
        ax.set_ylabel(k2)
        if t.facet_keys:
            ax.set_title(", ".join(f"{k}={_label(v)}" for k, v in
                                   zip(t.facet_keys, t.facets[f], strict=True)), fontsize=9)
    if image is not None:
        fig.colorbar(image, ax=axes, label=mlabel, shrink=0.9)
    return fig


def _cmap():
    import matplotlib as mpl

    return mpl.colormaps["viridis"].with_extremes(bad="0.8")


# --- CLI ------------------------------------------------------------------------------------
def main(args) -> int:
    """``pvfc sweep``: run the sweep of the parsed command-line ``args``; returns the exit code.

    Reads ``scenario``, ``overrides`` (``--set``), ``grid``, ``samples``, ``seed``, ``out``,
    ``scheduler``, ``workers``, ``metric``, ``quiet``, and, when the parser defines them,
    ``plot`` (``KEY1[,KEY2]``) and ``q0_spread``. Prints the counts and paths unless ``--quiet``.

    Returns:
        :func:`sweep_exit_code`: 0 every cell converged; 3 all ran, some did not converge;
        1 some cell diverged or failed (their rows say why; the rest is written).

    Raises:
        SweepError, ConfigError: bad input (the CLI prints one line and exits 2).
    """
    from pvfc.config import check_name

    grid = parse_grid(args.grid)
    if args.out is not None:
        out = Path(args.out)
        if not args.out:
            raise SweepError("--out '': an empty output folder; give a folder, or leave --out "
                             "out for the default")
    else:
        name = check_name(Path(args.scenario).stem, f"{args.scenario}: the file name (give "
                          "--out)") if args.scenario else "paper_circle"
        out = Path("out") / f"sweep_{name}"
    if args.quiet:  # Dask's worker-restart and shutdown warnings are not for --quiet
        import distributed  # noqa: F401 - its import configures these loggers; then quiet them

        for logger_name in ("distributed", "distributed.nanny", "distributed.scheduler",
                            "distributed.worker", "distributed.core"):
            logging.getLogger(logger_name).setLevel(logging.ERROR)
    plot = getattr(args, "plot", None)
    plot_keys = [k for k in plot.split(",") if k.strip()] if plot else None
    spread = getattr(args, "q0_spread", None)
    report = run_sweep(
        args.scenario, grid, base_overrides=list(args.overrides or []), samples=args.samples,
        seed=args.seed, out_dir=out, scheduler=args.scheduler, n_workers=args.workers,
        progress=not args.quiet, metric=args.metric, plot_keys=plot_keys,
        q0_spread=DEFAULT_Q0_SPREAD if spread is None else spread,
    )
    c = report.counts
    if not args.quiet:
        print(f"  cells     {c['total']} ({c['skipped']} already done, {c['ran']} run now)")
        print(f"  status    {c['ok']} ok, {c['diverged']} diverged, {c['error']} error")
        ok = [r for r in report.rows if r["status"] == "ok"
              and math.isfinite(_metric_value(r, report.metric))]
        if ok:
            low = min(ok, key=lambda r: _metric_value(r, report.metric))
            desc = _describe(list((low.get("overrides") or {}).items()))
            extra = f" sample {low['sample']}" if low.get("sample") is not None else ""
            print(f"  lowest    {report.metric} = {_metric_value(low, report.metric):.4g} "
                  f"at {desc}{extra}")
        print(f"  results   {report.paths['results']}")
        if "plot" in report.paths:
            print(f"  plot      {report.paths['plot']}")
    errors = [r for r in report.rows if r["status"] == "error"]
    for r in errors[:MAX_ERROR_LINES]:
        print(f"pvfc: cell {r['cell_id']} "
              f"({_describe(list((r.get('overrides') or {}).items()))}) failed: "
              f"{r['error']}", file=sys.stderr)
    if len(errors) > MAX_ERROR_LINES:
        print(f"pvfc: ... and {len(errors) - MAX_ERROR_LINES} more failed cells (status error "
              f"in {report.paths['results']})", file=sys.stderr)
    return sweep_exit_code(report.rows)


def sweep_exit_code(rows: list[dict[str, Any]]) -> int:
    """The exit code of ``pvfc sweep`` from its rows (``shared/DESIGN.md``).

    1 when some cell failed (status ``error``) or diverged; else 3 when some cell ran to its end
    without converging (``converged`` false; rows of older folders without the column count as
    unknown, not as failures); else 0.
    """
    if any(r["status"] in ("error", "diverged") or r.get("diverged") is True for r in rows):
        return 1
    if any(r.get("converged") is False for r in rows):
        return 3
    return 0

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
  header is fixed before the first row), ``diverged``, ``converged``, the run's ``message``,
  ``passed`` (the run's verdict, ``summary["verdict"]["passed"]``) and ``verdict`` (its
  reasons joined by "; ", empty when it passed; docs/verdict.md).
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

The estimator study of docs/estimators.md (integration period x encoder resolution x estimator, 36
cells of the paper's example, plotted as one heatmap per estimator)::

    pvfc sweep --set simulation.mode=sampled \
        --grid simulation.control_period=0.001,0.0005,0.00025 \
        --grid sensor.encoder_counts=4096,65536,null \
        --grid estimator.type=filter,difference,dirty_derivative,velocity \
        --out out/estimator_sweep

Python API: :func:`parse_grid`, :func:`plan_cells`, :func:`run_cell`, :func:`run_sweep`,
:func:`read_results`, :func:`plot_sweep`.

The package, one job per module (this ``__init__`` imports none of them until a name is used,
so ``import pvfc.sweep`` stays cheap and Dask, matplotlib and the simulator load on demand):

- :mod:`pvfc.sweep.columns`: the file names and the ``results.csv`` columns;
- :mod:`pvfc.sweep.grid`: ``--grid`` parsing and checking, grid values as YAML scalars;
- :mod:`pvfc.sweep.cells`: planning the cells (:class:`CellSpec`) and running one in-process;
- :mod:`pvfc.sweep.journal`: ``results.csv`` appended and read back, the resume checks;
- :mod:`pvfc.sweep.execution`: :func:`run_sweep` on dask.distributed, :func:`sweep_exit_code`;
- :mod:`pvfc.viz.sweep_plots`: the plot; :func:`pvfc.cli.cmd_sweep`: the command line
  (``pvfc.sweep.main`` is that function).
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> (module, attribute)
_EXPORTS = {
    **{name: ("pvfc.sweep.columns", name) for name in (
        "RESULTS_FILE", "MANIFEST_FILE", "LOCK_FILE", "DEFAULT_METRIC", "DEFAULT_Q0_SPREAD",
        "FIXED_COLUMNS", "SCALAR_METRICS", "LIST_METRICS", "TAIL_COLUMNS", "ADDED_COLUMNS",
        "PLOTTABLE", "STATUSES")},
    **{name: ("pvfc.sweep.grid", name) for name in ("parse_value", "parse_grid")},
    **{name: ("pvfc.sweep.cells", name) for name in (
        "CellSpec", "cell_id", "plan_cells", "run_cell")},
    "read_results": ("pvfc.sweep.journal", "read_results"),
    **{name: ("pvfc.sweep.execution", name) for name in (
        "LOOPBACK_HTTP", "default_workers", "local_cluster", "SweepReport", "run_sweep",
        "sweep_exit_code")},
    **{name: ("pvfc.viz.sweep_plots", name) for name in (
        "MAX_PANELS", "PlotTable", "sweep_table", "plot_sweep")},
    "MAX_ERROR_LINES": ("pvfc.cli", "MAX_ERROR_LINES"),
    "main": ("pvfc.cli", "cmd_sweep"),
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (see the package docstring)."""
    try:
        module, attr = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'pvfc.sweep' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value  # found directly next time
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})

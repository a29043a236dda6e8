"""Running a sweep: the cells on dask.distributed, each row journaled as it arrives, the plot.

:func:`run_sweep` plans the cells, skips those already in ``results.csv``, runs the others
(:func:`pvfc.sweep.cells.run_cell`) on a local loopback cluster (:func:`local_cluster`) or an
existing scheduler, appends their rows, then plots. Dask is imported only here, inside the
functions that need it.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import CancelledError
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from pvfc._outdir import check_output_dir
from pvfc.exceptions import ConfigError, SweepError
from pvfc.sweep.cells import CellSpec, _base_mapping, _lost_row, _now, plan_cells, run_cell
from pvfc.sweep.columns import (
    COLUMNS_FILE,
    DEFAULT_METRIC,
    DEFAULT_Q0_SPREAD,
    LOCK_FILE,
    MANIFEST_FILE,
    RESULTS_FILE,
    STATUSES,
    columns_document,
)
from pvfc.sweep.grid import canonical, check_grid
from pvfc.sweep.journal import _check_manifest, _compact, _ResultsFile, read_results
from pvfc.viz.sweep_plots import axis_keys, check_metric, plot_sweep

log = logging.getLogger(__name__)

#: the scheduler serves a few HTTP routes (health, metrics) even without a dashboard, by default
#: on port 8787: put them on a free loopback port instead
LOOPBACK_HTTP = {"dashboard_address": "127.0.0.1:0"}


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
    except Exception as exc:  # noqa: BLE001 - whatever answered (MemoryError: bytes read as a
        # frame length from a server that is not Dask's); every failure here is one line
        text = " ".join(str(exc).split())[:200]
        raise SweepError(f"--scheduler {scheduler[:200]!r}: cannot connect ({type(exc).__name__}: "
                         f"{text}); give the address of a running Dask scheduler, e.g. "
                         "tcp://127.0.0.1:8786") from None


def _check_out(out: Path) -> None:
    """Refuse an output folder that cannot hold a sweep, before anything is written there."""
    try:
        check_output_dir(out, (RESULTS_FILE, MANIFEST_FILE, LOCK_FILE, COLUMNS_FILE))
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
    allow_python: bool = False,
    max_cells: int | None = None,
) -> SweepReport:
    """Run a parameter sweep on Dask, resuming from ``out_dir/results.csv`` (see :mod:`pvfc.sweep`).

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
        allow_python: run the code a ``type: python`` field names (the scenario's or a grid
            point's; see :func:`pvfc.config.check_python_fields`).
        max_cells: most cells (grid points x max(1, samples)); default
            :data:`pvfc.budget.MAX_SWEEP_CELLS`.

    Returns:
        The :class:`SweepReport`.

    Raises:
        SweepError: bad grid, options or output folder (another sweep's results, locked).
        ConfigError: a scenario or grid point that does not validate.
        KeyboardInterrupt: after closing the cluster; the rows written so far stay.
    """
    check_metric(metric)
    grid = check_grid(grid)
    keys = axis_keys(grid, plot_keys)
    if scheduler is not None and n_workers is not None:
        raise SweepError("--workers applies to the local cluster only; an existing cluster "
                         "(--scheduler) is used as it is")
    if n_workers is not None and (isinstance(n_workers, bool) or not isinstance(n_workers, int)
                                  or n_workers < 1):
        raise SweepError(f"--workers {n_workers!r}: must be an integer >= 1")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise SweepError(f"retries = {retries!r}: must be an integer >= 0")
    cells = plan_cells(scenario_path, grid, base_overrides=base_overrides, samples=samples,
                       seed=seed, q0_spread=q0_spread, allow_python=allow_python,
                       max_cells=max_cells)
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
        "base_fingerprint": hashlib.sha256(canonical(base).encode()).hexdigest()[:16],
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
        _write_columns(out, results.header, list(grid))
    finally:
        results.close()
    by_id = {r["cell_id"]: r for r in read_results(results.path, grid)}
    rows = [by_id[c.cell_id] for c in cells if c.cell_id in by_id]
    for s in STATUSES:
        counts[s] = sum(r["status"] == s for r in rows)
    paths = {"results": results.path, "manifest": out / MANIFEST_FILE,
             "columns": out / COLUMNS_FILE}
    plot = plot_sweep(rows, grid, metric, out / f"{metric}.png", keys=keys)
    if plot is not None:
        paths["plot"] = plot
    return SweepReport(rows, counts, paths, grid, metric)


def _write_columns(out: Path, header: Sequence[str], grid_keys: list[str]) -> None:
    """Write ``columns.json`` (the units of results.csv's columns) atomically beside it."""
    import json

    from pvfc._atomic import atomic_open

    doc = columns_document(list(header), grid_keys)
    with atomic_open(out / COLUMNS_FILE) as fh:
        fh.write(json.dumps(doc, indent=2) + "\n")


def _execute(todo: list[CellSpec], results: _ResultsFile, total: int, skipped: int,
             scheduler: str | None, n_workers: int | None,
             progress: bool | Callable[[int, int], None], retries: int) -> int:
    """Run the cells on Dask, appending each row as it arrives; returns the rows written."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    workers = min(n_workers or default_workers(), len(todo))
    bar = None
    if progress is True:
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


def sweep_exit_code(rows: list[dict[str, Any]]) -> int:
    """The exit code of ``pvfc sweep`` from its rows (``shared/DESIGN.md``).

    1 when some cell failed (status ``error``) or diverged; else 3 when some cell ran to its end
    without converging or failed the verdict otherwise (``converged`` / ``passed`` false; rows
    of older folders without the columns count as unknown, not as failures); else 0.
    """
    if any(r["status"] in ("error", "diverged") or r.get("diverged") is True for r in rows):
        return 1
    if any(r.get("converged") is False or r.get("passed") is False for r in rows):
        return 3
    return 0


def failed_verdicts(rows: list[dict[str, Any]]) -> int:
    """Cells that ran to their end (status ``ok``) and did not converge or failed the verdict."""
    return sum(1 for r in rows if r.get("status") == "ok"
               and (r.get("converged") is False or r.get("passed") is False))

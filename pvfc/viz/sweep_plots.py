"""Plots of a sweep: a metric over the grid as lines or heatmaps (PNG, matplotlib Agg).

Takes the rows of ``results.csv`` (:func:`pvfc.sweep.read_results`) and the grid;
:func:`sweep_table` aggregates them (mean over samples), :func:`plot_sweep` draws. matplotlib is
imported only when a plot is drawn.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pvfc.exceptions import SweepError
from pvfc.sweep.columns import PLOTTABLE, STATUSES
from pvfc.sweep.grid import canonical, check_grid, format_value

#: at most this many panels (or lines) in a plot; beyond, the other keys are averaged over
MAX_PANELS = 24


def check_metric(metric: str) -> None:
    """Raise :class:`SweepError` unless ``metric`` is a key of :data:`PLOTTABLE`."""
    if metric not in PLOTTABLE:
        raise SweepError(f"--metric {metric!r}: not a plottable metric (valid: "
                         f"{', '.join(PLOTTABLE)})")


def axis_keys(grid: Mapping[str, Sequence[Any]], keys: Sequence[str] | None) -> list[str]:
    """The plot's axis keys: ``keys`` (one or two grid keys, checked) or the first two.

    Raises:
        SweepError: not one or two distinct keys of ``grid``.
    """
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


def metric_value(row: Mapping[str, Any], metric: str) -> float:
    """A row's ``metric`` as a float (a per-joint list: its maximum), NaN when unknown."""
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
    axes = axis_keys(grid, keys)
    others = [k for k in grid if k not in axes]
    averaged: list[str] = []
    while others and math.prod(len(grid[k]) for k in others) > MAX_PANELS:
        averaged.insert(0, others.pop())
    facets = list(itertools.product(*(grid[k] for k in others)))
    k1 = axes[0] if axes else None
    k2 = axes[1] if len(axes) > 1 else None
    v1 = list(grid[k1]) if k1 else [None]
    v2 = list(grid[k2]) if k2 else [None]
    idx1 = {canonical(v): i for i, v in enumerate(v1)}
    idx2 = {canonical(v): i for i, v in enumerate(v2)}
    idxf = {tuple(canonical(v) for v in f): i for i, f in enumerate(facets)}
    shape = (len(facets), len(v2), len(v1))
    sums, nums = np.zeros(shape), np.zeros(shape)
    seen = np.zeros(shape + (3,), dtype=bool)
    for r in rows:
        ov = r.get("overrides") or {}
        try:
            i = idx1[canonical(ov.get(k1))] if k1 else 0
            j = idx2[canonical(ov.get(k2))] if k2 else 0
            f = idxf[tuple(canonical(ov.get(k)) for k in others)]
        except (KeyError, SweepError):
            continue  # a row of a value no longer in the grid
        st = r.get("status")
        seen[f, j, i, STATUSES.index(st) if st in STATUSES else 2] = True
        val = metric_value(r, metric)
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
    return format_value(value)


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
    check_metric(metric)
    grid = check_grid(grid)
    table = sweep_table(rows, grid, metric, keys)
    unit = PLOTTABLE[metric]
    mlabel = metric + ("" if unit == "-" else f" [{unit}]")
    hist: list[float] = []
    if not table.keys:
        hist = [v for r in rows if r.get("status") == "ok"
                and math.isfinite(v := metric_value(r, metric))]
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

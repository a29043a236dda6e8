"""PNG plots of a run: the field and the path, the field error, torques, the estimator.

Each plot is one function that takes a :class:`~pvfc.result.Result` and writes one PNG;
:func:`plot_all` writes all four into a folder. The figures follow the paper's Section 5:

- ``field_path.png`` -- the velocity field v(y) as streamlines over its region with the desired
  curve and the end-effector path (Figs. 4 and 5);
- ``field_error.png`` -- the velocity field error v(y) - ydot over time (Fig. 6), its norm on a
  log scale, and the contour error (distance to the curve);
- ``torques.png`` -- the joint torques tau of (19);
- ``estimator.png`` -- the filter's xi = omega_d - vartheta (20) and the velocity tracking
  omega_d vs qd (16).

matplotlib is imported inside the functions, through its object-oriented API (``Figure`` with
the Agg canvas): pyplot is never imported, so no global backend or figure state is touched and
the functions are safe to call from worker threads. Runs that diverged (NaN or huge tails) or
are very short (N = 2 samples) still give readable figures.

Units: task positions in [m] (world frame of the robot base, task axes as named by
``Result.task_axes``), task velocities in [m/s] (angular parts of a pose task in [rad/s]),
joint velocities in [rad/s], torques in [N m], time in [s].
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pvfc._atomic import atomic_open
from pvfc.exceptions import VizError
from pvfc.viz._data import (
    as_2d,
    check_result,
    curve_points,
    field_region,
    field_velocity_at,
    finite_rows,
    joint_labels,
    logger,
    position_axes,
    task_labels,
)

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from pvfc.result import Result

__all__ = [
    "plot_all",
    "plot_estimator",
    "plot_field_error",
    "plot_field_path",
    "plot_torques",
]

DEFAULT_DPI = 150
LOG_MODES = ("panel", "inset", "axis", "none")

# Scoped style (applied with rc_context, never globally).
_STYLE = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 8.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.facecolor": "white",
    "savefig.facecolor": "white",
    "lines.linewidth": 1.3,
    "axes.formatter.useoffset": False,
}

_CURVE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 2.0, "zorder": 5}
_PATH_STYLE = {"color": "#d62728", "linewidth": 1.8, "zorder": 4}
_START_STYLE = {
    "marker": "o", "markersize": 8, "markerfacecolor": "#2ca02c", "markeredgecolor": "black",
    "linestyle": "none", "zorder": 6,
}
_TARGET_STYLE = {
    "marker": "*", "markersize": 15, "markerfacecolor": "gold", "markeredgecolor": "black",
    "linestyle": "none", "zorder": 6,
}
_END_STYLE = {
    "marker": "X", "markersize": 8, "markerfacecolor": "#d62728", "markeredgecolor": "black",
    "linestyle": "none", "zorder": 6,
}


# ------------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------------
def plot_all(
    result: Result, field: Any = None, out_dir: str | os.PathLike[str] = ".", *,
    dpi: int = DEFAULT_DPI, log: str = "panel",
) -> list[Path]:
    """Write the four standard plots of a run into ``out_dir``.

    Args:
        result: the run.
        field: the velocity field the run followed (``velocity``, ``curve_points``, ``region``,
            ...); ``None`` draws the path without the field and the curve.
        out_dir: output folder (created if missing).
        dpi: resolution of the PNGs [dots per inch].
        log: how the field error's norm is shown on a log scale, see :func:`plot_field_error`.

    Returns:
        The paths written: ``field_path.png``, ``field_error.png``, ``torques.png``,
        ``estimator.png`` in that order.

    Raises:
        VizError: the Result's series have inconsistent shapes, or a file cannot be written.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise VizError(f"cannot create the plot folder {out}: {exc}") from exc
    check_result(result)
    return [
        plot_field_path(result, field, out / "field_path.png", dpi=dpi),
        plot_field_error(result, out / "field_error.png", field=field, dpi=dpi, log=log),
        plot_torques(result, out / "torques.png", dpi=dpi),
        plot_estimator(result, out / "estimator.png", dpi=dpi),
    ]


def plot_field_path(
    result: Result, field: Any, path: str | os.PathLike[str], *, dpi: int = DEFAULT_DPI,
    grid: int = 35,
) -> Path:
    """Plot the velocity field, the desired curve and the end-effector path (Figs. 4-5).

    2-D tasks: streamlines of v(y) over the field's region (coloured by the speed ||v|| [m/s]),
    the desired curve (dashed), the path y(t) and its start (circle) and end (cross) points.
    3-D tasks (and the position part of pose tasks): a 3-D view of the curve, the path and a
    sparse quiver of the field, beside the projection onto the desired curve's best-fit plane
    with the in-plane streamlines. 1-D tasks: y(t) against the curve's values.

    The plotted area is the field's ``region()`` joined with the curve and the path; a path
    that runs far outside (a diverged run) is cut at one region size beyond it and flagged.

    Args:
        result: the run (task positions from ``Result.y`` [m]).
        field: the velocity field, or ``None`` (then only the path is drawn).
        path: the PNG to write.
        dpi: resolution [dots per inch].
        grid: number of grid points per axis where the field is evaluated (2-D; 3-D uses
            ``grid // 7`` points per axis for the quiver).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        VizError: inconsistent Result, ``grid`` < 4, or the file cannot be written.
    """
    check_result(result)
    if int(grid) < 4:
        raise VizError(f"grid={grid} is too coarse; use at least 4 points per axis")
    axes_names = position_axes(result)
    y = as_2d(result, "y")
    npos = min(len(axes_names), y.shape[1])
    positions = y[:, :npos]
    ok = finite_rows(positions)
    y_ref = y[np.argmax(ok)] if ok.any() else None
    curve = curve_points(field) if field is not None else None
    if curve is not None and curve.shape[1] != npos:
        logger.info(
            "field.curve_points() gives %d coordinates but the task has %d position axes; "
            "curve not drawn", curve.shape[1], npos,
        )
        curve = None
    with _figure_context(path, dpi) as (fig_factory, save):
        if npos >= 3:
            fig = fig_factory((13.0, 6.0))
            _field_path_3d(fig, result, field, positions[:, :3], curve, axes_names, y_ref, grid)
        elif npos == 2:
            fig = fig_factory((7.6, 6.4))
            _field_path_2d(fig, result, field, positions, curve, axes_names, y_ref, grid)
        else:
            fig = fig_factory((8.0, 4.5))
            _field_path_1d(fig, result, positions, curve, axes_names)
        return save(fig)


def plot_field_error(
    result: Result, path: str | os.PathLike[str], *, field: Any = None,
    dpi: int = DEFAULT_DPI, log: str = "panel",
) -> Path:
    """Plot the velocity field error v(y) - ydot (Fig. 6) and the contour error over time.

    The components of v(y) - ydot per task axis and its norm [m/s] (linear scale, as in the
    paper's Fig. 6), the norm on a log scale (where the convergence and the steady-state
    residual are readable), and the distance from the task position to the desired curve
    [m]. The convergence time of the run's metrics (if any) is marked, and with a field its
    convergence threshold (5 % of the nominal speed).

    Args:
        result: the run.
        path: the PNG to write.
        field: optional; its ``nominal_speed`` [m/s] gives the threshold line.
        dpi: resolution [dots per inch].
        log: ``"panel"`` (default): three panels, the norm on its own log-scale panel and the
            distance on a log scale; ``"inset"``: two linear panels with log-scale insets of
            the norm and of the distance; ``"axis"``: two panels on a log scale (absolute
            components); ``"none"``: two linear panels.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        VizError: inconsistent Result, unknown ``log`` mode, or the file cannot be written.
    """
    if log not in LOG_MODES:
        raise VizError(f"log={log!r} is not a log mode; valid: {', '.join(LOG_MODES)}")
    check_result(result)
    t = np.asarray(result.t, dtype=float)
    err = as_2d(result, "v") - as_2d(result, "ydot")
    with np.errstate(all="ignore"):
        norm = np.linalg.norm(err, axis=1)
    norm[~np.isfinite(norm)] = np.nan
    dist = as_2d(result, "distance")[:, 0]
    labels = task_labels(result)
    angular = any(lbl in ("rx", "ry", "rz") for lbl in labels)
    unit = "[m/s] ([rad/s] for rx, ry, rz)" if angular else "[m/s]"
    threshold = _threshold(field)
    conv = getattr(getattr(result, "metrics", None), "convergence_time", None)
    marker = "o" if t.size <= 3 else None
    norm_label = r"$\|v(y) - \dot y\|$"
    diverged = _diverged(result)

    with _figure_context(path, dpi) as (fig_factory, save):
        if log == "panel":
            fig = fig_factory((9.0, 9.0))
            ax_e, ax_n, ax_d = fig.subplots(3, 1, sharex=True, height_ratios=[3, 2, 2])
        else:
            fig = fig_factory((9.0, 7.2))
            ax_e, ax_d = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
            ax_n = None
        log_main = log == "axis"
        for i, lbl in enumerate(labels):
            comp = err[:, i]
            if log_main:
                _plot_positive(ax_e, t, np.abs(comp), lw=0.9, alpha=0.8, marker=marker,
                               label=f"$|v_{{{lbl}}} - \\dot y_{{{lbl}}}|$")
            else:
                ax_e.plot(t, comp, lw=0.9, alpha=0.85, marker=marker,
                          label=f"$v_{{{lbl}}} - \\dot y_{{{lbl}}}$")
        if log_main:
            _plot_positive(ax_e, t, norm, color="black", lw=1.8, marker=marker, label=norm_label)
            _set_log(ax_e, np.concatenate([np.abs(err).ravel(), norm]))
        else:
            ax_e.plot(t, norm, color="black", lw=1.8, marker=marker, label=norm_label)
            ax_e.axhline(0.0, color="0.5", lw=0.6, zorder=0)
            _robust_ylim(ax_e, np.column_stack([err, norm]), diverged=diverged)
        ax_e.set_ylabel(f"$v(y) - \\dot y$ {unit}")
        ax_e.set_title(_title("Velocity field error in operational space (Fig. 6)", result))

        if ax_n is not None:
            _plot_positive(ax_n, t, norm, color="black", lw=1.4, marker=marker, label=norm_label)
            scale = _set_log(ax_n, norm)
            ax_n.set_ylabel(f"norm {unit.split(' ')[0]}{scale}")
            ax_n.set_title("Norm of the field error" + (" (log scale)" if scale else ""))
        if threshold is not None:  # on the log panel when there is one
            (ax_n or ax_e).axhline(
                threshold, color="#2ca02c", lw=1.0, ls=":",
                label=f"threshold {threshold:.3g} m/s (5 % of nominal speed)",
            )
        if conv is not None and np.isfinite(conv):
            for ax in (a for a in (ax_e, ax_n, ax_d) if a is not None):
                ax.axvline(conv, color="#9467bd", lw=1.0, ls="-.",
                           label=f"convergence at {conv:.3g} s" if ax is not ax_d else None)
        ax_e.legend(loc="upper right", ncol=2 if len(labels) > 3 else 1)
        if ax_n is not None:
            ax_n.legend(loc="upper right")

        if log in ("axis", "panel"):
            _plot_positive(ax_d, t, dist, color="#1f77b4", marker=marker,
                           label="distance to the desired curve")
            ax_d.set_ylabel("contour error [m]" + _set_log(ax_d, dist))
        else:
            ax_d.plot(t, dist, color="#1f77b4", marker=marker,
                      label="distance to the desired curve")
            _robust_ylim(ax_d, dist, diverged=diverged, floor=0.0)
            ax_d.set_ylabel("contour error [m]")
        ax_d.set_xlabel("time $t$ [s]")
        ax_d.set_title("Contour error (distance from $y$ to the desired curve)")
        ax_d.legend(loc="upper right")
        if log == "inset":
            _log_inset(ax_e, t, norm, r"$\|v - \dot y\|$ [m/s], log")
            _log_inset(ax_d, t, dist, "distance [m], log")
        _note_divergence(ax_e, result)
        return save(fig)


def plot_torques(
    result: Result, path: str | os.PathLike[str], *, dpi: int = DEFAULT_DPI,
) -> Path:
    """Plot the applied joint torques tau (19) over time, one line per joint.

    Args:
        result: the run (``Result.tau`` [N m], [N] for prismatic joints).
        path: the PNG to write.
        dpi: resolution [dots per inch].

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        VizError: inconsistent Result, or the file cannot be written.
    """
    check_result(result)
    t = np.asarray(result.t, dtype=float)
    tau = as_2d(result, "tau")
    names = joint_labels(result)
    marker = "o" if t.size <= 3 else None
    with _figure_context(path, dpi) as (fig_factory, save):
        fig = fig_factory((9.0, 4.8))
        ax = fig.subplots()
        for i, name in enumerate(names):
            ax.plot(t, tau[:, i], lw=1.1, marker=marker, label=name, color=_joint_color(i))
        ax.axhline(0.0, color="0.5", lw=0.6, zorder=0)
        _robust_ylim(ax, tau, diverged=_diverged(result))
        _effort_limits(ax, result, tau)
        ax.set_xlabel("time $t$ [s]")
        ax.set_ylabel(r"joint torque $\tau$ [N m]")
        ax.set_title(_title("Joint torques (19)", result))
        ax.legend(loc="upper right", ncol=_ncol(len(names)), title="joint")
        _note_divergence(ax, result)
        return save(fig)


#: an effort limit is drawn to scale when it is within this factor of the largest |tau|
LIMIT_SCALE = 3.0


def _effort_limits(ax: Axes, result: Result, tau: np.ndarray) -> None:
    """Draw +-effort limit per joint (dashed, the joint's colour).

    A joint whose limit is far off the torque's scale (> LIMIT_SCALE x its peak) is named in a
    note instead.
    """
    lim = getattr(result, "effort_limit", None)
    if lim is None:
        return
    lim = np.asarray(lim, dtype=float).reshape(-1)
    if lim.size != tau.shape[1]:
        return
    fin = np.abs(tau[np.isfinite(tau).all(axis=1)]) if tau.size else np.zeros((0, lim.size))
    top = float(fin.max()) if fin.size else 0.0
    far = []
    names = joint_labels(result)
    for i, L in enumerate(lim):
        if not np.isfinite(L):
            continue
        if L <= LIMIT_SCALE * max(top, 1e-12):
            for sgn in (1.0, -1.0):
                ax.axhline(sgn * L, color=_joint_color(i), lw=0.9, ls="--", alpha=0.8,
                           zorder=1)
            lo, hi = ax.get_ylim()
            ax.set_ylim(min(lo, -1.05 * L), max(hi, 1.05 * L))
        else:
            far.append(f"{names[i]} {L:.3g}")
    if far:
        ax.text(0.01, 0.02, "effort limits off scale [N m]: " + ", ".join(far),
                transform=ax.transAxes, fontsize=7, color="0.35", va="bottom")
    if np.any(np.isfinite(lim)):
        ax.plot([], [], color="0.3", ls="--", lw=0.9, label="effort limit")


def plot_estimator(
    result: Result, path: str | os.PathLike[str], *, dpi: int = DEFAULT_DPI,
) -> Path:
    """Plot the estimator's xi (20) and the joint velocity tracking over time.

    Three panels sharing the time axis: xi = omega_d - vartheta per joint [rad/s]; the desired
    joint velocity omega_d (15) (solid) against the plant's qd (dashed) per joint [rad/s]; the
    joint velocity error omega_d - qd (16) [rad/s].

    Args:
        result: the run.
        path: the PNG to write.
        dpi: resolution [dots per inch].

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        VizError: inconsistent Result, or the file cannot be written.
    """
    check_result(result)
    t = np.asarray(result.t, dtype=float)
    xi = as_2d(result, "xi")
    wd = as_2d(result, "omega_d")
    qd = as_2d(result, "qd")
    names = joint_labels(result)
    marker = "o" if t.size <= 3 else None
    with _figure_context(path, dpi) as (fig_factory, save):
        from matplotlib.lines import Line2D

        fig = fig_factory((9.5, 8.6))
        ax_xi, ax_w, ax_e = fig.subplots(3, 1, sharex=True)
        for i, name in enumerate(names):
            color = _joint_color(i)
            ax_xi.plot(t, xi[:, i], color=color, lw=1.1, marker=marker, label=name)
            ax_w.plot(t, wd[:, i], color=color, lw=1.3, marker=marker)
            ax_w.plot(t, qd[:, i], color=color, lw=1.1, ls="--", marker=marker)
            ax_e.plot(t, wd[:, i] - qd[:, i], color=color, lw=1.1, marker=marker)
        for ax in (ax_xi, ax_e):
            ax.axhline(0.0, color="0.5", lw=0.6, zorder=0)
        diverged = _diverged(result)
        _robust_ylim(ax_xi, xi, diverged=diverged)
        _robust_ylim(ax_w, np.column_stack([wd, qd]), diverged=diverged)
        _robust_ylim(ax_e, wd - qd, diverged=diverged)
        ax_xi.set_ylabel(r"$\xi = \omega_d - \vartheta$ [rad/s]")
        ax_xi.set_title(_title(r"Estimator signal $\xi$ (20)", result))
        ax_xi.legend(loc="upper right", ncol=_ncol(len(names)), title="joint")
        ax_w.set_ylabel("joint velocity [rad/s]")
        ax_w.set_title(r"Velocity tracking: desired $\omega_d$ (15) vs plant $\dot q$")
        ax_w.legend(
            handles=[
                Line2D([], [], color="black", lw=1.3, label=r"$\omega_d$ (kinematic control)"),
                Line2D([], [], color="black", lw=1.1, ls="--", label=r"$\dot q$ (plant)"),
            ],
            loc="upper right",
        )
        ax_e.set_ylabel(r"$\tilde\omega = \omega_d - \dot q$ [rad/s]")
        ax_e.set_title("Joint velocity error (16)")
        ax_e.set_xlabel("time $t$ [s]")
        _note_divergence(ax_xi, result)
        return save(fig)


# ------------------------------------------------------------------------------------------
# figure plumbing
# ------------------------------------------------------------------------------------------
@contextlib.contextmanager
def _figure_context(path: str | os.PathLike[str], dpi: int) -> Iterator[tuple[Any, Any]]:
    """Scope the style, hand out a figure factory and an atomic PNG saver."""
    import matplotlib as mpl
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    target = Path(path)
    if int(dpi) <= 0:
        raise VizError(f"dpi={dpi} must be a positive number of dots per inch")

    def factory(size: tuple[float, float]) -> Figure:
        fig = Figure(figsize=size, dpi=dpi, layout="constrained")
        FigureCanvasAgg(fig)
        return fig

    def save(fig: Figure) -> Path:
        _save_atomic(fig, target, dpi)
        return target

    with mpl.rc_context(_STYLE), np.errstate(all="ignore"):
        yield factory, save


def _save_atomic(fig: Figure, target: Path, dpi: int) -> None:
    """Write the PNG through a temporary file in the same folder and ``os.replace``."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_open(target, "wb") as fh:
            fig.savefig(fh, format="png", dpi=dpi)
    except OSError as exc:
        raise VizError(f"cannot write the plot {target}: {exc}") from exc


def _title(text: str, result: Any) -> str:
    """Main title plus a second line naming the robot and the field."""
    bits = []
    if getattr(result, "robot", ""):
        bits.append(f"robot {result.robot}")
    if getattr(result, "field_type", ""):
        bits.append(f"field '{result.field_type}'")
    if getattr(result, "diverged", False):
        bits.append("DIVERGED")
    return text + ("\n" + ", ".join(bits) if bits else "")


def _joint_color(i: int) -> str:
    """A distinct colour per joint (tab10, then tab20 beyond ten joints)."""
    import matplotlib as mpl

    cmap = mpl.colormaps["tab10" if i < 10 else "tab20"]
    return mpl.colors.to_hex(cmap(i % cmap.N))


def _ncol(n: int) -> int:
    return 1 if n <= 4 else 2 if n <= 8 else 3


def _threshold(field: Any) -> float | None:
    speed = getattr(field, "nominal_speed", None) if field is not None else None
    try:
        speed = float(speed)
    except (TypeError, ValueError):
        return None
    from pvfc.verdict import threshold_for

    return threshold_for(speed) if np.isfinite(speed) and speed > 0 else None


def _diverged(result: Any) -> bool:
    """Whether a run blew up: flagged as diverged, or with non-finite values in its series."""
    if getattr(result, "diverged", False):
        return True
    return any(
        not np.all(np.isfinite(as_2d(result, name))) for name in ("q", "tau", "y", "v", "ydot")
    )


def _robust_ylim(
    ax: Axes, values: np.ndarray, *, diverged: bool = False, floor: float | None = None,
) -> None:
    """Set y limits that keep a diverged run readable.

    ``values`` has time along its first axis. For a run that did not diverge the limits cover
    every finite value. For a diverged run whose last 20 % of finite samples reach more than
    ten times the range of the first 80 % beyond that range (a blow-up at the end, not a
    transient at the start), the axis covers the first 80 % widened by its range on each
    side, so the run before the blow-up stays visible; a note says that values were cut.
    """
    arr = np.asarray(values, dtype=float)
    arr = arr.reshape(arr.shape[0], -1) if arr.ndim else arr.reshape(1, 1)
    finite = np.isfinite(arr)
    if not finite.any():
        return
    lo, hi = float(arr[finite].min()), float(arr[finite].max())
    cut = False
    rows = np.nonzero(finite.any(axis=1))[0]
    if diverged and rows.size >= 10:
        head = arr[rows[: int(0.8 * rows.size)]]
        head = head[np.isfinite(head)]
        a, b = float(head.min()), float(head.max())
        span = max(b - a, 1e-12 * max(abs(a), abs(b), 1.0))
        if lo < a - 10.0 * span or hi > b + 10.0 * span:
            lo, hi, cut = max(lo, a - span), min(hi, b + span), True
    span = hi - lo
    pad = 0.08 * span if span > 0 else max(abs(hi), 1.0) * 0.1
    low = lo - pad
    if floor is not None:
        low = floor if lo - floor < 0.2 * max(span, 1e-300) else max(floor, low)
    ax.set_ylim(low, hi + pad)
    if cut:
        ax.text(0.99, 0.02, "values beyond the axis are cut (blow-up)", transform=ax.transAxes,
                fontsize=7.5, color="#b00000", ha="right", va="bottom")


def _set_log(ax: Axes, values: np.ndarray) -> str:
    """Log scale when the positive finite values span at least a factor 10, else linear.

    Returns ", log scale" or "" (for the axis label).
    """
    vals = _positive(values).ravel()
    vals = vals[np.isfinite(vals)]
    if vals.size and vals.max() >= 10.0 * vals.min():
        ax.set_yscale("log")
        return ", log scale"
    return ""


def _positive(values: np.ndarray) -> np.ndarray:
    """Values for a log axis: NaN where not finite or not above 1e-10 of the largest value.

    (A series that starts at exactly 0, or at 1e-17 by rounding, would otherwise stretch a
    log axis over twenty decades.)
    """
    vals = np.asarray(values, dtype=float)
    good = np.isfinite(vals) & (vals > 0)
    if not good.any():
        return np.full(vals.shape, np.nan)
    floor = 1e-10 * float(vals[good].max())
    return np.where(good & (vals > floor), vals, np.nan)


def _plot_positive(ax: Axes, t: np.ndarray, values: np.ndarray, **kwargs: Any) -> None:
    """Plot on a log axis: non-positive and non-finite values become gaps."""
    ax.plot(t, _positive(values), **kwargs)


def _log_inset(ax: Axes, t: np.ndarray, values: np.ndarray, label: str) -> None:
    """Draw a small log-scale copy of a positive series in the upper right of ``ax``."""
    vals = _positive(values)
    if not np.any(np.isfinite(vals)):
        return
    ins = ax.inset_axes((0.58, 0.5, 0.4, 0.46))
    ins.plot(t, vals, color="black", lw=1.0, marker="o" if t.size <= 3 else None)
    ins.set_yscale("log")
    ins.set_title(label, fontsize=8, pad=2)
    ins.tick_params(labelsize=7)
    ins.grid(True, which="major", alpha=0.3)
    ins.set_facecolor("#fbfbfb")


def _note_divergence(ax: Axes, result: Any) -> None:
    message = getattr(result, "message", "") or ""
    if getattr(result, "diverged", False) or message:
        ax.text(
            0.01, 0.02, message or "run diverged", transform=ax.transAxes, fontsize=8,
            color="#b00000", ha="left", va="bottom",
            bbox={"facecolor": "white", "edgecolor": "#b00000", "alpha": 0.85, "pad": 2},
        )


# ------------------------------------------------------------------------------------------
# the field plots
# ------------------------------------------------------------------------------------------
def _is_point(curve: np.ndarray) -> bool:
    """Whether the "curve" is a single target point (an attractor field)."""
    return curve.shape[0] == 1 or float(np.ptp(curve, axis=0).max()) == 0.0


def _closed(curve: np.ndarray) -> np.ndarray:
    """Append the first point if the curve is closed (first and last points are neighbours)."""
    if curve.shape[0] < 3:
        return curve
    steps = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    gap = np.linalg.norm(curve[-1] - curve[0])
    if 0 < gap <= 3.0 * np.median(steps):
        return np.vstack([curve, curve[:1]])
    return curve


def _plot_box(
    region: tuple[np.ndarray, np.ndarray] | None, curve: np.ndarray | None, path: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Axis box (lo, hi) joining region, curve and path; whether the path was cut.

    A path that leaves the region + curve box by more than its size (a diverged run) is not
    allowed to stretch the box further.
    """
    boxes = []
    if region is not None:
        center, half = region
        boxes.append((center - half, center + half))
    if curve is not None and curve.size:
        boxes.append((curve.min(axis=0), curve.max(axis=0)))
    cut = False
    if path.size:
        p_lo, p_hi = path.min(axis=0), path.max(axis=0)
        if boxes:
            c_lo = np.min([b[0] for b in boxes], axis=0)
            c_hi = np.max([b[1] for b in boxes], axis=0)
            size = np.max(c_hi - c_lo) if np.max(c_hi - c_lo) > 0 else 1.0
            a_lo, a_hi = c_lo - size, c_hi + size
            cut = bool(np.any(p_lo < a_lo) or np.any(p_hi > a_hi))
            p_lo, p_hi = np.maximum(p_lo, a_lo), np.minimum(p_hi, a_hi)
        boxes.append((p_lo, p_hi))
    if not boxes:
        return np.array([-1.0, -1.0]), np.array([1.0, 1.0]), cut
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    span = float(np.max(hi - lo))
    span = span if span > 0 else max(0.1 * float(np.max(np.abs(lo))), 0.02)
    mid = 0.5 * (lo + hi)
    half = np.maximum(0.5 * (hi - lo), 0.5 * span * 0.25) + 0.08 * span
    return mid - half, mid + half, cut


def _axis_label(i: int, name: str) -> str:
    return f"$y_{{{i + 1}}}$ (world {name}) [m]"


def _streamplot(
    fig: Figure, ax: Axes, field: Any, lo: np.ndarray, hi: np.ndarray, grid: int,
    to_task: Any, project: Any, y_ref: np.ndarray | None,
) -> bool:
    """Streamlines of the field on a grid over [lo, hi] (plot coordinates).

    ``to_task`` maps (K, 2) plot coordinates to task positions, ``project`` maps task
    velocities to plot coordinates. Returns whether anything was drawn.
    """
    xs = np.linspace(lo[0], hi[0], grid)
    ys = np.linspace(lo[1], hi[1], grid)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    vel = field_velocity_at(field, to_task(pts), y_ref)
    vel2 = project(vel)
    u = np.ma.masked_invalid(vel2[:, 0].reshape(gx.shape))
    w = np.ma.masked_invalid(vel2[:, 1].reshape(gx.shape))
    if u.count() < 4:
        logger.info("the field could not be evaluated on the plot grid; no streamlines")
        return False
    speed = np.sqrt(u.filled(np.nan) ** 2 + w.filled(np.nan) ** 2)
    import matplotlib as mpl
    from matplotlib.colors import ListedColormap, Normalize

    # Blues without its near-white and near-black ends: visible on white, quiet under the path.
    cmap = ListedColormap(mpl.colormaps["Blues"](np.linspace(0.3, 0.85, 256)))
    strm = ax.streamplot(
        xs, ys, u, w, color=speed, cmap=cmap, norm=Normalize(0.0, float(np.nanmax(speed))),
        density=1.25, linewidth=0.85, arrowsize=0.9, zorder=1,
    )
    fig.colorbar(strm.lines, ax=ax, shrink=0.85, label=r"field speed $\|v(y)\|$ [m/s]")
    return True


def _draw_curve_path_2d(
    ax: Axes, curve: np.ndarray | None, path: np.ndarray, lo: np.ndarray, hi: np.ndarray,
    cut: bool,
) -> None:
    if curve is not None and _is_point(curve):
        ax.plot(curve[0, 0], curve[0, 1], label="target", **_TARGET_STYLE)
    elif curve is not None:
        c = _closed(curve)
        ax.plot(c[:, 0], c[:, 1], label="desired curve", **_CURVE_STYLE)
    if path.size:
        ax.plot(path[:, 0], path[:, 1], label="end-effector path", **_PATH_STYLE)
        ax.plot(path[0, 0], path[0, 1], label="start", **_START_STYLE)
        ax.plot(path[-1, 0], path[-1, 1], label="end", **_END_STYLE)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    if cut:
        ax.text(
            0.01, 0.99, "path leaves the plotted area", transform=ax.transAxes, fontsize=8,
            color="#b00000", ha="left", va="top",
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1},
        )
    ax.legend(loc="upper right", framealpha=0.9)


def _field_path_2d(
    fig: Figure, result: Any, field: Any, positions: np.ndarray, curve: np.ndarray | None,
    axes_names: tuple[str, ...], y_ref: np.ndarray | None, grid: int,
) -> None:
    ax = fig.subplots()
    path = positions[finite_rows(positions)]
    region = field_region(field, 2) if field is not None else None
    lo, hi, cut = _plot_box(region, curve, path)
    drawn = False
    if field is not None:
        drawn = _streamplot(fig, ax, field, lo, hi, int(grid), lambda p: p, lambda v: v, y_ref)
    _draw_demonstrations(ax, field, lambda p: p)
    _draw_curve_path_2d(ax, curve, path, lo, hi, cut)
    ax.set_xlabel(_axis_label(0, axes_names[0]))
    ax.set_ylabel(_axis_label(1, axes_names[1]))
    ax.set_title(_title(
        "Velocity field and end-effector path (Figs. 4-5)" if drawn
        else "End-effector path", result))


def _draw_demonstrations(ax: Axes, field: Any, to_plot: Any) -> None:
    """Draw a learned field's demonstrations (``field.demonstrations()``), if it has them."""
    demos = getattr(field, "demonstrations", None)
    if demos is None:
        return
    for i, d in enumerate(demos()):
        uv = to_plot(d)
        ax.plot(uv[:, 0], uv[:, 1], color="#555555", lw=1.0, ls=(0, (4, 2)), alpha=0.8,
                zorder=2, label="demonstrations" if i == 0 else None)


def _plane_basis(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and orthonormal rows (e1, e2, normal) of the best-fit plane of the points."""
    center = points.mean(axis=0)
    if points.shape[0] < 3:
        return center, np.eye(3)
    _, _, vt = np.linalg.svd(points - center, full_matrices=True)
    basis = vt.copy()
    if np.linalg.det(basis) < 0:
        basis[2] *= -1.0
    return center, basis


def _field_path_3d(
    fig: Figure, result: Any, field: Any, positions: np.ndarray, curve: np.ndarray | None,
    axes_names: tuple[str, ...], y_ref: np.ndarray | None, grid: int,
) -> None:
    path = positions[finite_rows(positions)]
    region = field_region(field, 3) if field is not None else None
    lo, hi, cut = _plot_box(region, curve, path)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    axp = fig.add_subplot(1, 2, 2)
    engine = fig.get_layout_engine()
    if engine is not None:  # room for the 3-D view's z label, which the layout does not see
        engine.set(wspace=0.12)

    # --- 3-D view: curve, path, sparse quiver.
    if field is not None:
        k = max(3, int(grid) // 7)
        axes_lin = [np.linspace(lo[i], hi[i], k + 2)[1:-1] for i in range(3)]
        gx, gy, gz = np.meshgrid(*axes_lin, indexing="ij")
        pts = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
        vel = field_velocity_at(field, pts, y_ref)
        good = finite_rows(vel)
        if good.any():
            speed = np.linalg.norm(vel[good], axis=1)
            # Typical arrows (90th percentile of the speed) span 80 % of the grid spacing.
            spacing = float(np.min(hi - lo)) / (k + 1)
            scale = 0.8 * spacing / max(float(np.quantile(speed, 0.9)), 1e-12)
            ax3.quiver(
                pts[good, 0], pts[good, 1], pts[good, 2],
                vel[good, 0] * scale, vel[good, 1] * scale, vel[good, 2] * scale,
                color="#4c72b0", alpha=0.55, linewidth=0.8, arrow_length_ratio=0.35,
                label="field v(y)",
            )
    if curve is not None and _is_point(curve):
        ax3.plot([curve[0, 0]], [curve[0, 1]], [curve[0, 2]], label="target", **_TARGET_STYLE)
    elif curve is not None:
        c = _closed(curve)
        ax3.plot(c[:, 0], c[:, 1], c[:, 2], label="desired curve", **_CURVE_STYLE)
    if path.size:
        clipped = np.clip(path, lo, hi)
        ax3.plot(clipped[:, 0], clipped[:, 1], clipped[:, 2], label="end-effector path",
                 **_PATH_STYLE)
        ax3.plot([path[0, 0]], [path[0, 1]], [path[0, 2]], label="start", **_START_STYLE)
        ax3.plot([clipped[-1, 0]], [clipped[-1, 1]], [clipped[-1, 2]], label="end",
                 **_END_STYLE)
    ax3.set_xlim(lo[0], hi[0])
    ax3.set_ylim(lo[1], hi[1])
    ax3.set_zlim(lo[2], hi[2])
    ax3.set_box_aspect(tuple(np.maximum(hi - lo, 1e-9)))
    for i, setter in enumerate((ax3.set_xlabel, ax3.set_ylabel, ax3.set_zlabel)):
        setter(_axis_label(i, axes_names[i] if i < len(axes_names) else "xyz"[i]))
    ax3.set_title(_title("Velocity field and end-effector path (3-D)", result))
    ax3.legend(loc="upper left", fontsize=8)

    # --- projection onto the best-fit plane of the curve (or of the path).
    ref = curve if curve is not None and curve.shape[0] >= 3 and not _is_point(curve) else path
    if ref.shape[0] == 0:
        axp.set_axis_off()
        return
    center, basis = _plane_basis(ref)
    e12 = basis[:2]

    def to_plane(p: np.ndarray) -> np.ndarray:
        return (p - center) @ e12.T

    def to_task(uv: np.ndarray) -> np.ndarray:
        return center + uv @ e12

    path_uv = to_plane(path) if path.size else np.zeros((0, 2))
    curve_uv = to_plane(curve) if curve is not None else None
    region_uv = None
    if region is not None:
        corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3, indexing="ij")).reshape(3, -1).T
        box_uv = to_plane(region[0] + corners * region[1])
        region_uv = (0.5 * (box_uv.max(0) + box_uv.min(0)), 0.5 * (box_uv.max(0) - box_uv.min(0)))
    plo, phi, pcut = _plot_box(region_uv, curve_uv, path_uv)
    drawn = False
    if field is not None:
        drawn = _streamplot(fig, axp, field, plo, phi, int(grid), to_task,
                            lambda v: v @ e12.T, y_ref)
    _draw_demonstrations(axp, field, to_plane)
    _draw_curve_path_2d(axp, curve_uv, path_uv, plo, phi, pcut or cut)
    axp.set_xlabel("$u$ [m] along (" + ", ".join(f"{c:.2f}" for c in e12[0]) + ")")
    axp.set_ylabel("$w$ [m] along (" + ", ".join(f"{c:.2f}" for c in e12[1]) + ")")
    axp.set_title("Projection onto the desired curve's plane"
                  + (" (in-plane field)" if drawn else ""))


def _field_path_1d(
    fig: Figure, result: Any, positions: np.ndarray, curve: np.ndarray | None,
    axes_names: tuple[str, ...],
) -> None:
    ax = fig.subplots()
    t = np.asarray(result.t, dtype=float)
    ax.plot(t, positions[:, 0], label="end-effector position", **_PATH_STYLE)
    if curve is not None:
        for k, value in enumerate(np.unique(np.round(curve[:, 0], 12))[:5]):
            ax.axhline(value, label="desired set" if k == 0 else None, **_CURVE_STYLE)
    ax.set_xlabel("time $t$ [s]")
    ax.set_ylabel(_axis_label(0, axes_names[0] if axes_names else "x"))
    ax.set_title(_title("End-effector position (1-D task)", result))
    ax.legend(loc="upper right")

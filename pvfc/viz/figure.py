"""One matplotlib figure of a run for interactive use: :meth:`pvfc.result.Result.plot`.

Four panels: the task path (the first two position axes, with the field's curve when given),
the field error ||v(y) - ydot|| [m/s] and the distance to the curve [m] on log scales, and the
joint torques [N m] ([N] for prismatic joints). The files a run writes are drawn by
:mod:`pvfc.viz.plots`; this figure is for a notebook or a script (``fig.savefig``). It takes
any object with the :class:`~pvfc.result.Result` attributes (this module does not import it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pvfc.viz._data import as_2d, check_result, joint_labels

#: figure size [inch]
SIZE = (10.0, 7.0)


def _field_of(result: Any) -> Any:
    """The run's field rebuilt from ``result.scenario``, or None when it cannot be.

    ``center: auto`` is taken from the summary's ``chosen``; without a field the path is drawn
    alone.
    """
    spec = dict((getattr(result, "scenario", None) or {}).get("field") or {})
    if not spec:
        return None
    chosen = ((getattr(result, "summary", None) or {}).get("chosen") or {}).get("field_center")
    holder = spec.get("position") if isinstance(spec.get("position"), dict) else spec
    if holder.get("center") == "auto":
        if not chosen or chosen.get("value") is None:
            return None
        holder = dict(holder, center=chosen["value"])
        spec = dict(spec, position=holder) if "position" in spec else holder
    try:
        from pvfc import fields

        return fields.make(spec)
    except Exception:  # noqa: BLE001 - drawing the curve is optional
        return None


def result_figure(result: Any, field: Any = None):
    """The four-panel figure of ``result`` (module docstring); returns a matplotlib Figure.

    ``field`` defaults to the run's own (rebuilt from ``result.scenario``).

    Raises:
        VizError: the Result's series have inconsistent shapes.
    """
    from matplotlib.figure import Figure  # lazy: no global pyplot state

    check_result(result)
    if field is None:
        field = _field_of(result)
    t = np.asarray(result.t, dtype=float)
    fig = Figure(figsize=SIZE, layout="constrained")
    (ax_p, ax_e), (ax_d, ax_t) = fig.subplots(2, 2)
    # -- the path in the task's first two position axes --------------------------------------
    y = as_2d(result, "y")
    axes = [a for a in getattr(result, "task_axes", ()) if not str(a).startswith("r")]
    k = min(2, y.shape[1], max(len(axes), 1))
    names = axes[:k] if len(axes) >= k else [f"y{i + 1}" for i in range(k)]
    if field is not None:
        try:
            curve = np.asarray(field.curve_points(), dtype=float)
        except Exception:  # a field without a curve (a point target draws nothing)
            curve = None
        if curve is not None and curve.ndim == 2 and curve.shape[1] >= k and curve.shape[0] > 1:
            ax_p.plot(*(curve[:, i] for i in range(k)), color="0.6", lw=2, label="curve")
    if k == 2:
        ax_p.plot(y[:, 0], y[:, 1], lw=1.2, color="C0", label="end effector")
        ax_p.plot(y[:1, 0], y[:1, 1], "o", color="C0")
        ax_p.set_xlabel(f"{names[0]} [m]")
        ax_p.set_ylabel(f"{names[1]} [m]")
        ax_p.set_aspect("equal", adjustable="datalim")
    else:
        ax_p.plot(t, y[:, 0], lw=1.2, color="C0", label="end effector")
        ax_p.set_xlabel("time t [s]")
        ax_p.set_ylabel(f"{names[0]} [m]")
    ax_p.legend(loc="best", fontsize="small")
    ax_p.set_title("task path")
    # -- the field error and the contour error, log scale ------------------------------------
    err = np.linalg.norm(as_2d(result, "v") - as_2d(result, "ydot"), axis=1)
    dist = np.asarray(result.distance, dtype=float).reshape(-1)
    for ax, values, label in ((ax_e, err, "||v(y) - ydot|| [m/s]"),
                              (ax_d, dist, "distance to the curve [m]")):
        shown = np.where(np.isfinite(values) & (values > 0), values, np.nan)
        ax.plot(t, shown, lw=1.0, color="C1" if ax is ax_e else "C2")
        if np.any(np.isfinite(shown)):
            ax.set_yscale("log")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(label)
    ax_e.set_title("field error")
    ax_d.set_title("contour error")
    # -- torques -----------------------------------------------------------------------------
    tau = as_2d(result, "tau")
    units = tuple(getattr(result, "joint_units", ()) or ())
    for i, name in enumerate(joint_labels(result)):
        ax_t.plot(t, tau[:, i], lw=1.0, label=name)
    unit = "N m" if not units or all(u == "rad" for u in units) else (
        "N" if all(u == "m" for u in units) else "N m | N")
    ax_t.set_xlabel("time t [s]")
    ax_t.set_ylabel(f"joint torque [{unit}]")
    ax_t.set_title("torques (19)")
    if tau.shape[1] <= 8:
        ax_t.legend(loc="best", fontsize="x-small", ncol=2)
    title = f"{getattr(result, 'robot', '')}, {getattr(result, 'field_type', '')}".strip(", ")
    if title:
        fig.suptitle(title)
    return fig

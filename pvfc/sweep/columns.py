"""The sweep's files and the columns of ``results.csv``, in order (a documented user file).

A row is :data:`FIXED_COLUMNS`, then one column per grid key, then :data:`TAIL_COLUMNS`
(the package docstring of :mod:`pvfc.sweep` describes each column).
"""

from __future__ import annotations

RESULTS_FILE = "results.csv"
#: the units and meanings of results.csv's columns, written beside it (issue 30)
COLUMNS_FILE = "columns.json"
#: version of the columns.json layout
COLUMNS_SCHEMA_VERSION = 1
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
TAIL_COLUMNS = ("q0", *SCALAR_METRICS, *LIST_METRICS, "diverged", "converged", "message",
                "passed", "verdict")
#: columns added since the first version: a folder written without them resumes with its own
#: header (their cells read as None)
ADDED_COLUMNS = frozenset({"converged", "velocity_error_rms", "velocity_lag", "passed",
                           "verdict"})
#: metrics that can be plotted (list metrics as their maximum over joints) and their units
PLOTTABLE = {
    "field_error_rms": "m/s", "field_error_max": "m/s", "field_error_initial": "m/s",
    "contour_error_rms": "m", "contour_error_max": "m", "convergence_time": "s",
    "saturated_fraction": "-", "wall_time": "s", "real_time_factor": "-", "cell_time": "s",
    "cpu_time": "s", "torque_peak": "N m", "torque_chatter": "N m", "joint_drift": "rad",
    "velocity_error_rms": "rad/s", "velocity_lag": "s",
}
STATUSES = ("ok", "diverged", "error")

#: unit and meaning of each fixed and tail column of results.csv ("1": a pure number;
#: None: text). Per-joint lists carry the revolute unit; a prismatic joint's entry is in
#: [m], [N] instead.
COLUMN_INFO: dict[str, tuple[str | None, str]] = {
    "cell_id": (None, "16 hex digits of the SHA-256 of the cell's grid overrides, sample, seed "
                "and spread"),
    "cell": ("1", "run index"),
    "combo": ("1", "grid point index"),
    "sample": ("1", "random initial state index (empty without --samples)"),
    "seed": ("1", "seed of the random initial states (empty without --samples)"),
    "status": (None, "ok, diverged or error"),
    "error": (None, "exception type and message of a failed cell"),
    "started_at": (None, "UTC start of the cell, ISO 8601"),
    "finished_at": (None, "UTC end of the cell, ISO 8601"),
    "cell_time": ("s", "the cell's wall time, loading and building included"),
    "cpu_time": ("s", "CPU time of the worker process meanwhile"),
    "worker": (None, "host:pid of the worker"),
    "overrides": (None, "the grid overrides, a JSON object"),
    "q0": ("rad", "the initial joint positions run, a JSON list ([m] for prismatic joints)"),
    "field_error_rms": ("m/s", "RMS of ||v(y) - ydot|| over the last half of the run"),
    "field_error_max": ("m/s", "maximum of ||v(y) - ydot|| over the last half"),
    "field_error_initial": ("m/s", "||v(y) - ydot|| at t = 0"),
    "contour_error_rms": ("m", "RMS distance to the curve over the last half"),
    "contour_error_max": ("m", "maximum distance to the curve over the last half"),
    "convergence_time": ("s", "convergence time (pvfc.verdict); empty: never"),
    "saturated_fraction": ("1", "fraction of control samples with a clipped torque"),
    "wall_time": ("s", "wall-clock duration of the simulation"),
    "real_time_factor": ("1", "simulated time / wall time"),
    "velocity_error_rms": ("rad/s", "RMS of the estimator's velocity error over the last half"),
    "velocity_lag": ("s", "lag of the velocity estimate behind the true velocity"),
    "torque_peak": ("N m", "max |tau_i| per joint, a JSON list ([N] for prismatic joints)"),
    "torque_chatter": ("N m", "std of the sample-to-sample torque change per joint, JSON list"),
    "joint_drift": ("rad", "max |q_i(t) - q_i(0)| per joint, a JSON list"),
    "joint_limits_violated": (None, "names of the joints that left their limits, JSON list"),
    "diverged": (None, "true when the run was stopped by the divergence monitor"),
    "converged": (None, "the verdict's convergence (pvfc.verdict)"),
    "message": (None, "why the run stopped early, or empty"),
}


def columns_document(header: list[str], grid_keys: list[str]) -> dict:
    """The ``columns.json`` mapping for a results.csv ``header``.

    A grid key's unit comes from the scenario schema's description when it names one, else
    None.
    """
    from pvfc.config import key_unit

    cols = {}
    for name in header:
        if name in COLUMN_INFO:
            unit, text = COLUMN_INFO[name]
        elif name in grid_keys:
            unit, text = key_unit(name), f"the grid value of the scenario key {name}"
        else:
            unit, text = None, ""
        cols[name] = {"unit": unit, "description": text}
    return {"schema_version": COLUMNS_SCHEMA_VERSION, "file": RESULTS_FILE, "columns": cols}

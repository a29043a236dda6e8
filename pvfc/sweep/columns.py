"""The sweep's files and the columns of ``results.csv``, in order (a documented user file).

A row is :data:`FIXED_COLUMNS`, then one column per grid key, then :data:`TAIL_COLUMNS`
(the package docstring of :mod:`pvfc.sweep` describes each column).
"""

from __future__ import annotations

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

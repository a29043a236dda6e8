"""The result of a closed-loop run: time series and metrics.

Plots and exports take a :class:`Result` as input; the numerical core never imports matplotlib
or meshcat. All arrays are sampled at the logging instants ``t`` (every ``log_every``-th control
sample).

Frames and units: joint quantities are in joint coordinates (angles [rad] for revolute joints,
[m] for prismatic); task quantities are in the world frame of the robot's base (Pinocchio's
universe frame), positions in [m], velocities in [m/s] (and [rad/s] for the angular part of a
pose task).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from pvfc.exceptions import MissingDependencyError
from pvfc.verdict import DEFAULT_WINDOW

#: the nine entries of a pose task's rotation matrix in y, row-major
ROTATION_LABELS = ("R00", "R01", "R02", "R10", "R11", "R12", "R20", "R21", "R22")
#: the torque unit of a joint by its position unit
_FORCE = {"rad": "N m", "m": "N"}


class Column(NamedTuple):
    """One column of a run's time series table (``trajectory.csv``, the DataFrame).

    Attributes:
        name: the column's name, e.g. ``"q[joint1]"`` (``trajectory.csv`` adds the unit).
        unit: its SI unit, e.g. ``"rad"``, ``"m/s"``, ``"N m"``; ``"1"`` for a pure number.
        values: the samples, shape (N,) (a view into the Result's array).
    """

    name: str
    unit: str
    values: np.ndarray


@dataclass(frozen=True)
class Metrics:
    """Scalar figures of a run (the ``summary.json`` contract of DESIGN.md).

    Attributes:
        field_error_rms: RMS of ||v(y) - ydot|| over the last half of the run [m/s].
        field_error_max: maximum of ||v(y) - ydot|| over the last half [m/s].
        field_error_initial: ||v(y) - ydot|| at t = 0 [m/s].
        contour_error_rms: RMS of the distance from y to the desired curve over the last half [m].
        contour_error_max: maximum of that distance over the last half [m].
        convergence_time: first time after which the field error's moving RMS (window
            ``convergence_window``, every control sample) stays below the convergence threshold
            (5 % of the field's nominal speed) until the end [s]; ``None`` if never
            (:mod:`pvfc.verdict`).
        torque_peak: max |tau_i| over the run, per joint [N m] (or [N] for prismatic joints).
        torque_chatter: standard deviation of the sample-to-sample torque change, per joint [N m].
        joint_drift: max |q_i(t) - q_i(0)| over the run, per joint [rad] (self-motion indicator).
        joint_limits_violated: names of joints that left their position limits.
        saturated_fraction: fraction of control samples in which a torque was clipped.
        wall_time: wall-clock duration of the simulation loop [s], from its first control
            period to its end: building the model and the controller, compiling or loading the
            kernels and writing the outputs are not in it (``startup_time``).
        real_time_factor: simulated time / wall time (> 1 is faster than real time).
        diverged: whether the run was stopped by the divergence monitor.
        undefined_samples: logged samples at which the field (its velocity or its distance) is
            undefined at the true task position; the field and contour figures above leave
            them out, and the run's verdict fails when they exceed 1 % of the samples.
        velocity_scaled_fraction: fraction of control samples in which the joint velocity limits
            slowed omega_d down (s(q) < 1, :mod:`pvfc.limits`).
        converged: the verdict's convergence (:func:`pvfc.verdict.is_converged`).
        contour_error_final: mean distance to the curve over the last window [m].
        contour_tolerance: the distance ``contour_error_final`` must stay below [m].
        convergence_window: the moving-RMS window of ``convergence_time`` [s].
        velocity_error_rms: RMS over the last half of ||vartheta - qdot||, the estimator's
            velocity estimate vartheta = omega_d - xi against the true joint velocity [rad/s].
        velocity_lag: the shift of the estimate against the true velocity that maximises their
            cross-correlation over the last half (positive: the estimate lags) [s]; ``None``
            when undefined (no motion).
        convergence_threshold: the field-error threshold of the convergence time [m/s]:
            max(5 % of the nominal speed, 2 x ``encoder_floor``) (:mod:`pvfc.verdict`).
        encoder_floor: the field error's floor set by the position sensor's quantization and
            noise through the joint loop [m/s] (:func:`pvfc.verdict.encoder_floor`; 0 ideal).
        effort_limit: the URDF's effort limit per joint [N m] (``None`` where it has none).
        effort_exceeded_fraction: share of the control samples whose applied |tau_i| is above
            joint i's effort limit.
        effort_exceeded: one ``{"joint", "peak", "limit", "fraction"}`` per joint above its
            limit (the verdict fails).
        startup_time: wall-clock time from the start of the run (:func:`pvfc.runner.build`;
            ``pvfc run``: the command's start) to the loop's first control period [s]: loading
            the robot, building the field and the controller, compiling the kernels (the first
            time) or loading them from the cache; ``None`` when the loop ran without a build.
    """

    field_error_rms: float
    field_error_max: float
    field_error_initial: float
    contour_error_rms: float
    contour_error_max: float
    convergence_time: float | None
    torque_peak: list[float]
    torque_chatter: list[float]
    joint_drift: list[float]
    joint_limits_violated: list[str]
    saturated_fraction: float
    wall_time: float
    real_time_factor: float
    diverged: bool
    undefined_samples: int = 0
    velocity_scaled_fraction: float = 0.0
    converged: bool = False
    contour_error_final: float = float("nan")
    contour_tolerance: float = float("nan")
    convergence_window: float = DEFAULT_WINDOW
    velocity_error_rms: float = float("nan")
    velocity_lag: float | None = None
    convergence_threshold: float = float("nan")
    encoder_floor: float = 0.0
    effort_limit: list[float | None] = field(default_factory=list)
    effort_exceeded_fraction: list[float] = field(default_factory=list)
    effort_exceeded: list[dict[str, Any]] = field(default_factory=list)
    startup_time: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """Return the metrics as a JSON-ready mapping."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class Result:
    """Time series of a closed-loop run (N logged samples, n joints, task dimension m).

    Attributes:
        t: time [s], shape (N,).
        q: joint positions of the plant (true, not measured), shape (N, n).
        qd: joint velocities of the plant, shape (N, n).
        q_meas: joint positions as the controller saw them (after the sensor), shape (N, n).
        y: task coordinates h(q), shape (N, ny) (ny = m for position tasks; 12 for a pose task:
            position [m] then the rotation matrix row-major).
        ydot: task velocity J(q) qd, shape (N, m) [m/s] (angular part [rad/s] for pose tasks).
        v: desired field velocity v(y), shape (N, m).
        omega_d: desired joint velocity (15), shape (N, n) [rad/s].
        xi: the estimator's velocity-error signal xi = omega_d - vartheta (20), shape (N, n).
        tau: applied joint torques, shape (N, n) [N m].
        distance: distance from the task position to the desired curve, shape (N,) [m].
        p_world: end-effector position in the world frame, shape (N, 3) [m] (``None`` if the
            producer did not record it).
        robot: robot name.
        joint_names: the n controlled joints.
        task_axes: names of the task coordinates.
        field_type: the field's ``type``.
        metrics: the figures of the run (filled by the loop when the run ends).
        diverged: whether the run stopped on divergence.
        message: why it stopped early, or "" if it ran to the end.
        scenario: the resolved scenario mapping the run came from (may be empty).
        safety: the safety layer's counts and stop reason (None when it was off).
        realtime: achieved period, compute time, jitter, overruns of a real-time run.
        interrupted: the run was stopped by Ctrl-C (``KeyboardInterrupt``) before its end; the
            series hold what was computed up to then (``pvfc run`` writes them, exit 130).
        effort_limit: the robot's effort limit per joint, shape (n,) [N m] (inf where none;
            ``torques.png`` draws them), or None.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_meas: np.ndarray
    y: np.ndarray
    ydot: np.ndarray
    v: np.ndarray
    omega_d: np.ndarray
    xi: np.ndarray
    tau: np.ndarray
    distance: np.ndarray
    p_world: np.ndarray | None = None
    robot: str = ""
    joint_names: tuple[str, ...] = ()
    task_axes: tuple[str, ...] = ()
    field_type: str = ""
    metrics: Metrics | None = None
    diverged: bool = False
    message: str = ""
    scenario: dict[str, Any] = field(default_factory=dict)
    #: what the safety layer did (counts per element, finished, reason), or None without it
    safety: dict[str, Any] | None = None
    #: real-time figures (:func:`pvfc.sim.realtime.run_realtime`), or None offline
    realtime: dict[str, Any] | None = None
    #: stopped by Ctrl-C before the end (the data up to then are kept)
    interrupted: bool = False
    #: the robot's effort limits (n,) [N m], inf where none (None: unknown)
    effort_limit: np.ndarray | None = None
    #: position unit per joint, ``"rad"`` or ``"m"`` (prismatic); empty: all ``"rad"``
    joint_units: tuple[str, ...] = ()
    #: wall-clock time the run started, POSIX seconds (UTC); None when not recorded
    start_time: float | None = None
    #: the ``summary.json`` mapping of the run (set by :func:`pvfc.run`; None otherwise)
    summary: dict[str, Any] | None = None
    #: ``time.perf_counter()`` [s] at the loop's first control period (a process-local clock;
    #: the runner turns it into ``metrics.startup_time``), or None
    loop_started: float | None = field(default=None, repr=False, compare=False)

    @property
    def field_error(self) -> np.ndarray:
        """||v(y) - ydot|| at every logged sample, shape (N,) [m/s]."""
        return np.linalg.norm(self.v - self.ydot, axis=1)

    @property
    def task_position(self) -> np.ndarray:
        """The position part of y, shape (N, min(ny, 3)) [m] (public API).

        The task position in the world frame of the robot's base: all of y for a position
        task (e.g. (x, z) of a planar arm), the first three entries (p) of a pose task's y.
        """
        return self.y[:, : min(self.y.shape[1], 3)]

    SERIES = (
        "t", "q", "qd", "q_meas", "y", "ydot", "v", "omega_d", "xi", "tau", "distance", "p_world",
    )

    def columns(self) -> list[Column]:
        """The time series as named columns with units, in ``trajectory.csv``'s order.

        Joint columns are ``KEY[joint name]`` (units by joint kind: [rad], [rad/s], [N m] for a
        revolute joint, [m], [m/s], [N] for a prismatic one); task columns ``KEY[axis]`` (a
        pose task's y: ``y[x] y[y] y[z]`` [m], then the rotation matrix ``y[R00]..y[R22]`` [1];
        its velocities ``x y z`` [m/s], ``rx ry rz`` [rad/s]); ``p_world[x|y|z]`` [m]; the
        scalars ``t`` [s] and ``distance`` [m].
        """
        n = self.q.shape[1] if self.q.ndim == 2 else 1
        joints = tuple(self.joint_names) or tuple(f"j{i}" for i in range(n))
        units = tuple(self.joint_units) if len(self.joint_units) == len(joints) \
            else ("rad",) * len(joints)
        task = tuple(self.task_axes)
        rate = [f"{u}/s" for u in units]
        joint_cols = {
            "q": units, "q_meas": units, "qd": rate, "omega_d": rate, "xi": rate,
            "tau": [_FORCE.get(u, "N m") for u in units],
        }
        task_rate = ["rad/s" if a.startswith("r") else "m/s" for a in task]
        cols: list[Column] = []
        for key in self.SERIES:
            arr = getattr(self, key)
            if arr is None:
                continue
            arr = np.asarray(arr)
            arr2 = arr.reshape(arr.shape[0], -1)
            width = arr2.shape[1]
            if key == "t":
                labels, unit_list = None, ["s"]
            elif key == "distance":
                labels, unit_list = None, ["m"]
            elif key in joint_cols:
                labels, unit_list = joints, list(joint_cols[key])
            elif key == "y":
                if width == len(task) and all(not a.startswith("r") for a in task):
                    labels, unit_list = task, ["m"] * width
                else:  # a pose task: position, then the rotation matrix row-major
                    labels = ("x", "y", "z", *ROTATION_LABELS)
                    unit_list = ["m"] * 3 + ["1"] * 9
            elif key in ("ydot", "v"):
                labels, unit_list = task, task_rate
            elif key == "p_world":
                labels, unit_list = ("x", "y", "z"), ["m"] * 3
            else:
                labels, unit_list = None, ["1"] * width
            if labels is not None and len(labels) != width:
                labels = tuple(str(i) for i in range(width))
            if len(unit_list) != width:
                unit_list = [unit_list[0] if unit_list else "1"] * width
            if labels is None and width == 1:
                cols.append(Column(key, unit_list[0], arr2[:, 0]))
                continue
            labels = labels or tuple(str(i) for i in range(width))
            cols += [Column(f"{key}[{lab}]", unit_list[i], arr2[:, i])
                     for i, lab in enumerate(labels)]
        return cols

    def to_dataframe(self):
        """The time series as a :class:`pandas.DataFrame`, one row per logged sample.

        Columns are those of ``trajectory.csv`` without the unit (``t``, ``q[joint1]``, ...,
        see :meth:`columns`); ``df.attrs["units"]`` maps each column to its unit.

        Raises:
            MissingDependencyError: pandas is not installed (``pip install 'pvfc[pandas]'``).
        """
        try:
            import pandas as pd
        except ImportError:
            raise MissingDependencyError(
                "Result.to_dataframe() needs pandas, which is not installed: "
                "pip install 'pvfc[pandas]' (or pip install pandas)") from None
        cols = self.columns()
        df = pd.DataFrame({c.name: c.values for c in cols})
        df.attrs["units"] = {c.name: c.unit for c in cols}
        return df

    def plot(self, field: Any = None):
        """A matplotlib figure of the run: the task path, the field and contour errors, torques.

        Args:
            field: the run's field (draws its curve under the path); ``None``: the path only.

        Returns:
            A :class:`matplotlib.figure.Figure` (not shown; ``fig.savefig(...)`` or
            ``plt.show()``).
        """
        from pvfc.viz.figure import result_figure  # lazy: the core never imports matplotlib

        return result_figure(self, field)

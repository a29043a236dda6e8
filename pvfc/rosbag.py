"""A run as a ROS 2 bag (MCAP storage), for PlotJuggler, Foxglove and ``ros2 bag``.

``output.rosbag: true`` makes :func:`pvfc.runner.write_outputs` call :func:`write_bag`, which
writes the folder ``rosbag/`` (``metadata.yaml`` and one ``.mcap`` file) with the pure-Python
`rosbags <https://gitlab.com/ternaris/rosbags>`_ library: no ROS installation is needed
(``pip install 'pvfc[rosbag]'``). Every logged sample gives one message per topic, stamped
(header and bag time) ``start_time + t`` [ns since the epoch, UTC]; ``frame_id`` is ``world``,
the robot's base world frame (Pinocchio's universe frame). Standard message types only:

=============================  ===================================  ============================
topic                          type                                 content
=============================  ===================================  ============================
``/pvfc/joint_states``         ``sensor_msgs/msg/JointState``       true q, qdot, tau
``/pvfc/joint_states/measured``  ``sensor_msgs/msg/JointState``     q as measured, tau
``/pvfc/omega_d``              ``sensor_msgs/msg/JointState``       velocity: omega_d (15)
``/pvfc/xi``                   ``sensor_msgs/msg/JointState``       velocity: xi (20)
``/pvfc/tip``                  ``geometry_msgs/msg/PointStamped``   end-effector position
``/pvfc/closest_point``        ``geometry_msgs/msg/PointStamped``   nearest curve point
``/pvfc/field_velocity``       ``geometry_msgs/msg/Vector3Stamped``  v(y), linear part
``/pvfc/task_velocity``        ``geometry_msgs/msg/Vector3Stamped``  ydot, linear part
``/pvfc/distance``             ``std_msgs/msg/Float64``             distance to the curve
=============================  ===================================  ============================

Units: [rad], [rad/s], [N m] ([m], [m/s], [N] for prismatic joints), [m], [m/s]. Task vectors
are placed on their world axes (a planar x-z task has y = 0 in ``field_velocity``); the tip is
the end effector's world position, and the closest point is the nearest point of the field's
curve polyline (:meth:`pvfc.fields.Field.curve_points`), in the task axes, the other axes
taken from the tip.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from pvfc._outdir import FOLDER_MARKER
from pvfc.exceptions import ConfigError, MissingDependencyError

#: the bag's folder name in the output folder (one entry of ``summary["outputs"]``)
BAG_FOLDER = "rosbag"
#: the topics, in the order they are added (name -> message type)
TOPICS = {
    "/pvfc/joint_states": "sensor_msgs/msg/JointState",
    "/pvfc/joint_states/measured": "sensor_msgs/msg/JointState",
    "/pvfc/omega_d": "sensor_msgs/msg/JointState",
    "/pvfc/xi": "sensor_msgs/msg/JointState",
    "/pvfc/tip": "geometry_msgs/msg/PointStamped",
    "/pvfc/closest_point": "geometry_msgs/msg/PointStamped",
    "/pvfc/field_velocity": "geometry_msgs/msg/Vector3Stamped",
    "/pvfc/task_velocity": "geometry_msgs/msg/Vector3Stamped",
    "/pvfc/distance": "std_msgs/msg/Float64",
}
#: the most messages a bag may hold (samples x topics; ~2 min of writing): above, the run is
#: refused before it starts (raise ``output.log_every``)
MAX_BAG_MESSAGES = 5_000_000
#: the frame of every stamped message
FRAME = "world"
#: samples per block of the closest-point search (bounds its memory)
_BLOCK = 2048
_AXIS = {"x": 0, "y": 1, "z": 2}


def require_rosbags() -> None:
    """Raise :class:`MissingDependencyError` (exit 2) when ``rosbags`` is not installed."""
    try:
        import rosbags.rosbag2  # noqa: F401
    except ImportError:
        raise MissingDependencyError(
            "output.rosbag: writing a ROS 2 bag needs the rosbags package, which is not "
            "installed: pip install 'pvfc[rosbag]' (or set output.rosbag: false)") from None


def check_bag_size(samples: int) -> None:
    """Refuse a bag of more than :data:`MAX_BAG_MESSAGES` messages (before the run).

    Raises:
        ConfigError: the message names ``output.log_every``.
    """
    messages = int(samples) * len(TOPICS)
    if messages > MAX_BAG_MESSAGES:
        raise ConfigError(
            f"output.rosbag: {samples} logged samples x {len(TOPICS)} topics = {messages:.3g} "
            f"messages, more than the {MAX_BAG_MESSAGES:.3g} pvfc writes into a bag; raise "
            "output.log_every or shorten simulation.duration")


def _axes_index(result: Any) -> list[int]:
    """World axis (0, 1, 2) of each linear task coordinate of ``result``."""
    axes = [a for a in getattr(result, "task_axes", ()) if a in _AXIS]
    return [_AXIS[a] for a in axes]


def _place(values: np.ndarray, index: list[int], fill: np.ndarray | None = None) -> np.ndarray:
    """(N, k) task coordinates on their world axes of an (N, 3) array (``fill`` elsewhere)."""
    out = np.zeros((values.shape[0], 3)) if fill is None else np.array(fill, dtype=float)
    for j, axis in enumerate(index):
        out[:, axis] = values[:, j]
    return out


def closest_points(points: np.ndarray, curve: np.ndarray) -> np.ndarray:
    """The nearest point of the polyline ``curve`` (K, k) to each of ``points`` (N, k).

    A curve whose ends are closer than twice its longest segment is closed. NaN rows give NaN.
    """
    P = np.asarray(curve, dtype=float)
    X = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[0] == 0:
        return np.full_like(X, np.nan)
    if P.shape[0] == 1:
        return np.repeat(P, X.shape[0], axis=0)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if np.linalg.norm(P[-1] - P[0]) < 2.0 * float(seg.max()) and P.shape[0] > 2:
        P = np.vstack([P, P[:1]])
    A, B = P[:-1], P[1:]
    D = B - A
    dd = np.einsum("ij,ij->i", D, D)
    dd = np.where(dd > 0, dd, 1.0)
    out = np.empty_like(X)
    for s in range(0, X.shape[0], _BLOCK):
        x = X[s:s + _BLOCK]
        u = np.clip(np.einsum("nij,ij->ni", x[:, None, :] - A[None], D) / dd, 0.0, 1.0)
        c = A[None] + u[..., None] * D[None]
        d2 = np.sum((c - x[:, None, :]) ** 2, axis=2)
        best = np.argmin(np.where(np.isfinite(d2), d2, np.inf), axis=1)
        out[s:s + _BLOCK] = c[np.arange(x.shape[0]), best]
        out[s:s + _BLOCK][~np.all(np.isfinite(x), axis=1)] = np.nan
    return out


def _curve(field: Any, k: int) -> np.ndarray | None:
    if field is None:
        return None
    try:
        curve = np.asarray(field.curve_points(), dtype=float)
    except Exception:  # noqa: BLE001 - a field without a drawable curve: no closest point
        return None
    if curve.ndim != 2 or curve.shape[1] < k or not np.all(np.isfinite(curve)):
        return None
    return curve[:, :k]


def write_bag(result: Any, folder: str | Path, field: Any = None,
              start_time: float | None = None) -> Path:
    """Write ``result`` as a ROS 2 bag (MCAP storage) into the new folder ``folder``.

    Args:
        result: the run (:class:`pvfc.result.Result`).
        folder: the bag's folder; must not exist (the runner gives one in its staging folder).
        field: the run's field, for ``/pvfc/closest_point`` (``None``: that topic is empty).
        start_time: POSIX time [s] of t = 0 (default ``result.start_time``, else 0).

    Returns:
        ``folder`` as a :class:`~pathlib.Path`.

    Raises:
        MissingDependencyError: ``rosbags`` is not installed.
    """
    require_rosbags()
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    JointState, Header, Time = (T["sensor_msgs/msg/JointState"], T["std_msgs/msg/Header"],
                                T["builtin_interfaces/msg/Time"])
    PointStamped, Point = T["geometry_msgs/msg/PointStamped"], T["geometry_msgs/msg/Point"]
    Vector3Stamped, Vector3 = T["geometry_msgs/msg/Vector3Stamped"], T["geometry_msgs/msg/Vector3"]
    Float64 = T["std_msgs/msg/Float64"]
    serialize = ts.serialize_cdr

    start = result.start_time if start_time is None else start_time
    start_ns = int(round((start or 0.0) * 1e9))
    t = np.asarray(result.t, dtype=float)
    stamps = [start_ns + int(round(x * 1e9)) for x in t]
    names = list(result.joint_names) or [f"j{i}" for i in range(result.q.shape[1])]
    empty = np.empty(0, dtype=np.float64)
    index = _axes_index(result)
    if getattr(result, "p_world", None) is not None:
        tip = np.asarray(result.p_world, dtype=float)
    else:
        tip = _place(np.asarray(result.y, dtype=float)[:, : len(index)], index)
    k = len(index) if index else min(3, result.y.shape[1])
    y_pos = np.asarray(result.y, dtype=float)[:, :k]
    curve = _curve(field, k)
    if curve is not None:
        near = closest_points(y_pos, curve)
        closest = _place(near, index, fill=tip) if index else np.pad(near, ((0, 0), (0, 3 - k)))
    else:
        closest = np.full((t.size, 3), np.nan)
    lin = [j for j, a in enumerate(getattr(result, "task_axes", ())) if a in _AXIS]
    v = _place(np.asarray(result.v, dtype=float)[:, lin], index)
    ydot = _place(np.asarray(result.ydot, dtype=float)[:, lin], index)

    def header(i: int):
        ns = stamps[i]
        return Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                      frame_id=FRAME)

    def col(a: np.ndarray, i: int) -> np.ndarray:
        return np.ascontiguousarray(a[i], dtype=np.float64)

    q, qd, qm, tau = result.q, result.qd, result.q_meas, result.tau
    wd, xi = result.omega_d, result.xi
    dist = np.asarray(result.distance, dtype=float).reshape(-1)
    folder = Path(folder)
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {topic: writer.add_connection(topic, kind, typestore=ts)
                 for topic, kind in TOPICS.items()}
        for i in range(t.size):
            h = header(i)
            msgs = (
                ("/pvfc/joint_states", JointState(header=h, name=names, position=col(q, i),
                                                  velocity=col(qd, i), effort=col(tau, i))),
                ("/pvfc/joint_states/measured", JointState(
                    header=h, name=names, position=col(qm, i), velocity=empty,
                    effort=col(tau, i))),
                ("/pvfc/omega_d", JointState(header=h, name=names, position=empty,
                                             velocity=col(wd, i), effort=empty)),
                ("/pvfc/xi", JointState(header=h, name=names, position=empty,
                                        velocity=col(xi, i), effort=empty)),
                ("/pvfc/tip", PointStamped(header=h, point=Point(
                    x=float(tip[i, 0]), y=float(tip[i, 1]), z=float(tip[i, 2])))),
                ("/pvfc/closest_point", PointStamped(header=h, point=Point(
                    x=float(closest[i, 0]), y=float(closest[i, 1]), z=float(closest[i, 2])))),
                ("/pvfc/field_velocity", Vector3Stamped(header=h, vector=Vector3(
                    x=float(v[i, 0]), y=float(v[i, 1]), z=float(v[i, 2])))),
                ("/pvfc/task_velocity", Vector3Stamped(header=h, vector=Vector3(
                    x=float(ydot[i, 0]), y=float(ydot[i, 1]), z=float(ydot[i, 2])))),
                ("/pvfc/distance", Float64(data=float(dist[i]))),
            )
            for topic, msg in msgs:
                writer.write(conns[topic], stamps[i], serialize(msg, msg.__msgtype__))
    (folder / FOLDER_MARKER).touch()  # pvfc's own folder, even without a summary listing it
    return folder


def start_time_iso(start_time: float | None) -> str | None:
    """POSIX seconds as ISO 8601 UTC with microseconds (``None`` stays ``None``)."""
    if start_time is None or not math.isfinite(start_time):
        return None
    import datetime as _dt

    return _dt.datetime.fromtimestamp(start_time, tz=_dt.UTC).isoformat(timespec="microseconds")

"""What the animation draws: the scene as meshcat viewer commands, and the page's settings.

The robot's visuals (:mod:`pvfc.viz.robot_visuals`) move by keyframe animation (three.js
``AnimationClip`` with one position and one quaternion track per visual): the frames are the
result's joint positions resampled at ``fps`` (linear interpolation in time), placed by
Pinocchio's forward kinematics. The desired curve and the travelled end-effector path are drawn
as tubes in the world frame (the path in chunks that appear as the end-effector reaches them);
for a 2-D task the curve's task coordinates are embedded into 3-D through the task axes, the
remaining coordinate taken from the end-effector's initial position ``p_world[0]``. The camera
frames the visuals' bounding boxes (the stick figure's too), the path and the curve, fitted in
closed form into a frame clear of the page's legend (:func:`_camera`).

The result is a :class:`_Scene` (the ordered ``set_object``, ``set_transform``,
``set_property`` and ``set_animation`` commands, msgpack-encoded by :meth:`_Scene.encode`) and
the page's settings (camera, title, legend); :mod:`pvfc.viz.animation_html` writes the page.
Nothing here writes HTML or JavaScript.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pvfc.exceptions import PvfcError, VizError
from pvfc.viz._data import (
    POSITION_AXES,
    as_2d,
    curve_points,
    finite_rows,
    logger,
    position_axes,
)
from pvfc.viz._objects import (
    _EXT_FLOAT32,
    BACKGROUND_BOTTOM,
    BACKGROUND_TOP,
    CURVE_COLOR,
    CURVE_PATH,
    EE_COLOR,
    EE_PATH,
    GHOST_OPACITY,
    ORDER_CURVE,
    ORDER_EE,
    ORDER_GHOST,
    ORDER_PATH,
    PATH_COLOR,
    PATH_FULL,
    PATH_GHOST,
    TRAVEL_PATH,
    _color_int,
    _column_major,
    _ext,
    _mesh_object,
    _overlay,
    _segments,
    _tube_object,
    _uid,
)
from pvfc.viz.robot_visuals import _robot_visuals

_FOV_DEG = 75.0  # the viewer's default camera
#: the narrowest window aspect (width / height) the camera's framing assumes
_ASPECT = 4.0 / 3.0
#: the frame the scene is fitted into, in normalized device coordinates: |x| <= _FRAME_X,
#: _FRAME_Y[0] <= y <= _FRAME_Y[1] (the top fifth of the page holds the legend and the
#: viewer's control bar)
_FRAME_X = 0.88
_FRAME_Y = (-0.88, 0.6)
_CURVE_POINTS = 600
_MAX_PATH_POINTS = 1500


# ------------------------------------------------------------------------------------------
# scene commands (the messages meshcat's viewer understands)
# ------------------------------------------------------------------------------------------
class _Scene:
    """An ordered list of meshcat viewer commands, encoded with msgpack."""

    def __init__(self) -> None:
        self.commands: list[dict[str, Any]] = []

    def set_object(self, path: str, obj: dict[str, Any]) -> None:
        self.commands.append({"type": "set_object", "path": path, "object": obj})

    def set_transform(self, path: str, matrix: np.ndarray) -> None:
        self.commands.append(
            {"type": "set_transform", "path": path, "matrix": _column_major(matrix)}
        )

    def set_property(self, path: str, key: str, value: Any) -> None:
        self.commands.append(
            {"type": "set_property", "path": path, "property": key, "value": value}
        )

    def set_animation(self, clips: list[dict[str, Any]], *, play: bool, repetitions: float) -> None:
        self.commands.append({
            "type": "set_animation", "path": "", "animations": clips,
            "options": {"play": play, "repetitions": repetitions},
        })

    def encode(self) -> list[bytes]:
        import umsgpack  # meshcat's own msgpack dependency

        return [umsgpack.packb(cmd) for cmd in self.commands]


# ------------------------------------------------------------------------------------------
# building the scene
# ------------------------------------------------------------------------------------------
def _resample(t: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Linear interpolation of each column of ``values`` (rows at ``t``) at ``times``."""
    return np.column_stack([np.interp(times, t, values[:, i]) for i in range(values.shape[1])])


def _frame_times(t: np.ndarray, fps: float, max_frames: int) -> tuple[np.ndarray, float]:
    duration = float(t[-1] - t[0]) if t.size > 1 else 0.0
    if duration <= 0:
        return np.array([t[0]]), fps
    n_frames = int(math.floor(duration * fps + 1e-9)) + 1
    if n_frames > max_frames:
        fps = (max_frames - 1) / duration
        n_frames = max_frames
    times = t[0] + np.arange(n_frames) / fps
    if times[-1] < t[-1] - 1e-9:  # show the final state too
        times = np.append(times, t[-1])
    return times, fps


def _quaternion_xyzw(rotation: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return np.asarray(pin.Quaternion(np.asarray(rotation, dtype=float)).coeffs(), dtype=float)


def _ee_positions(robot: Any, model: Any, configs: list[np.ndarray]) -> np.ndarray | None:
    """End-effector positions [m, world frame] from forward kinematics, if the frame exists."""
    import pinocchio as pin

    frame = getattr(robot, "ee_frame", None)
    if not frame or not model.existFrame(str(frame)):
        return None
    fid = model.getFrameId(str(frame))
    data = model.createData()
    out = np.empty((len(configs), 3))
    for k, cfg in enumerate(configs):
        pin.framesForwardKinematics(model, data, cfg)
        out[k] = data.oMf[fid].translation
    return out


def _embed_curve(curve: np.ndarray, axes: tuple[str, ...], base: np.ndarray) -> np.ndarray:
    """Task-coordinate curve points into world points (missing coordinates from ``base``)."""
    world = np.tile(np.asarray(base, dtype=float), (curve.shape[0], 1))
    for k, axis in enumerate(axes[: curve.shape[1]]):
        world[:, POSITION_AXES.index(axis)] = curve[:, k]
    return world


def _camera(points: np.ndarray, axes: tuple[str, ...]) -> dict[str, list[float]]:
    """Camera position and target (three.js coordinates) that frame the scene's points.

    The view direction is fixed per task (from the front, a little from above; a planar task
    is seen across its plane). Along it, the target and the distance are solved in closed form
    so that every point projects inside the frame: |x_ndc| <= :data:`_FRAME_X` at the
    narrowest window aspect the framing assumes (:data:`_ASPECT`), and y_ndc within
    :data:`_FRAME_Y`, which keeps the top band of the page (the legend and the viewer's control
    bar) free. For the perspective camera (vertical field of view :data:`_FOV_DEG`) a point at
    lateral offsets (a, b) and depth D - c from an eye at distance D projects to
    x_ndc = a / ((D - c) tan(fov/2) aspect), y_ndc = b / ((D - c) tan(fov/2)); shifting the
    target in the image plane changes a and b only, so the smallest D for which a shift
    exists is a maximum over pairs of points, and the shift is the middle of its range.

    Args:
        points: (N, 3) points the view must contain [m, world frame, z up].
        axes: the task's position axes (picks the view direction).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.05)
    missing = [a for a in POSITION_AXES if a not in axes]
    if len(axes) == 2 and len(missing) == 1:
        view = {"y": (0.2, -1.0, 0.3), "x": (1.0, 0.2, 0.3), "z": (0.15, -0.7, 1.0)}[missing[0]]
    else:
        view = (1.0, -0.9, 0.6)
    d = np.asarray(view, dtype=float) / np.linalg.norm(view)  # from the target to the eye
    side = np.cross(-d, [0.0, 0.0, 1.0])  # the camera's up is the world's z (three.js y)
    side /= np.linalg.norm(side)
    up = np.cross(side, -d)
    rel = pts - center
    a, b, c = rel @ side, rel @ up, rel @ d  # c: towards the eye
    t = math.tan(math.radians(_FOV_DEG) / 2)
    kx = _FRAME_X * t * _ASPECT
    kt, kb = _FRAME_Y[1] * t, -_FRAME_Y[0] * t
    # a_i - kx (D - c_i) <= s <= a_j + kx (D - c_j) for all i, j (horizontal shift s)
    d_h = float(np.max(a / (2 * kx) + c / 2) + np.max(-a / (2 * kx) + c / 2))
    # b_i - kt (D - c_i) <= u <= b_j + kb (D - c_j) (vertical shift u)
    d_v = float((np.max(b + kt * c) + np.max(-b + kb * c)) / (kt + kb))
    dist = max(d_h, d_v, float(c.max()) + 0.2 * radius, 0.3 * radius / t)
    s = 0.5 * (np.max(a - kx * (dist - c)) + np.min(a + kx * (dist - c)))
    u = 0.5 * (np.max(b - kt * (dist - c)) + np.min(b + kb * (dist - c)))
    target = center + s * side + u * up
    eye = target + dist * d

    def three(p: np.ndarray) -> list[float]:  # meshcat's z-up world -> three.js y-up world
        return [float(p[0]), float(p[2]), float(-p[1])]

    return {"position": three(eye), "target": three(target)}


def _to_configs(robot: Any, model: Any, q_frames: np.ndarray) -> list[np.ndarray]:
    to_config = getattr(robot, "to_config", None)
    configs = []
    for qk in q_frames:
        try:
            cfg = np.asarray(to_config(qk) if to_config is not None else qk, dtype=float)
        except (PvfcError, ValueError, TypeError) as exc:
            raise VizError(f"robot.to_config rejected the Result's joint positions: {exc}") from exc
        if cfg.shape != (model.nq,):
            raise VizError(
                f"robot.to_config gave shape {cfg.shape} for the Result's joint positions "
                f"(n = {q_frames.shape[1]}); the model {getattr(robot, 'name', '')!r} needs "
                f"({model.nq},)"
            )
        configs.append(cfg)
    return configs


def _build_scene(
    result: Any, robot: Any, field: Any, fps: float, max_frames: int, loop: bool,
) -> tuple[_Scene, dict[str, Any]]:
    import pinocchio as pin

    model = getattr(robot, "model", None)
    if model is None or not hasattr(model, "nq"):
        raise VizError("robot.model must be a pinocchio.Model (the robot's kinematic tree)")
    t = np.asarray(result.t, dtype=float)
    q = as_2d(result, "q")
    ok = finite_rows(q) & np.isfinite(t)
    if not ok.any():
        raise VizError("the Result has no sample with finite joint positions to animate")
    # Animate the finite samples: a diverged run ends at its last finite one.
    keep = ok
    t_ok, q_ok = t[keep], q[keep]
    times, fps_used = _frame_times(t_ok, fps, max_frames)
    q_frames = _resample(t_ok, q_ok, times)
    configs = _to_configs(robot, model, q_frames)

    visuals, update = _robot_visuals(robot, model)
    data = model.createData()
    poses = np.empty((len(visuals), len(times), 4, 4))
    for k, cfg in enumerate(configs):
        pin.forwardKinematics(model, data, cfg)
        update(data)
        for i, vis in enumerate(visuals):
            poses[i, k] = vis.pose(data)

    # End-effector path in the world frame.
    p_world = getattr(result, "p_world", None)
    if p_world is not None:
        p_all = np.asarray(p_world, dtype=float)
    else:
        cfg_all = _to_configs(robot, model, q_ok)
        p_fk = _ee_positions(robot, model, cfg_all)
        p_all = np.full((t.size, 3), np.nan)
        if p_fk is not None:
            p_all[np.nonzero(keep)[0]] = p_fk
        else:
            logger.warning("Result has no p_world and robot.ee_frame is unknown; no path drawn")
    p_ok = finite_rows(p_all)
    base = p_all[np.argmax(p_ok)] if p_ok.any() else np.zeros(3)

    # Points that the camera must see: the visuals' bounding boxes over (a sample of) the
    # frames, the path and the curve.
    pts = [poses[:, :, :3, 3].reshape(-1, 3)] if visuals else []
    sample = np.unique(np.linspace(0, len(times) - 1, min(len(times), 40)).astype(int))
    for i, vis in enumerate(visuals):
        if vis.box is not None:
            rot, trans = poses[i, sample, :3, :3], poses[i, sample, :3, 3]
            pts.append((np.einsum("fij,cj->fci", rot, vis.box) + trans[:, None, :]).reshape(-1, 3))
    if p_ok.any():
        pts.append(p_all[p_ok])
    axes = position_axes(result, robot)
    curve_world = None
    if field is not None:
        curve = curve_points(field, _CURVE_POINTS)
        if curve is not None and curve.shape[1] == len(axes) and len(axes) <= 3:
            curve_world = _embed_curve(curve, axes, base)
            pts.append(curve_world)
        elif curve is not None:
            logger.warning(
                "field.curve_points() gives %d coordinates for task axes %s; curve not drawn",
                curve.shape[1], axes,
            )
    allpts = np.vstack(pts) if pts else np.zeros((1, 3))
    allpts = allpts[finite_rows(allpts)]
    if allpts.size == 0:
        allpts = np.zeros((1, 3))
    size = max(float(np.max(allpts.max(axis=0) - allpts.min(axis=0))), 0.1)

    curve_label = "desired curve"
    scene = _Scene()
    scene.set_property("/Background", "top_color", list(BACKGROUND_TOP))
    scene.set_property("/Background", "bottom_color", list(BACKGROUND_BOTTOM))
    scene.set_property("/Axes", "visible", False)
    floor = np.eye(4)
    grid_scale = 0.2 if size < 2.0 else 1.0  # 0.1 m cells for a small scene (else 0.5 m)
    floor[:3, :3] *= grid_scale
    floor[2, 3] = min(0.0, float(allpts[:, 2].min())) - 0.01 * size
    scene.set_transform("/Grid", floor)

    for i, vis in enumerate(visuals):
        scene.set_object(vis.path, vis.obj)
        scene.set_transform(vis.path, poses[i, 0])
    if curve_world is not None and float(np.ptp(curve_world, axis=0).max()) > 0:
        # Thinner than the path's tube: where the path has converged it covers the curve, and
        # the curve shows where the path is off it.
        obj = _tube_object([_closed_world(curve_world)], 0.0035 * size, CURVE_COLOR,
                           render_order=ORDER_CURVE)
        if obj is not None:
            scene.set_object(CURVE_PATH, obj)
    elif curve_world is not None:  # an attractor: its target point
        curve_label = "target"
        target = {"uuid": _uid(), "type": "SphereGeometry", "radius": 0.015 * size,
                  "widthSegments": 24, "heightSegments": 16}
        at = np.eye(4)
        at[:3, 3] = curve_world[0]
        scene.set_object(CURVE_PATH, _mesh_object(target, _overlay(CURVE_COLOR), at,
                                                  render_order=ORDER_CURVE))
    # The travelled path grows with the animation: it is cut into chunks by time, each shown
    # from the moment the end-effector reaches it (a boolean ".visible" track).
    t_path, path_pts = t, p_all
    if path_pts.shape[0] > _MAX_PATH_POINTS:  # subsample long paths, keep the NaN gaps
        idx = np.unique(np.linspace(0, path_pts.shape[0] - 1, _MAX_PATH_POINTS).astype(int))
        t_path, path_pts = t_path[idx], path_pts[idx]
    chunks = _path_chunks(t_path, path_pts, times, 0.005 * size)
    for k, (_, obj) in enumerate(chunks):
        scene.set_object(f"{TRAVEL_PATH}/{k:03d}", obj)
    # The whole path twice more: faint from the start (a first look shows where the run goes),
    # and in full colour once the animation has played (the page shows it at the first loop or
    # the end, and in the poster frame, #poster).
    whole = _segments(path_pts[t_path <= times[-1] + 1e-12])  # split at NaN gaps
    has_full = False
    if chunks:
        ghost = _tube_object(whole, 0.005 * size, PATH_COLOR, GHOST_OPACITY,
                             render_order=ORDER_GHOST)
        full = _tube_object(whole, 0.005 * size, PATH_COLOR, render_order=ORDER_PATH)
        if ghost is not None and full is not None:
            scene.set_object(PATH_GHOST, ghost)
            scene.set_object(PATH_FULL, full)
            scene.set_property(PATH_FULL, "visible", len(times) <= 1)
            has_full = True

    clips = []
    frames = (times - times[0]) * fps_used
    for i, vis in enumerate(visuals):
        pos = poses[i, :, :3, 3]
        quat = np.array([_quaternion_xyzw(poses[i, k, :3, :3]) for k in range(len(times))])
        for k in range(1, len(quat)):  # keep the quaternions on one hemisphere
            if np.dot(quat[k], quat[k - 1]) < 0:
                quat[k] = -quat[k]
        clips.append(_clip(vis.path, frames, fps_used, pos, quat))
    if p_ok.any():
        ee_frames = _resample(t[p_ok], p_all[p_ok], times)
        marker = {"uuid": _uid(), "type": "SphereGeometry", "radius": 0.012 * size,
                  "widthSegments": 24, "heightSegments": 16}
        scene.set_object(EE_PATH, _mesh_object(marker, _overlay(EE_COLOR),
                                               render_order=ORDER_EE))
        start = np.eye(4)
        start[:3, 3] = ee_frames[0]
        scene.set_transform(EE_PATH, start)
        clips.append(_clip(EE_PATH, frames, fps_used, ee_frames, None))
    for k, (appear, _) in enumerate(chunks):
        if appear > times[0]:
            chunk_path = f"{TRAVEL_PATH}/{k:03d}"
            scene.set_property(chunk_path, "visible", False)  # the state at t = 0
            clips.append(_visibility_clip(chunk_path, (appear - times[0]) * fps_used, fps_used))
    if len(times) > 1 and clips:
        scene.set_animation(clips, play=True, repetitions=math.inf if loop else 1)

    duration = float(times[-1] - times[0])
    config = {
        "camera": _camera(allpts, axes),
        "title": _page_title(result, robot),
        "robot": str(getattr(robot, "name", "") or getattr(result, "robot", "")),
        "field": str(getattr(result, "field_type", "") or getattr(field, "type_name", "") or ""),
        "duration": duration,
        "frames": int(len(times)),
        "fps": float(fps_used),
        "diverged": bool(getattr(result, "diverged", False)),
        "has_curve": curve_world is not None,
        "curve_label": curve_label,
        "has_path": bool(chunks),
        # meshcat path of the whole path in full colour, that the page shows once played
        "path_full": PATH_FULL.lstrip("/") if has_full else None,
        "colors": {"curve": _hex(CURVE_COLOR), "path": _hex(PATH_COLOR), "ee": _hex(EE_COLOR)},
    }
    return scene, config


def _closed_world(points: np.ndarray) -> np.ndarray:
    if points.shape[0] < 3:
        return points
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    gap = np.linalg.norm(points[-1] - points[0])
    return np.vstack([points, points[:1]]) if 0 < gap <= 3 * np.median(steps) else points


def _clip(
    path: str, frames: np.ndarray, fps: float, positions: np.ndarray,
    quaternions: np.ndarray | None,
) -> dict[str, Any]:
    """One meshcat animation clip: keyframe tracks (times in frames, values flattened)."""
    times = _ext(_EXT_FLOAT32, frames.astype(np.float32))
    tracks = [{"name": ".position", "type": "vector3", "times": times,
               "values": _ext(_EXT_FLOAT32, positions.astype(np.float32).reshape(-1))}]
    if quaternions is not None:
        tracks.append({"name": ".quaternion", "type": "quaternion", "times": times,
                       "values": _ext(_EXT_FLOAT32, quaternions.astype(np.float32).reshape(-1))})
    return {"path": path, "clip": {"fps": float(fps), "name": "default", "tracks": tracks}}


def _path_chunks(
    t: np.ndarray, points: np.ndarray, times: np.ndarray, radius: float, max_chunks: int = 120,
) -> list[tuple[float, dict[str, Any]]]:
    """Cut the path into tubes by time: (time it appears [s], three.js object) per chunk.

    The chunk boundaries are the animation frames (at most ``max_chunks`` of them); each chunk
    starts at the last point of the one before, so the tubes join. Only the samples up to the
    last animation frame are drawn.
    """
    ok = np.isfinite(t)
    t, points = t[ok], points[ok]
    n_chunks = int(min(max_chunks, max(1, len(times) - 1)))
    edges = np.linspace(times[0], times[-1], n_chunks + 1)
    bounds = np.searchsorted(t, edges, side="right")
    chunks = []
    for k in range(n_chunks):
        lo = max(int(bounds[k]) - 1, 0)
        hi = int(bounds[k + 1])
        obj = (_tube_object(_segments(points[lo:hi]), radius, PATH_COLOR,
                            render_order=ORDER_PATH) if hi - lo >= 2 else None)
        if obj is not None:
            chunks.append((float(t[lo]) if k else float(times[0]), obj))
    return chunks


def _visibility_clip(path: str, frame: float, fps: float) -> dict[str, Any]:
    """A clip that hides ``path`` until ``frame`` and shows it from then on."""
    times = _ext(_EXT_FLOAT32, np.array([0.0, frame], dtype=np.float32))
    track = {"name": ".visible", "type": "bool", "times": times, "values": [False, True]}
    return {"path": path, "clip": {"fps": float(fps), "name": "default", "tracks": [track]}}


def _hex(rgb: Any) -> str:
    return f"#{_color_int(rgb):06x}"


def _page_title(result: Any, robot: Any) -> str:
    name = getattr(robot, "name", "") or getattr(result, "robot", "") or "robot"
    field = getattr(result, "field_type", "") or ""
    return f"pvfc: {name}" + (f", field {field}" if field else "")


"""A self-contained, offline 3-D animation of a run: one meshcat HTML file.

How the file is built (no server, no subprocess, no network). ``meshcat.Visualizer`` normally
sends msgpack-encoded commands (``set_object``, ``set_transform``, ``set_property``,
``set_animation``) over ZeroMQ to a server that forwards them to the browser, and its
``static_html()`` asks that server for a page holding the viewer bundle
(``meshcat/viewer/dist/main.min.js``) and the recorded commands replayed through
``viewer.handle_command_bytearray``. This module writes the same commands itself, in the format
the bundled viewer decodes (three.js JSON 4.5 objects; typed arrays as msgpack ext types
0x12/0x16/0x17), and builds the page directly:

- the viewer bundle is inlined from the installed meshcat package (found without importing
  meshcat, so neither ZeroMQ nor IPython is loaded);
- the commands are length-prefixed msgpack messages, gzip-compressed and base64-encoded into
  the page (``compress=True``, decoded with the browser's ``DecompressionStream``), or one
  base64 string per command (``compress=False``, for old browsers);
- meshes are inlined as file contents (Collada with its textures as ``data:`` URIs, OBJ, STL),
  primitives become three.js geometries, and anything unreadable falls back to the mesh that
  Pinocchio loaded (its triangles) or to a small box, with a logged warning;
- only files inside the URDF's folder or its package folders (after resolving symlinks), of the
  type they claim (STL/OBJ/Collada meshes, PNG/JPEG/GIF/BMP/WebP textures by their first bytes)
  and at most :data:`MAX_RESOURCE_BYTES` each are embedded: a URDF or Collada file from
  elsewhere cannot copy another local file into the page (a refused mesh is drawn as a box, a
  refused texture as grey);
- a Content-Security-Policy in the page forbids every fetch except ``data:``/``blob:``, so it
  plays offline from the file alone and references nothing outside itself.

The robot's visuals move by keyframe animation (three.js ``AnimationClip`` with one position
and one quaternion track per visual): the frames are the result's joint positions resampled at
``fps`` (linear interpolation in time), placed by Pinocchio's forward kinematics. The desired
curve and the travelled end-effector path are drawn as tubes in the world frame; for a 2-D task
the curve's task coordinates are embedded into 3-D through the task axes, the remaining
coordinate taken from the end-effector's initial position ``p_world[0]``.

Page options, given in the URL fragment (``animation.html#t=1.5&hide=pvfc/robot``): ``t`` pauses
the animation at that time [s]; ``hide`` hides comma-separated scene paths (``pvfc/robot``,
``pvfc/desired_curve``, ``pvfc/path``, ``pvfc/ee``). When the scene is loaded the ``<body>``
element has ``data-pvfc-status="ready"`` (or ``"error: ..."``).

Where each part lives: this module is the public entry (:func:`write_animation`,
:func:`build_animation_html`); :mod:`pvfc.viz.scene` builds the scene (what is drawn, how it
moves, the camera), with the robot's visuals from :mod:`pvfc.viz.robot_visuals` and the three.js
objects from :mod:`pvfc.viz._objects`; :mod:`pvfc.viz.animation_html` writes the page.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pvfc.exceptions import VizError
from pvfc.viz._data import check_result, logger
from pvfc.viz._objects import (  # noqa: F401  (the scene's paths and colours, public here)
    BACKGROUND_BOTTOM,
    BACKGROUND_TOP,
    CURVE_COLOR,
    CURVE_PATH,
    EE_COLOR,
    EE_PATH,
    PATH_COLOR,
    ROBOT_PATH,
    ROOT,
    STICK_COLOR,
    TRAVEL_PATH,
)
from pvfc.viz.animation_html import _render_page, _write_atomic, viewer_bundle_path
from pvfc.viz.robot_visuals import (  # noqa: F401  (imported from here by the tests)
    _GREY_PNG,
    MAX_RESOURCE_BYTES,
    _collada_resources,
    _resource_roots,
    _visual_object,
)
from pvfc.viz.scene import _build_scene

if TYPE_CHECKING:  # pragma: no cover - typing only
    from pvfc.result import Result

__all__ = ["build_animation_html", "viewer_bundle_path", "write_animation"]


def write_animation(
    result: Result, robot: Any, field: Any = None,
    path: str | os.PathLike[str] = "animation.html", *, fps: float = 30.0,
    max_frames: int = 1800, compress: bool = True, loop: bool = True,
) -> Path:
    """Write the run as a self-contained meshcat HTML animation (offline playable).

    The robot moves through the run; the desired curve, the end-effector path and the
    end-effector marker are drawn over the robot's meshes, unlit, in the legend's colours. The
    path grows with the playback over a faint copy of the whole path, and stays whole once the
    animation has played. The page's URL fragment sets its first view (parameters joined by
    ``&``):

    - ``#poster``: the poster frame, the animation paused at its end with the whole path;
    - ``#t=SECONDS``: paused at that time of the run [s];
    - ``#hide=PATH,...``: hide scene objects, e.g. ``pvfc/robot``, ``pvfc/path``,
      ``pvfc/desired_curve``, ``pvfc/ee``, ``Grid``.

    Args:
        result: the run: joint positions ``q`` (N, n) [rad], time ``t`` [s], and the
            end-effector path ``p_world`` (N, 3) [m, world frame] (computed from ``q`` with the
            robot's ``ee_frame`` when the Result has none).
        robot: the robot the run used: ``model`` (fixed-base ``pinocchio.Model``),
            ``visual_model`` (``pinocchio.GeometryModel`` or ``None``: then a stick figure of
            the kinematic tree is drawn), ``to_config(q)`` (angles to the Pinocchio
            configuration), ``ee_frame``, ``name``.
        field: the velocity field (``curve_points(n)`` gives the desired curve in task
            coordinates), or ``None`` to draw no curve.
        path: the HTML file to write (written atomically: temporary file + ``os.replace``).
        fps: animation frame rate [1/s]; the run is resampled at this rate.
        max_frames: upper bound of the number of keyframes; longer runs get a lower frame
            rate (the playback stays in real time).
        compress: gzip the scene inside the page (much smaller for mesh robots; needs a browser
            with ``DecompressionStream``: Chromium >= 80, Firefox >= 113, Safari >= 16.4).
        loop: play the animation in a loop (else once).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        VizError: bad ``fps``/``max_frames``, inconsistent Result, joint positions that do not
            fit the robot, no finite sample, the meshcat viewer bundle missing, or the file
            cannot be written.
    """
    page = build_animation_html(
        result, robot, field, fps=fps, max_frames=max_frames, compress=compress, loop=loop
    )
    target = Path(path)
    _write_atomic(target, page.encode("utf-8"))
    logger.info("wrote %s (%.2f MB)", target, target.stat().st_size / 1e6)
    return target


def build_animation_html(
    result: Result, robot: Any, field: Any = None, *, fps: float = 30.0,
    max_frames: int = 1800, compress: bool = True, loop: bool = True,
) -> str:
    """Build the HTML page of :func:`write_animation` without writing it.

    Args:
        result: the run (see :func:`write_animation`).
        robot: the robot the run used (see :func:`write_animation`).
        field: the velocity field, or ``None``.
        fps: animation frame rate [1/s].
        max_frames: upper bound of the number of keyframes.
        compress: gzip the scene inside the page.
        loop: play the animation in a loop.

    Returns:
        The complete, self-contained HTML page (text; write it as UTF-8).

    Raises:
        VizError: as :func:`write_animation`.
    """
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise VizError(f"fps={fps!r} must be a positive frame rate [1/s]")
    if not isinstance(max_frames, (int, np.integer)) or max_frames < 2:
        raise VizError(f"max_frames={max_frames!r} must be an integer >= 2")
    check_result(result)
    scene, config = _build_scene(result, robot, field, float(fps), int(max_frames), loop)
    return _render_page(scene.encode(), config, compress)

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
"""

from __future__ import annotations

import base64
import gzip
import html
import importlib.util
import json
import math
import os
import struct
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pvfc._atomic import atomic_open
from pvfc.exceptions import PvfcError, VizError
from pvfc.viz._data import (
    POSITION_AXES,
    as_2d,
    check_result,
    curve_points,
    finite_rows,
    logger,
    position_axes,
)

if TYPE_CHECKING:  # pragma: no cover - typing only
    from pvfc.result import Result

__all__ = ["build_animation_html", "viewer_bundle_path", "write_animation"]

ROOT = "/pvfc"
ROBOT_PATH = ROOT + "/robot"
CURVE_PATH = ROOT + "/desired_curve"
TRAVEL_PATH = ROOT + "/path"
EE_PATH = ROOT + "/ee"

# Colours rare on robots, so the curve and the path stand out from the links.
CURVE_COLOR = (0.85, 0.2, 0.65)  # magenta
PATH_COLOR = (0.05, 0.62, 0.55)  # teal
EE_COLOR = (1.0, 0.8, 0.1)  # gold
STICK_COLOR = (0.55, 0.6, 0.68, 1.0)
BACKGROUND_TOP = (0.98, 0.98, 0.99)
BACKGROUND_BOTTOM = (0.80, 0.83, 0.88)

_EXT_UINT8 = 0x12
_EXT_UINT32 = 0x16
_EXT_FLOAT32 = 0x17
_FOV_DEG = 75.0  # the viewer's default camera
_CURVE_POINTS = 600
_MAX_PATH_POINTS = 1500


# ------------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------------
def write_animation(
    result: Result, robot: Any, field: Any = None,
    path: str | os.PathLike[str] = "animation.html", *, fps: float = 30.0,
    max_frames: int = 1800, compress: bool = True, loop: bool = True,
) -> Path:
    """Write the run as a self-contained meshcat HTML animation (offline playable).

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


def viewer_bundle_path() -> Path:
    """Locate meshcat's JavaScript viewer bundle ``meshcat/viewer/dist/main.min.js``.

    The package is found with ``importlib.util.find_spec`` (it is not imported).

    Raises:
        VizError: meshcat is not installed or its bundle is missing.
    """
    spec = importlib.util.find_spec("meshcat")
    if spec is None or not spec.submodule_search_locations:
        raise VizError("the meshcat package is not installed; it ships the 3-D viewer bundle")
    for location in spec.submodule_search_locations:
        bundle = Path(location) / "viewer" / "dist" / "main.min.js"
        if bundle.is_file():
            return bundle
    raise VizError(
        "meshcat's viewer bundle viewer/dist/main.min.js is missing from "
        f"{list(spec.submodule_search_locations)}; reinstall meshcat"
    )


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


def _column_major(matrix: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(matrix, dtype=float).T.reshape(-1)]


def _uid() -> str:
    return str(uuid.uuid4())


def _ext(code: int, array: np.ndarray) -> Any:
    import umsgpack

    return umsgpack.Ext(code, np.ascontiguousarray(array).tobytes())


def _color_int(rgb: Any) -> int:
    r, g, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in list(rgb)[:3])
    return (r << 16) + (g << 8) + b


def _phong(rgba: Any, **extra: Any) -> dict[str, Any]:
    rgba = list(rgba) + [1.0] * (4 - len(list(rgba)))
    opacity = float(rgba[3])
    material = {
        "uuid": _uid(), "type": "MeshPhongMaterial", "color": _color_int(rgba),
        "reflectivity": 0.5, "side": 2, "transparent": opacity < 1.0, "opacity": opacity,
        "shininess": 40.0,
    }
    material.update(extra)
    return material


def _mesh_object(
    geometry: dict[str, Any], material: dict[str, Any], matrix: np.ndarray | None = None,
) -> dict[str, Any]:
    """A three.js JSON object holding one ``Mesh`` (the ``object`` of ``set_object``)."""
    return {
        "metadata": {"version": 4.5, "type": "Object"},
        "geometries": [geometry],
        "materials": [material],
        "object": {
            "uuid": _uid(), "type": "Mesh", "geometry": geometry["uuid"],
            "material": material["uuid"],
            "matrix": _column_major(np.eye(4) if matrix is None else matrix),
        },
    }


def _buffer_geometry(vertices: np.ndarray, faces: np.ndarray) -> dict[str, Any]:
    """A three.js ``BufferGeometry`` from (V, 3) vertices [m] and (F, 3) triangle indices."""
    return {
        "uuid": _uid(), "type": "BufferGeometry",
        "data": {
            "attributes": {
                "position": {
                    "itemSize": 3, "type": "Float32Array", "normalized": False,
                    "array": _ext(_EXT_FLOAT32, np.asarray(vertices, dtype=np.float32)),
                },
            },
            "index": {
                "itemSize": 1, "type": "Uint32Array", "normalized": False,
                "array": _ext(_EXT_UINT32, np.asarray(faces, dtype=np.uint32)),
            },
        },
    }


def _grid_faces(rows: int, cols: int, offset: int = 0) -> np.ndarray:
    """Triangles of a (rows x cols) vertex grid whose columns wrap around."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols), indexing="ij")
    a = r * cols + c
    b = r * cols + (c + 1) % cols
    d = (r + 1) * cols + c
    e = (r + 1) * cols + (c + 1) % cols
    tris = np.stack([np.stack([a, b, e], -1), np.stack([a, e, d], -1)], axis=2)
    return tris.reshape(-1, 3) + offset  # ordered along the rows


def _capsule(radius: float, half_length: float, sides: int = 24, cap: int = 8) -> Any:
    """Vertices and faces of a capsule along the z axis (coal's convention)."""
    theta = np.linspace(-np.pi / 2, 0.0, cap + 1)
    lower_z = -half_length + radius * np.sin(theta)
    upper_z = half_length - radius * np.sin(theta[::-1])
    z = np.concatenate([lower_z, upper_z])
    rho = radius * np.cos(np.concatenate([theta, theta[::-1]]))
    phi = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    verts = np.stack([
        rho[:, None] * np.cos(phi)[None, :], rho[:, None] * np.sin(phi)[None, :],
        np.repeat(z[:, None], sides, axis=1),
    ], axis=-1).reshape(-1, 3)
    return verts, _grid_faces(rho.size, sides)


def _tube(points: np.ndarray, radius: float, sides: int = 8) -> Any:
    """Vertices and faces of a tube of ``radius`` [m] along a polyline (parallel transport)."""
    pts = np.asarray(points, dtype=float)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
    pts = pts[keep]
    if pts.shape[0] < 2:
        return None
    tangents = np.gradient(pts, axis=0)
    tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-12)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    normal = np.cross(tangents[0], ref)
    normal /= np.linalg.norm(normal)
    normals = np.empty_like(pts)
    for i, tan in enumerate(tangents):
        normal = normal - np.dot(normal, tan) * tan
        norm = np.linalg.norm(normal)
        if norm < 1e-9:  # a tangent that flipped: restart the frame
            normal = np.cross(tan, ref if abs(np.dot(tan, ref)) < 0.9 else np.array([0, 1.0, 0]))
            norm = np.linalg.norm(normal)
        normal = normal / norm
        normals[i] = normal
    binormals = np.cross(tangents, normals)
    phi = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.cos(phi)[None, :, None] * normals[:, None, :] + \
        np.sin(phi)[None, :, None] * binormals[:, None, :]
    verts = (pts[:, None, :] + radius * ring).reshape(-1, 3)
    return verts, _grid_faces(pts.shape[0], sides)


def _segments(points: np.ndarray) -> list[np.ndarray]:
    """Split a polyline at its non-finite rows."""
    ok = finite_rows(points)
    out, start = [], None
    for i, good in enumerate(np.append(ok, False)):
        if good and start is None:
            start = i
        elif not good and start is not None:
            if i - start >= 2:
                out.append(points[start:i])
            start = None
    return out


def _tube_object(
    polylines: list[np.ndarray], radius: float, rgb: Any, opacity: float = 1.0,
) -> dict[str, Any] | None:
    verts, faces, offset = [], [], 0
    for line in polylines:
        tube = _tube(line, radius)
        if tube is None:
            continue
        v, f = tube
        verts.append(v)
        faces.append(f + offset)
        offset += v.shape[0]
    if not verts:
        return None
    return _mesh_object(
        _buffer_geometry(np.vstack(verts), np.vstack(faces)), _phong(list(rgb) + [opacity])
    )


# ------------------------------------------------------------------------------------------
# robot visuals
# ------------------------------------------------------------------------------------------
def _scale_matrix(scale: Any) -> np.ndarray:
    s = np.ones(3) if scale is None else np.asarray(scale, dtype=float).reshape(-1)[:3]
    return np.diag(np.concatenate([s, [1.0]]))


# three.js cylinders and cones are along +y; coal's are along +z.
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def _primitive_object(geom: Any, rgba: Any, scale: np.ndarray) -> dict[str, Any] | None:
    """A three.js object for a coal primitive, or None if the type is not handled."""
    import coal

    if isinstance(geom, coal.Box):
        g = {"uuid": _uid(), "type": "BoxGeometry", "width": 2 * float(geom.halfSide[0]),
             "height": 2 * float(geom.halfSide[1]), "depth": 2 * float(geom.halfSide[2])}
        return _mesh_object(g, _phong(rgba), scale)
    if isinstance(geom, coal.Sphere):
        g = {"uuid": _uid(), "type": "SphereGeometry", "radius": float(geom.radius),
             "widthSegments": 32, "heightSegments": 20}
        return _mesh_object(g, _phong(rgba), scale)
    if isinstance(geom, coal.Ellipsoid):
        g = {"uuid": _uid(), "type": "SphereGeometry", "radius": 1.0,
             "widthSegments": 32, "heightSegments": 20}
        return _mesh_object(g, _phong(rgba), scale @ _scale_matrix(geom.radii))
    if isinstance(geom, coal.Capsule):
        verts, faces = _capsule(float(geom.radius), float(geom.halfLength))
        return _mesh_object(_buffer_geometry(verts, faces), _phong(rgba), scale)
    if isinstance(geom, (coal.Cylinder, coal.Cone)):
        top = 0.0 if isinstance(geom, coal.Cone) else float(geom.radius)
        g = {"uuid": _uid(), "type": "CylinderGeometry", "radiusTop": top,
             "radiusBottom": float(geom.radius), "height": 2 * float(geom.halfLength),
             "radialSegments": 40}
        return _mesh_object(g, _phong(rgba), scale @ _Y_TO_Z)
    return None


def _triangles_of(geom: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices and triangles of a coal mesh (BVH model or convex hull), if it has any."""
    import coal

    try:
        if isinstance(geom, coal.BVHModelBase) and geom.num_tris > 0:
            verts = np.asarray(geom.vertices(), dtype=float)
            tris = np.array([[geom.tri_indices(k)[i] for i in range(3)]
                             for k in range(geom.num_tris)], dtype=np.uint32)
            return verts, tris
        if isinstance(geom, coal.ConvexBase) and geom.num_polygons > 0:
            verts = np.asarray(geom.points(), dtype=float)
            tris = np.array([[geom.polygons(k)[i] for i in range(3)]
                             for k in range(geom.num_polygons)], dtype=np.uint32)
            return verts, tris
    except (AttributeError, RuntimeError, TypeError, IndexError):
        return None
    return None


def _image_mime(path: Path) -> str:
    return {".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".gif": "image/gif",
            ".bmp": "image/bmp", ".webp": "image/webp"}.get(path.suffix.lower(), "image/png")


#: largest mesh or texture file embedded in the page [bytes]
MAX_RESOURCE_BYTES = 64 << 20
#: the first bytes of each texture type a Collada file may name
_IMAGE_MAGIC = {
    ".png": (b"\x89PNG\r\n\x1a\n",), ".jpg": (b"\xff\xd8\xff",), ".jpeg": (b"\xff\xd8\xff",),
    ".gif": (b"GIF87a", b"GIF89a"), ".bmp": (b"BM",), ".webp": (b"RIFF",),
}


def _resource_roots(robot: Any) -> tuple[Path, ...] | None:
    """The folders a robot's meshes and textures may come from (URDF folder, package dirs).

    ``None`` when the robot does not say where its URDF is (a model built in code): then
    meshes are taken as given and textures only from their mesh's folder.
    """
    urdf = getattr(robot, "urdf_path", None)
    if urdf is None:
        return None
    roots = [Path(urdf).resolve().parent]
    roots += [Path(d).resolve() for d in getattr(robot, "package_dirs", ()) or ()]
    return tuple(roots)


def _confined(path: Path, roots: tuple[Path, ...]) -> Path | None:
    """``path`` with symlinks resolved if it is a regular file under one of ``roots``."""
    try:
        real = path.resolve(strict=True)
    except (OSError, RuntimeError):
        return None
    if not real.is_file() or not any(real.is_relative_to(r) for r in roots):
        return None
    return real


def _claimed_type_ok(path: Path, head: bytes, size: int) -> bool:
    """Whether the file's first bytes fit the type its suffix claims."""
    suffix = path.suffix.lower()
    if suffix in _IMAGE_MAGIC:
        ok = any(head.startswith(m) for m in _IMAGE_MAGIC[suffix])
        return ok and (suffix != ".webp" or head[8:12] == b"WEBP")
    if suffix == ".stl":  # ASCII ("solid ...") or binary (80-byte header, count, 50 per triangle)
        if head.lstrip()[:5].lower() == b"solid":
            return True
        return size >= 84 and size == 84 + 50 * int.from_bytes(head[80:84], "little")
    if suffix == ".dae":
        return b"<COLLADA" in head
    if suffix == ".obj":
        return b"\0" not in head
    return False


def _read_resource(path: Path, roots: tuple[Path, ...], what: str) -> bytes | None:
    """The bytes of a mesh or texture file if it may be embedded, else None (warned)."""
    real = _confined(path, roots)
    if real is None:
        logger.warning("%s %s is not a file inside the URDF's folder or its package folders "
                       "(%s); not embedded", what, path, ", ".join(map(str, roots)))
        return None
    try:
        size = real.stat().st_size
        if size > MAX_RESOURCE_BYTES:
            logger.warning("%s %s is larger than %d bytes; not embedded", what, path,
                           MAX_RESOURCE_BYTES)
            return None
        data = real.read_bytes()
    except OSError as exc:
        logger.warning("%s %s is unreadable (%s)", what, path, exc)
        return None
    if not _claimed_type_ok(real, data[:4096], len(data)):
        logger.warning("%s %s is not the kind of file its name says (%s); not embedded", what,
                       path, real.suffix or "no suffix")
        return None
    return data


# A 1x1 grey PNG used in place of a Collada texture that cannot be read.
_GREY_PNG = (
    "data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAAAAAA6fptVAAAACklEQVR4nGO4AwAA"
    "6gDpT8e2ZAAAAABJRU5ErkJggg=="
)


def _collada_resources(text: str, mesh_path: Path,
                       roots: tuple[Path, ...] | None = None) -> dict[str, str]:
    """Texture files named by a Collada document, as ``data:`` URIs keyed by their name.

    A texture is embedded only from inside ``roots`` (default: the mesh's own folder) and only
    if its bytes are the image type its suffix names; otherwise a grey pixel stands in.
    """
    roots = roots if roots is not None else (mesh_path.resolve().parent,)
    import xml.etree.ElementTree as ET

    resources: dict[str, str] = {}
    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return resources
    for elem in root.iter():
        if not elem.tag.endswith("library_images"):
            continue
        for init in elem.iter():
            if not init.tag.endswith("init_from") or not (init.text or "").strip():
                continue
            name = init.text.strip()
            candidate = Path(name[7:] if name.startswith("file://") else name)
            if not candidate.is_absolute():
                candidate = mesh_path.parent / candidate
            data = _read_resource(candidate, roots, f"texture of mesh {mesh_path}:")
            if data is None:
                logger.warning("texture %s of mesh %s: grey used", name, mesh_path)
                resources[name] = _GREY_PNG
            else:
                resources[name] = (
                    f"data:{_image_mime(candidate)};base64,{base64.b64encode(data).decode()}"
                )
    return resources


def _mesh_file_object(gobj: Any, rgba: Any, scale: np.ndarray,
                      roots: tuple[Path, ...] | None = None) -> dict[str, Any] | None:
    """A three.js object from the geometry's mesh file (.dae, .obj, .stl), or None.

    With ``roots``, the file must be inside one of them (see :func:`_read_resource`).
    """
    mesh_path = Path(str(getattr(gobj, "meshPath", "") or ""))
    suffix = mesh_path.suffix.lower()
    if suffix not in (".dae", ".obj", ".stl") or not mesh_path.is_file():
        return None
    override = bool(getattr(gobj, "overrideMaterial", False))
    raw = _read_resource(mesh_path, roots or (Path("/"),), f"mesh of visual {gobj.name!r}:")
    if raw is None:
        return None
    try:
        if suffix == ".stl":
            data = _ext(_EXT_UINT8, np.frombuffer(raw, dtype=np.uint8))
            geometry = {"uuid": _uid(), "type": "_meshfile_geometry", "format": "stl",
                        "data": data}
            return _mesh_object(geometry, _phong(rgba), scale)
        text = raw.decode("utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        logger.warning("mesh %s of visual %r is unreadable (%s)", mesh_path, gobj.name, exc)
        return None
    if suffix == ".obj" or override:
        # Geometry only, coloured with the URDF colour (an OBJ has no material without MTL;
        # a Collada mesh whose URDF overrides the material takes the URDF colour).
        geometry = {"uuid": _uid(), "type": "_meshfile_geometry", "format": suffix[1:],
                    "data": text}
        return _mesh_object(geometry, _phong(rgba), scale)
    return {
        "metadata": {"version": 4.5, "type": "Object"},
        "geometries": [], "materials": [],
        "object": {
            "uuid": _uid(), "type": "_meshfile_object", "format": "dae", "data": text,
            "resources": _collada_resources(text, mesh_path, roots),
            "matrix": _column_major(scale),
        },
    }


def _visual_object(gobj: Any, roots: tuple[Path, ...] | None = None) -> dict[str, Any]:
    """The three.js object of one Pinocchio visual (mesh file, primitive, or a fallback).

    A mesh file that is missing, unreadable or not .dae/.obj/.stl is replaced (with a logged
    warning) by the primitive or the triangles that Pinocchio loaded for it, else by a 2 cm
    box; a mesh file outside ``roots`` (the URDF's folder and package folders) by the box.
    """
    rgba = np.asarray(getattr(gobj, "meshColor", [0.8, 0.8, 0.8, 1.0]), dtype=float)
    if rgba.size < 4 or not np.all(np.isfinite(rgba)):
        rgba = np.array([0.8, 0.8, 0.8, 1.0])
    scale = _scale_matrix(getattr(gobj, "meshScale", None))
    geom = getattr(gobj, "geometry", None)
    name = getattr(gobj, "name", "?")
    mesh_path = str(getattr(gobj, "meshPath", "") or "")
    # Pinocchio names primitives "BOX", "CYLINDER", ...: a file reference has a suffix.
    names_file = bool(Path(mesh_path).suffix) or "/" in mesh_path
    obj = _mesh_file_object(gobj, rgba, scale, roots) if names_file else None
    fallback = ""
    outside = (names_file and roots is not None and Path(mesh_path).exists()
               and _confined(Path(mesh_path), roots) is None)
    if obj is None and geom is not None and not outside:
        obj = _primitive_object(geom, rgba, scale)
        fallback = "its primitive shape"
        if obj is None:
            tri = _triangles_of(geom)
            if tri is not None:
                obj = _mesh_object(_buffer_geometry(*tri), _phong(rgba), scale)
                fallback = "the triangles Pinocchio loaded"
    if obj is None:
        box = {"uuid": _uid(), "type": "BoxGeometry", "width": 0.02, "height": 0.02,
               "depth": 0.02}
        obj = _mesh_object(box, _phong(rgba))
        fallback = "a 2 cm box"
        if not names_file:
            logger.warning("visual %r (%s) cannot be drawn; %s stands in for it", name,
                           type(geom).__name__, fallback)
    if names_file and fallback:
        logger.warning(
            "mesh file %s of visual %r is missing, unreadable or not .dae/.obj/.stl; "
            "drawing %s instead", mesh_path, name, fallback,
        )
    return obj


def _local_box(gobj: Any) -> np.ndarray | None:
    """The 8 corners of a visual's bounding box in its own frame (mesh scale applied) [m]."""
    import coal

    geom = getattr(gobj, "geometry", None)
    half = None
    try:
        if isinstance(geom, coal.Box):
            half = np.asarray(geom.halfSide, dtype=float)
        elif isinstance(geom, coal.Sphere):
            half = np.full(3, float(geom.radius))
        elif isinstance(geom, coal.Ellipsoid):
            half = np.asarray(geom.radii, dtype=float)
        elif isinstance(geom, coal.Capsule):
            r, h = float(geom.radius), float(geom.halfLength)
            half = np.array([r, r, h + r])
        elif isinstance(geom, (coal.Cylinder, coal.Cone)):
            r, h = float(geom.radius), float(geom.halfLength)
            half = np.array([r, r, h])
        else:
            tri = _triangles_of(geom)
            if tri is None:
                return None
            lo, hi = tri[0].min(axis=0), tri[0].max(axis=0)
    except (AttributeError, RuntimeError, TypeError, ValueError):
        return None
    if half is not None:
        lo, hi = -half, half
    corners = np.array(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij")).reshape(3, -1).T
    scale = np.asarray(getattr(gobj, "meshScale", np.ones(3)), dtype=float).reshape(-1)[:3]
    return corners * scale


def _safe_name(name: str, index: int, used: set[str]) -> str:
    base = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in str(name)) or "visual"
    out = base if base not in used else f"{base}_{index}"
    used.add(out)
    return out


class _Visual:
    """One drawn body: its scene path, three.js object and a function giving its pose."""

    def __init__(
        self, path: str, obj: dict[str, Any], pose: Any, box: np.ndarray | None = None,
    ) -> None:
        self.path = path
        self.obj = obj
        self.pose = pose  # pinocchio data -> 4x4 world transform of the visual
        self.box = box  # (8, 3) bounding-box corners in the visual's frame [m], or None


def _robot_visuals(robot: Any, model: Any) -> tuple[list[_Visual], Any]:
    """The visuals of the robot and a function that refreshes their placements."""
    import pinocchio as pin

    vmodel = getattr(robot, "visual_model", None)
    roots = _resource_roots(robot)
    visuals: list[_Visual] = []
    used: set[str] = set()
    if vmodel is not None and len(vmodel.geometryObjects) > 0:
        vdata = pin.GeometryData(vmodel)
        for gi, gobj in enumerate(vmodel.geometryObjects):
            name = _safe_name(gobj.name, gi, used)
            visuals.append(_Visual(
                f"{ROBOT_PATH}/{name}", _visual_object(gobj, roots),
                lambda data, gi=gi: vdata.oMg[gi].homogeneous, _local_box(gobj),
            ))

        def update(data: Any) -> None:
            pin.updateGeometryPlacements(model, data, vmodel, vdata)

        return visuals, update
    logger.info("robot %r has no visual model; drawing a stick figure of its joints",
                getattr(robot, "name", "?"))
    return _stick_figure(model, used, getattr(robot, "ee_frame", None)), lambda data: None


def _stick_figure(model: Any, used: set[str], ee_frame: str | None) -> list[_Visual]:
    """Spheres at the joints and cylinders to each child joint and to the end-effector."""
    segments = []  # (parent joint, offset in the parent joint frame)
    for j in range(1, model.njoints):
        segments.append((int(model.parents[j]), np.asarray(model.jointPlacements[j].translation)))
    if ee_frame and model.existFrame(str(ee_frame)):
        frame = model.frames[model.getFrameId(str(ee_frame))]
        segments.append((int(frame.parentJoint), np.asarray(frame.placement.translation)))
    total = sum(float(np.linalg.norm(off)) for _, off in segments) or 0.5
    radius = float(np.clip(0.03 * total, 0.005, 0.05))
    visuals: list[_Visual] = []
    for j in range(1, model.njoints):
        sphere = {"uuid": _uid(), "type": "SphereGeometry", "radius": 1.4 * radius,
                  "widthSegments": 24, "heightSegments": 16}
        visuals.append(_Visual(
            f"{ROBOT_PATH}/{_safe_name('joint_' + model.names[j], j, used)}",
            _mesh_object(sphere, _phong(STICK_COLOR)),
            lambda data, j=j: data.oMi[j].homogeneous,
        ))
    for k, (parent, offset) in enumerate(segments):
        length = float(np.linalg.norm(offset))
        if length < 1e-6:
            continue
        axis = offset / length
        frame = np.eye(4)
        frame[:3, 1] = axis  # three.js cylinder axis is y
        helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 0, 1.0])
        x = np.cross(axis, helper)
        x /= np.linalg.norm(x)
        frame[:3, 0] = x
        frame[:3, 2] = np.cross(x, axis)
        frame[:3, 3] = 0.5 * offset
        cyl = {"uuid": _uid(), "type": "CylinderGeometry", "radiusTop": radius,
               "radiusBottom": radius, "height": length, "radialSegments": 24}
        visuals.append(_Visual(
            f"{ROBOT_PATH}/{_safe_name(f'link_{k}', k, used)}",
            _mesh_object(cyl, _phong(STICK_COLOR), frame),
            lambda data, parent=parent: data.oMi[parent].homogeneous,
        ))
    return visuals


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
    """Camera position and target (three.js coordinates) that frame the scene's points."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.05)
    missing = [a for a in POSITION_AXES if a not in axes]
    if len(axes) == 2 and len(missing) == 1:
        view = {"y": (0.2, -1.0, 0.3), "x": (1.0, 0.2, 0.3), "z": (0.15, -0.7, 1.0)}[missing[0]]
    else:
        view = (1.0, -0.9, 0.6)
    direction = np.asarray(view) / np.linalg.norm(view)
    distance = 1.15 * radius / math.tan(math.radians(_FOV_DEG) / 2)
    eye = center + distance * direction

    def three(p: np.ndarray) -> list[float]:  # meshcat's z-up world -> three.js y-up world
        return [float(p[0]), float(p[2]), float(-p[1])]

    return {"position": three(eye), "target": three(center)}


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
        obj = _tube_object([_closed_world(curve_world)], 0.0035 * size, CURVE_COLOR)
        if obj is not None:
            scene.set_object(CURVE_PATH, obj)
    elif curve_world is not None:  # an attractor: its target point
        curve_label = "target"
        target = {"uuid": _uid(), "type": "SphereGeometry", "radius": 0.015 * size,
                  "widthSegments": 24, "heightSegments": 16}
        at = np.eye(4)
        at[:3, 3] = curve_world[0]
        scene.set_object(CURVE_PATH, _mesh_object(target, _phong(list(CURVE_COLOR) + [1.0]), at))
    # The travelled path grows with the animation: it is cut into chunks by time, each shown
    # from the moment the end-effector reaches it (a boolean ".visible" track).
    t_path, path_pts = t, p_all
    if path_pts.shape[0] > _MAX_PATH_POINTS:  # subsample long paths, keep the NaN gaps
        idx = np.unique(np.linspace(0, path_pts.shape[0] - 1, _MAX_PATH_POINTS).astype(int))
        t_path, path_pts = t_path[idx], path_pts[idx]
    chunks = _path_chunks(t_path, path_pts, times, 0.005 * size)
    for k, (_, obj) in enumerate(chunks):
        scene.set_object(f"{TRAVEL_PATH}/{k:03d}", obj)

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
        scene.set_object(EE_PATH, _mesh_object(marker, _phong(list(EE_COLOR) + [1.0])))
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
        obj = _tube_object(_segments(points[lo:hi]), radius, PATH_COLOR) if hi - lo >= 2 else None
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


# ------------------------------------------------------------------------------------------
# the page
# ------------------------------------------------------------------------------------------
_CSP = (
    "default-src 'none'; script-src 'unsafe-inline' 'unsafe-eval'; style-src 'unsafe-inline'; "
    "img-src data: blob:; connect-src data: blob:; worker-src blob:; media-src data: blob:"
)

_PAGE_JS = r"""
(function () {
  "use strict";
  var config = JSON.parse(document.getElementById("pvfc-config").textContent);
  var status = document.getElementById("pvfc-status");
  function report(text, isError) {
    document.body.setAttribute("data-pvfc-status", text);
    status.textContent = text;
    status.style.color = isError ? "#b00000" : "#444";
  }
  var viewer;
  try {
    viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
    window.viewer = viewer;
  } catch (e) {
    report("error: the 3-D viewer could not start (" + e + ")", true);
    return;
  }
  function bytesOf(b64) {
    var bin = atob(b64), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  function runStream(buffer) {
    var view = new DataView(buffer), off = 0, count = 0;
    while (off + 4 <= buffer.byteLength) {
      var len = view.getUint32(off);
      off += 4;
      viewer.handle_command_bytearray(new Uint8Array(buffer.slice(off, off + len)));
      off += len;
      count++;
    }
    return count;
  }
  function finish(count) {
    var cam = config.camera;
    viewer.camera.position.set(cam.position[0], cam.position[1], cam.position[2]);
    viewer.controls.target.set(cam.target[0], cam.target[1], cam.target[2]);
    viewer.controls.update();
    var params = new URLSearchParams(window.location.hash.replace(/^#/, ""));
    if (params.has("hide")) {
      params.get("hide").split(",").forEach(function (p) {
        var parts = p.split("/").filter(function (x) { return x.length > 0; });
        if (parts.length) viewer.set_property(parts, "visible", false);
      });
    }
    if (params.has("t") && viewer.animator) {
      var t = parseFloat(params.get("t"));
      if (isFinite(t)) { viewer.animator.pause(); viewer.animator.seek(t); }
    }
    viewer.set_dirty();
    report("ready", false);
    status.textContent = "";
  }
  try {
    var scene = document.getElementById("pvfc-scene");
    var encoding = scene.getAttribute("data-encoding");
    if (encoding === "base64-list") {
      var list = JSON.parse(scene.textContent), n = 0;
      list.forEach(function (b64) { viewer.handle_command_bytearray(bytesOf(b64)); n++; });
      finish(n);
    } else if (typeof DecompressionStream === "undefined") {
      report("error: this browser has no DecompressionStream; write the animation with " +
             "compress=False", true);
    } else {
      var packed = bytesOf(scene.textContent.replace(/\s+/g, ""));
      var stream = new Blob([packed]).stream().pipeThrough(new DecompressionStream("gzip"));
      new Response(stream).arrayBuffer().then(function (buf) {
        try { finish(runStream(buf)); } catch (e) { report("error: " + e, true); }
      }, function (e) { report("error: " + e, true); });
    }
  } catch (e) {
    report("error: " + e, true);
  }
})();
"""

_PAGE_CSS = """
body { margin: 0; font-family: sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#pvfc-info { position: absolute; left: 10px; top: 8px; padding: 6px 10px; font-size: 13px;
  color: #222; background: rgba(255, 255, 255, 0.78); border-radius: 4px; line-height: 1.45;
  pointer-events: none; }
#pvfc-info .sw { display: inline-block; width: 18px; height: 4px; margin: 0 6px 3px 0;
  vertical-align: middle; }
#pvfc-info .dot { display: inline-block; width: 9px; height: 9px; border-radius: 50%;
  margin: 0 6px 0 4px; vertical-align: middle; }
#pvfc-status { font-size: 12px; }
"""


def _render_page(commands: list[bytes], config: dict[str, Any], compress: bool) -> str:
    bundle = viewer_bundle_path().read_text(encoding="utf-8")
    bundle = bundle.replace("</script", "<\\/script")  # cannot end the inline script early
    if compress:
        stream = b"".join(struct.pack(">I", len(c)) + c for c in commands)
        payload = base64.b64encode(gzip.compress(stream, compresslevel=6, mtime=0)).decode()
        lines = [payload[i:i + 4096] for i in range(0, len(payload), 4096)]
        scene_block = ('<script id="pvfc-scene" type="application/octet-stream" '
                       'data-encoding="gzip-base64">\n' + "\n".join(lines) + "\n</script>")
    else:
        payload = json.dumps([base64.b64encode(c).decode() for c in commands])
        scene_block = ('<script id="pvfc-scene" type="application/json" '
                       'data-encoding="base64-list">' + payload + "</script>")
    config_json = json.dumps(config).replace("</", "<\\/")
    colors = config["colors"]
    legend = [f"<b>{html.escape(config['title'])}</b>"]
    if config.get("has_curve"):
        legend.append(f'<span class="sw" style="background:{colors["curve"]}"></span>'
                      + html.escape(config.get("curve_label", "desired curve")))
    if config.get("has_path"):
        legend.append(f'<span class="sw" style="background:{colors["path"]}"></span>'
                      "end-effector path"
                      f'<span class="dot" style="background:{colors["ee"]}"></span>end-effector')
    legend.append(f"{config['duration']:.2f} s, {config['frames']} frames at "
                  f"{config['fps']:.3g} fps" + (", diverged" if config.get("diverged") else ""))
    info = "<br>".join(legend)
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(config['title'])}</title>",
        f"<style>{_PAGE_CSS}</style>",
        "</head>",
        '<body data-pvfc-status="loading">',
        '<div id="meshcat-pane"></div>',
        f'<div id="pvfc-info">{info}<br><span id="pvfc-status">loading...</span></div>',
        f'<script id="pvfc-config" type="application/json">{config_json}</script>',
        scene_block,
        "<script>", bundle, "</script>",
        "<script>", _PAGE_JS, "</script>",
        "</body>",
        "</html>",
        "",
    ])


def _write_atomic(target: Path, data: bytes) -> None:
    """Write ``data`` to ``target`` through a temporary file in the same folder."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_open(target, "wb") as fh:
            fh.write(data)
    except OSError as exc:
        raise VizError(f"cannot write the animation {target}: {exc}") from exc

"""The robot's visuals in the animation: URDF meshes and primitives as three.js objects.

Private to :mod:`pvfc.viz`. Each Pinocchio visual becomes one three.js object (a mesh file
inlined: Collada with its textures as ``data:`` URIs, OBJ, STL; a coal primitive as a three.js
geometry; else the triangles Pinocchio loaded or a 2 cm box, with a logged warning), with a
function giving its world placement from Pinocchio data; a robot without visuals is drawn as a
stick figure of its kinematic tree.

Only files inside the URDF's folder or its package folders (after resolving symlinks), of the
type they claim (STL/OBJ/Collada meshes, PNG/JPEG/GIF/BMP/WebP textures by their first bytes)
and at most :data:`MAX_RESOURCE_BYTES` each are embedded: a URDF or Collada file from elsewhere
cannot copy another local file into the page (a refused mesh is drawn as a box, a refused
texture as grey).
"""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import numpy as np

from pvfc.viz._data import logger
from pvfc.viz._objects import (
    _EXT_UINT8,
    ROBOT_PATH,
    STICK_COLOR,
    _buffer_geometry,
    _capsule,
    _column_major,
    _ext,
    _mesh_object,
    _phong,
    _uid,
)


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
    corners = _box_corners(lo, hi)
    scale = np.asarray(getattr(gobj, "meshScale", np.ones(3)), dtype=float).reshape(-1)[:3]
    return corners * scale


def _box_corners(lo: np.ndarray, hi: np.ndarray | None = None) -> np.ndarray:
    """The 8 corners (8, 3) of the box [lo, hi] (of [-lo, lo] without ``hi``) [m]."""
    lo = np.asarray(lo, dtype=float)
    if hi is None:
        lo, hi = -lo, lo
    return np.array(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij")).reshape(3, -1).T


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
            lambda data, j=j: data.oMi[j].homogeneous, _box_corners(np.full(3, 1.4 * radius)),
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
        # its bounding box in the parent joint's frame (the camera frames it)
        box = _box_corners(np.array([radius, 0.5 * length, radius])) @ frame[:3, :3].T \
            + frame[:3, 3]
        visuals.append(_Visual(
            f"{ROBOT_PATH}/{_safe_name(f'link_{k}', k, used)}",
            _mesh_object(cyl, _phong(STICK_COLOR), frame),
            lambda data, parent=parent: data.oMi[parent].homogeneous, box,
        ))
    return visuals


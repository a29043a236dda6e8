"""Building blocks of the animation's scene: its paths, its colours, three.js JSON objects.

Private to :mod:`pvfc.viz`. The objects are what meshcat's ``set_object`` command carries:
three.js JSON 4.5 objects (geometries, Phong materials, meshes, tubes along polylines), with
typed arrays as msgpack ext types (0x12 uint8, 0x16 uint32, 0x17 float32) as the bundled
viewer decodes them. Nothing here knows about a robot, a run or the HTML page.
"""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np

from pvfc.viz._data import finite_rows

ROOT = "/pvfc"
ROBOT_PATH = ROOT + "/robot"
CURVE_PATH = ROOT + "/desired_curve"
TRAVEL_PATH = ROOT + "/path"  # the growing chunks /pvfc/path/NNN, and:
PATH_GHOST = TRAVEL_PATH + "/ghost"  # the whole path, faint, from the start
PATH_FULL = TRAVEL_PATH + "/full"  # the whole path, shown once played (and in the poster frame)
EE_PATH = ROOT + "/ee"

# Drawing order of the overlays, all drawn over the robot's meshes (no depth test): the curve,
# then the path, then the end-effector marker on top.
ORDER_CURVE, ORDER_GHOST, ORDER_PATH, ORDER_EE = 10, 11, 12, 13
GHOST_OPACITY = 0.35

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


def _overlay(rgba: Any) -> dict[str, Any]:
    """An unlit material drawn over everything (no depth test): the curve, the path, the marker.

    Unlit (``MeshBasicMaterial``), an opaque overlay is drawn in exactly its colour, the one
    the legend shows; without the depth test the robot's meshes cannot hide it. Every overlay
    is marked transparent, opaque ones too: three.js draws transparent objects after the
    opaque ones, and only within one list does ``renderOrder`` decide (the faint copy of the
    path must go under the path and the marker, not over them).
    """
    rgba = list(rgba) + [1.0] * (4 - len(list(rgba)))
    opacity = float(rgba[3])
    return {
        "uuid": _uid(), "type": "MeshBasicMaterial", "color": _color_int(rgba), "side": 2,
        "transparent": True, "opacity": opacity, "depthTest": False,
        "depthWrite": False,
    }


def _mesh_object(
    geometry: dict[str, Any], material: dict[str, Any], matrix: np.ndarray | None = None,
    render_order: int | None = None,
) -> dict[str, Any]:
    """A three.js JSON object holding one ``Mesh`` (the ``object`` of ``set_object``)."""
    obj = {
        "metadata": {"version": 4.5, "type": "Object"},
        "geometries": [geometry],
        "materials": [material],
        "object": {
            "uuid": _uid(), "type": "Mesh", "geometry": geometry["uuid"],
            "material": material["uuid"],
            "matrix": _column_major(np.eye(4) if matrix is None else matrix),
        },
    }
    if render_order is not None:
        obj["object"]["renderOrder"] = int(render_order)
    return obj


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
    render_order: int | None = None,
) -> dict[str, Any] | None:
    """Tubes of ``radius`` [m] along the polylines (None when no polyline has two points).

    With ``render_order``, an overlay (:func:`_overlay`: unlit, drawn over the meshes in that
    order); without, Phong-shaded.
    """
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
    rgba = list(rgb)[:3] + [opacity]
    material = _phong(rgba) if render_order is None else _overlay(rgba)
    return _mesh_object(_buffer_geometry(np.vstack(verts), np.vstack(faces)), material,
                        render_order=render_order)


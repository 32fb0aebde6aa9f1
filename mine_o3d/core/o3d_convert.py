"""The one place our value types become Open3D's legacy ones.

Every backend that hands a :class:`~mine_o3d.core.types.Mesh` to Open3D (the
renderer, the viewer, the mesh writer) goes through :func:`legacy_mesh`, so
the float64 → Open3D conversion, the local-origin shift and the int32
triangle cast are written once. Open3D is imported when a function is called,
not when this module is imported.
"""

from __future__ import annotations

import numpy as np

from .geometry import readonly
from .types import Intrinsics, Mesh


def legacy_mesh(mesh: Mesh, origin: np.ndarray | None = None, *, triangles: np.ndarray | None = None,
                vertex_normals: np.ndarray | None = None, color=None, uvs: bool = False):
    """``open3d.geometry.TriangleMesh`` of ``mesh`` (or a part of it).

    origin : (3,) float64, subtracted from the vertices (the scene's local
        origin, so Open3D's float32 stays precise far from 0); None: world.
    triangles : (k,) int indices of the triangles to keep; the part gets only
        the vertices those use, renumbered in ascending order.
    vertex_normals : (n, 3) float normals of the whole mesh's vertices, carried
        over to the kept ones (normals computed on the whole mesh leave no
        shading seams between parts).
    color : (3,) float RGB in 0-1 given to every vertex, or None.
    uvs : also give the triangles their corners' texture coordinates: the
        mesh's, or (a mesh without them) :func:`projected_uvs`. Open3D's
        renderer reads UVs for every mesh it draws, and for a mesh without
        them it reads memory nobody wrote: the texture is sampled at values
        that change from process to process.
    """
    import open3d as o3d

    v = mesh.vertices if origin is None else mesh.vertices - origin
    t = mesh.triangles
    used = None
    if triangles is None:
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t.astype(np.int32)))
    else:
        t = t[triangles]
        used, inverse = np.unique(t, return_inverse=True)
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v[used]),
                                      o3d.utility.Vector3iVector(inverse.reshape(-1, 3).astype(np.int32)))
    if vertex_normals is not None:
        m.vertex_normals = o3d.utility.Vector3dVector(vertex_normals if used is None else vertex_normals[used])
    if color is not None:
        rgb = np.asarray(color, dtype=np.float64)
        m.vertex_colors = o3d.utility.Vector3dVector(np.tile(rgb, (len(m.vertices), 1)))
    if uvs:
        corner_uvs = mesh.uvs[t].reshape(-1, 2) if mesh.uvs is not None else projected_uvs(mesh, t)
        m.triangle_uvs = o3d.utility.Vector2dVector(corner_uvs)
    return m


_PLANE = readonly([[1, 2], [2, 0], [0, 1]])  # the two axes a triangle is projected onto, by its normal's largest axis


def projected_uvs(mesh: Mesh, triangles: np.ndarray) -> np.ndarray:
    """(3k, 2) per-corner UVs of ``triangles`` ((k, 3) indices into ``mesh.vertices``), in metres: each
    triangle projected onto the axis plane its normal is nearest to (a box projection), measured from the
    corner of the whole mesh's bounding box, so that every part of a mesh gets the same UVs."""
    p = mesh.vertices[triangles] - mesh.vertices.min(0)  # (k, 3, 3)
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    plane = _PLANE[np.abs(normal).argmax(1)]  # (k, 2)
    return np.take_along_axis(p, np.repeat(plane[:, None, :], 3, axis=1), axis=2).reshape(-1, 2)


def legacy_lines(points: np.ndarray, edges: np.ndarray, color):
    """``open3d.geometry.LineSet``: points (n, 3) float, edges (k, 2) int
    indices into points, one RGB colour (0-1) for every line."""
    import open3d as o3d

    lines = o3d.geometry.LineSet(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)),
                                 o3d.utility.Vector2iVector(np.asarray(edges, dtype=np.int32).reshape(-1, 2)))
    lines.paint_uniform_color(list(color))
    return lines


def pinhole_intrinsic(intr: Intrinsics):
    """``open3d.camera.PinholeCameraIntrinsic`` of ``intr``. Open3D's pinhole
    intrinsics follow OpenCV (integer pixel centres): they get ``opencv_matrix``."""
    import open3d as o3d

    k = intr.opencv_matrix
    return o3d.camera.PinholeCameraIntrinsic(intr.width, intr.height, k[0, 0], k[1, 1], k[0, 2], k[1, 2])

"""Scene geometry export: one PLY per instance in world coordinates (float64
vertices, readable by ``open3d.io.read_triangle_mesh``) and an index."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...core.types import Mesh, Scene
from .png import write_bytes

_FACE = np.dtype([("n", "u1"), ("i", "<u4", (3,))])


def ply_bytes(mesh: Mesh) -> bytes:
    """The binary PLY of ``mesh`` exactly as Open3D's ``write_triangle_mesh`` lays it out (without normals,
    colours or texture coordinates; its header comment included), made here so that a write that fails (a
    full disk) is an OSError naming the file: Open3D reports success and leaves a short file."""
    v = np.ascontiguousarray(mesh.vertices, dtype="<f8")
    faces = np.empty(len(mesh.triangles), _FACE)
    faces["n"], faces["i"] = 3, mesh.triangles
    header = ("ply\nformat binary_little_endian 1.0\ncomment Created by Open3D\n"
              f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
              f"element face {len(faces)}\nproperty list uchar uint vertex_indices\nend_header\n")
    return header.encode("ascii") + v.tobytes() + faces.tobytes()


def write_meshes(folder: Path, scene: Scene) -> list[dict]:
    folder.mkdir(parents=True, exist_ok=True)
    index = []
    for obj in scene.objects:
        name = f"{obj.id:04d}_{obj.name}.ply"
        write_bytes(folder / name, ply_bytes(obj.mesh))  # world coordinates: exports are not shifted
        info = scene.classes.by_name[obj.class_name]
        index.append({
            "id": obj.id,
            "name": obj.name,
            "class": obj.class_name,
            "category_id": info.id,
            "isthing": info.isthing,
            "file": f"meshes/{name}",
            "triangles": int(len(obj.mesh.triangles)),
        })
    return index

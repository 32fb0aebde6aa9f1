"""Scene geometry export: one PLY per instance in world coordinates (float64
vertices, readable by ``open3d.io.read_triangle_mesh``) and an index."""

from __future__ import annotations

from pathlib import Path

import open3d as o3d

from ...core.errors import OutputError
from ...core.o3d_convert import legacy_mesh
from ...core.types import Scene


def write_meshes(folder: Path, scene: Scene) -> list[dict]:
    folder.mkdir(parents=True, exist_ok=True)
    index = []
    for obj in scene.objects:
        m = legacy_mesh(obj.mesh)  # world coordinates: exports are not shifted
        name = f"{obj.id:04d}_{obj.name}.ply"
        if not o3d.io.write_triangle_mesh(str(folder / name), m, write_ascii=False, compressed=False,
                                          write_vertex_normals=False, write_vertex_colors=False,
                                          write_triangle_uvs=False, print_progress=False):
            raise OutputError(f"{folder / name}: Open3D could not write the mesh")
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

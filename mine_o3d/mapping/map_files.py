"""The files ``python -m mine_o3d.map`` writes beside a map or a scene: the
fused mesh in world coordinates as PLY, and (``--formats``) the scene's poses
as COLMAP's text model or transforms.json beside its groundtruth.txt
(``python -m mine_o3d.export`` writes them into a folder of their own:
mapping/exports.py)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..core.errors import OutputError


def write_format(data, fmt: str) -> None:
    """The scene's poses (world frame) as COLMAP's text model or transforms.json, beside groundtruth.txt."""
    from .formats import write_colmap, write_transforms

    world = data.poses.copy()
    world[:, :3, 3] += data.origin
    n = len(world)
    names = [data.rgb_name(f) if data.has_rgb else f"depth/{f:06d}.png" for f in range(n)]
    w, h = data.image_size if data.has_rgb else (data.width, data.height)
    k = data.image_K if data.has_rgb else data.K
    tmp = Path(tempfile.mkdtemp(dir=data.root, prefix=".formats."))
    try:
        if fmt == "colmap":
            write_colmap(tmp / "colmap", k, w, h, names, world)
            shutil.rmtree(data.root / "colmap", ignore_errors=True)
            (tmp / "colmap").rename(data.root / "colmap")
        else:
            same = (w, h) == (data.width, data.height)
            write_transforms(tmp / "transforms.json", k, w, h, names, world,
                             [f"depth/{f:06d}.png" for f in range(n)] if same else None,
                             data.depth_scale if same else None)
            (tmp / "transforms.json").replace(data.root / "transforms.json")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def o3d_world(mesh, origin: np.ndarray):
    """A copy of the local-frame fused mesh in world coordinates."""
    import copy

    return copy.deepcopy(mesh).translate(origin)


def write_mesh_ply(path: Path, mesh) -> None:
    import open3d as o3d

    if not o3d.io.write_triangle_mesh(str(path), mesh, write_ascii=False, compressed=False, print_progress=False):
        raise OutputError(f"{path}: Open3D could not write the fused mesh")

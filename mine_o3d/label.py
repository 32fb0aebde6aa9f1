"""The only user of Open3D's RaycastingScene: cast(world_from_camera) → Labels.

One scene per scene variation, built once (the BVH is built on the first
cast and reused while only the camera moves). Geometry goes in relative to the
scene's float64 ``local_origin`` so Open3D's float32 keeps millimetre-free
precision far from the origin.

Rays go through grid-cell centres ``(c + 0.5, r + 0.5)`` of an M×N grid that
spans the camera's field of view; the camera-frame directions are cached with
z = 1, so ``t_hit`` is z-depth (metres along the optical axis), exactly as
``RaycastingScene.create_rays_pinhole`` would give.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

from .classes import BY_NAME
from .types import Intrinsics, Labels, Scene

INVALID_ID = o3d.t.geometry.RaycastingScene.INVALID_ID
MAX_RAYS_PER_CAST = 1 << 20


def grid_directions(intr: Intrinsics, cols: int, rows: int) -> np.ndarray:
    """(rows, cols, 3) float64 camera-frame ray directions with z = 1 through the
    centres of a cols × rows grid covering the image."""
    k = intr.scaled(cols, rows)
    x = (np.arange(cols) + 0.5 - k.cx) / k.fx
    y = (np.arange(rows) + 0.5 - k.cy) / k.fy
    d = np.empty((rows, cols, 3))
    d[..., 0] = x[None, :]
    d[..., 1] = y[:, None]
    d[..., 2] = 1.0
    return d


class Labeller:
    """Raycast labels for one scene.

    scene : the built scene; intr : image intrinsics; grid : (cols, rows)
    normals : also return world-frame face normals (only when asked)
    """

    def __init__(self, scene: Scene, intr: Intrinsics, grid: tuple[int, int], *, normals: bool = False):
        self.origin = np.asarray(scene.local_origin, dtype=np.float64)
        self.cols, self.rows = grid
        self.want_normals = normals
        self._rs = o3d.t.geometry.RaycastingScene()
        inst, cls = [], []
        for obj in scene.objects:
            v = o3d.core.Tensor((obj.mesh.vertices - self.origin).astype(np.float32))
            f = o3d.core.Tensor(obj.mesh.triangles.astype(np.uint32))
            gid = self._rs.add_triangles(v, f)
            assert gid == len(inst)  # geometry ids are assigned in order from 0
            inst.append(obj.id)
            cls.append(BY_NAME[obj.class_name].id)
        # the last entry stands for a miss (INVALID_ID is clipped onto it)
        self._lut_instance = np.array(inst + [0], dtype=np.uint16)
        self._lut_class = np.array(cls + [0], dtype=np.uint8)
        self._n = len(inst)
        dirs = grid_directions(intr, self.cols, self.rows).astype(np.float32)
        self._x, self._y = dirs[0, :, 0].copy(), dirs[:, 0, 1].copy()
        # Large grids are cast in bands of rows so that rays and results stay
        # bounded (~56 bytes a ray): 4096x4096 goes in 16 bands of 1 Mray.
        self.band_rows = max(1, min(self.rows, MAX_RAYS_PER_CAST // self.cols))
        self._rays = np.empty((self.band_rows * self.cols, 6), dtype=np.float32)

    def rays(self, world_from_camera: np.ndarray, row0: int = 0, rows: int | None = None) -> np.ndarray:
        """(rows·cols, 6) float32 rays in the local frame for this pose, for
        grid rows ``row0 … row0 + rows`` (default: the first band)."""
        rows = self.band_rows if rows is None else rows
        r = world_from_camera[:3, :3].astype(np.float32)
        buf = self._rays[: rows * self.cols]
        buf[:, :3] = (world_from_camera[:3, 3] - self.origin).astype(np.float32)
        # Elementwise on purpose: a BLAS matmul here leaves OpenBLAS threads
        # spinning on both cores while Open3D's raycast threads start (measured:
        # +15 ms per 640x480 cast on 2 cores).
        # d(row, col) = x_col·R[:, 0] + y_row·R[:, 1] + R[:, 2]  (camera z = 1)
        grid = buf.reshape(rows, self.cols, 6)
        y = self._y[row0 : row0 + rows]
        for j in range(3):  # inner loops run along the columns, not over xyz
            np.add((self._x * r[j, 0])[None, :], (y * r[j, 1] + r[j, 2])[:, None], out=grid[..., 3 + j])
        return buf

    def cast_raw(self, rays: np.ndarray) -> dict:
        return self._rs.cast_rays(o3d.core.Tensor.from_numpy(rays))

    def cast(self, world_from_camera: np.ndarray) -> Labels:
        if not np.all(np.isfinite(world_from_camera)):
            raise ValueError("pose must be finite")
        shape = (self.rows, self.cols)
        instance = np.empty(shape, np.uint16)
        class_id = np.empty(shape, np.uint8)
        depth = np.empty(shape, np.float32)
        normals = np.empty((*shape, 3), np.float32) if self.want_normals else None
        for row0 in range(0, self.rows, self.band_rows):
            n = min(self.band_rows, self.rows - row0)
            ans = self.cast_raw(self.rays(world_from_camera, row0, n))
            band = slice(row0, row0 + n)
            gid = ans["geometry_ids"].numpy().reshape(n, self.cols)
            # mode="clip" sends INVALID_ID (2^32 - 1) to the last entry: the miss
            np.take(self._lut_instance, gid, mode="clip", out=instance[band])
            np.take(self._lut_class, gid, mode="clip", out=class_id[band])
            depth[band] = ans["t_hit"].numpy().reshape(n, self.cols)
            if normals is not None:
                normals[band] = ans["primitive_normals"].numpy().reshape(n, self.cols, 3)
        return Labels(instance=instance, class_id=class_id, depth=depth, normals=normals)

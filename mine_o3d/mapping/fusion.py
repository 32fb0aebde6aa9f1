"""TSDF fusion with Open3D's tensor VoxelBlockGrid, class votes per voxel,
and Open3D's frame-to-frame RGB-D odometry.

The grid takes camera.json's grid ``K`` (+0.5 pixel centres, the convention
``VoxelBlockGrid.integrate`` uses) and ``camera_from_world`` extrinsics; depth
goes in as float32 metres with 0 for none (never inf), colour as float32 0–1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d

from ..core.geometry import se3_inverse_batch
from ..core.o3d_convert import legacy_mesh
from ..core.types import Mesh

o3c = o3d.core
VOTE_STRIDE = 2  # class votes from every 2nd pixel of every 2nd row: a quarter of the rays, the same voxels


@dataclass
class Fusion:
    """A TSDF volume of ``voxel`` metres (truncation 4 voxels), fused up to
    ``max_range`` metres of z-depth, with class votes (category ids) per voxel."""

    voxel: float
    max_range: float
    color: bool
    grid: o3d.t.geometry.VoxelBlockGrid = field(init=False)
    _votes: list = field(default_factory=list, init=False)
    fused: int = field(default=0, init=False)  # frames that touched the volume

    def __post_init__(self) -> None:
        names, dtypes, channels = ("tsdf", "weight"), (o3c.float32, o3c.float32), ((1), (1))
        if self.color:
            names, dtypes, channels = names + ("color",), dtypes + (o3c.float32,), channels + ((3),)
        self.grid = o3d.t.geometry.VoxelBlockGrid(names, dtypes, channels, voxel_size=self.voxel, block_resolution=8,
                                                  block_count=20000, device=o3c.Device("CPU:0"))

    def integrate(self, K: np.ndarray, world_from_camera: np.ndarray, depth: np.ndarray,
                  rgb: np.ndarray | None = None, classes: np.ndarray | None = None) -> None:
        """Fuse one frame: ``depth`` (rows, cols) float32 metres, 0 = none;
        ``rgb`` (rows, cols, 3) uint8; ``classes`` (rows, cols) category ids."""
        if not np.any((depth > 0) & (depth <= self.max_range)):
            return  # nothing in range (Open3D aborts on a frame that touches no block)
        self.fused += 1
        k = o3c.Tensor(np.asarray(K, dtype=np.float64))
        ext = o3c.Tensor(se3_inverse_batch(world_from_camera[None])[0])
        d = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depth, dtype=np.float32)))
        blocks = self.grid.compute_unique_block_coordinates(d, k, ext, 1.0, self.max_range, 4.0)
        if self.color and rgb is not None:
            c = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(rgb, dtype=np.float32) / np.float32(255.0)))
            self.grid.integrate(blocks, d, c, k, k, ext, 1.0, self.max_range, 4.0)
        else:
            self.grid.integrate(blocks, d, k, ext, 1.0, self.max_range, 4.0)
        if classes is not None:
            self._votes.append(_vote_keys(K, world_from_camera, depth, classes, self.voxel, self.max_range))

    def surface(self) -> o3d.geometry.TriangleMesh:
        """The fused surface (marching cubes at the zero crossing, voxels seen at least once)."""
        if self.fused == 0:
            return legacy_mesh(Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64)))  # Open3D refuses an empty grid
        mesh = self.grid.extract_triangle_mesh(weight_threshold=1.0).to_legacy()
        return canonical(mesh)


    def classes_at(self, points: np.ndarray) -> np.ndarray:
        """(n,) category id voted most often in each point's voxel; 0 where no vote fell."""
        if not self._votes:
            return np.zeros(len(points), np.int64)
        keys = np.concatenate(self._votes)
        uniq, counts = np.unique(keys, return_counts=True)
        vox, cls = uniq >> 8, uniq & 255
        order = np.lexsort((-counts, vox))  # per voxel, the most-voted class first (ties: the smaller id)
        first = np.ones(len(order), bool)
        first[1:] = vox[order][1:] != vox[order][:-1]
        win_vox, win_cls = vox[order][first], cls[order][first]
        q = voxel_key(np.asarray(points, np.float64), self.voxel)
        pos = np.clip(np.searchsorted(win_vox, q), 0, len(win_vox) - 1)
        return np.where(win_vox[pos] == q, win_cls[pos], 0)


def canonical(mesh: o3d.geometry.TriangleMesh) -> o3d.geometry.TriangleMesh:
    """The same mesh with vertices in lexicographic order and triangles sorted:
    the grid's hash map is filled by several threads, so its extraction order
    varies from run to run, and order-dependent sums (means) would too."""
    v = np.asarray(mesh.vertices)
    order = np.lexsort(v.T[::-1])
    rank = np.empty(len(v), np.int64)
    rank[order] = np.arange(len(v))
    tri = rank[np.asarray(mesh.triangles)]
    tri = tri[np.lexsort(tri.T[::-1])]
    out = legacy_mesh(Mesh(v[order], tri))
    if mesh.has_vertex_colors():  # trilinear interpolation can overshoot [0, 1] by a rounding error
        out.vertex_colors = o3d.utility.Vector3dVector(np.clip(np.asarray(mesh.vertex_colors)[order], 0.0, 1.0))
    return out


def voxel_key(points: np.ndarray, voxel: float) -> np.ndarray:
    """(n, 3) metres → (n,) int64 keys of ``voxel``-sized cells (18 bits per axis, offset to stay positive:
    ±2¹⁷ cells of the scene's local frame)."""
    ijk = np.floor(points / voxel).astype(np.int64) + (1 << 17)
    return (ijk[:, 0] << 36) | (ijk[:, 1] << 18) | ijk[:, 2]


def to_world(world_from_camera: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Camera-frame coordinates (n,) each → (n, 3) world points, one multiply-add per
    matrix entry: a BLAS (n, 3) @ (3, 3) product spins threads that cost 10-40× more on a
    busy machine (python bench/mapping.py)."""
    m = world_from_camera
    return np.stack([m[i, 0] * x + m[i, 1] * y + m[i, 2] * z + m[i, 3] for i in range(3)], 1)


def _vote_keys(K, world_from_camera, depth, classes, voxel, max_range) -> np.ndarray:
    """Voxel key << 8 | category id of every VOTE_STRIDE-th labelled pixel within range."""
    s = VOTE_STRIDE
    d, c = depth[::s, ::s], classes[::s, ::s]
    rows, cols = np.nonzero((d > 0) & (d <= max_range) & (c > 0))
    z = d[rows, cols].astype(np.float64)
    x = ((cols * s + 0.5) - K[0, 2]) / K[0, 0] * z
    y = ((rows * s + 0.5) - K[1, 2]) / K[1, 1] * z
    pts = to_world(world_from_camera, x, y, z)
    return (voxel_key(pts, voxel) << 8) | c[rows, cols].astype(np.int64)


ODOMETRY_METHODS = ("point_to_plane", "hybrid", "intensity")


def rgbd_odometry(K: np.ndarray, frames, max_range: float, method: str = "point_to_plane",
                  on_frame=None) -> tuple[np.ndarray, int]:
    """Camera poses from Open3D's multi-scale RGB-D odometry (tensor API) frame
    to frame, starting at the identity and from the previous motion; a failed
    step repeats the previous motion. ``frames`` yields (depth float32 metres,
    rgb uint8 or None); ``method``: a name of ODOMETRY_METHODS ("hybrid" and
    "intensity" need RGB). Returns ((n, 4, 4) first_from_camera, failed steps)."""
    odo = o3d.t.pipelines.odometry
    kind = {"point_to_plane": odo.Method.PointToPlane, "hybrid": odo.Method.Hybrid,
            "intensity": odo.Method.Intensity}[method]
    k = o3c.Tensor(np.asarray(K, dtype=np.float64))
    poses, failed, prev, step = [np.eye(4)], 0, None, np.eye(4)
    for depth, rgb in frames:
        colour = np.zeros((*depth.shape, 3), np.float32) if rgb is None else rgb.astype(np.float32) / 255.0
        cur = o3d.t.geometry.RGBDImage(o3d.t.geometry.Image(o3c.Tensor(colour)),
                                       o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depth, np.float32))))
        if prev is not None:
            try:
                res = odo.rgbd_odometry_multi_scale(cur, prev, k, o3c.Tensor(step), 1.0, max_range, method=kind)
                found = res.transformation.numpy()
                ok = res.fitness > 0 and np.all(np.isfinite(found))
            except RuntimeError:  # Open3D gives up on frames with too few correspondences
                ok = False
            if ok:
                step = found
            else:
                failed += 1
            poses.append(poses[-1] @ step)
        prev = cur
        if on_frame is not None:
            on_frame()
    return np.array(poses), failed

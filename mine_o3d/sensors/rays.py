"""The rays of a pose, compiled by Numba: every cast of camera directions (the labels' grid, the
ray-shaded RGB's own pixels and sub-pixels, the supersampled labels' centre rays, amodal masks' samples)
makes its rays here, so that one direction gives the same ray bits whichever cast it is in.

A ray is ``(o, R·(x, y, 1))`` in the scene's local frame, float32: ``o`` the camera's position less the
local origin (a float64 difference, then float32), each direction component ``(x·r0 + y·r1) + r2`` in
float32, in that order, with no fused multiply-add (the bits of Open3D's matmul of ``[x, y, 1, 1]`` by
``[[0, Rᵀ], [o, 0]]``, the labels' rays before, which tests/test_raycast.py compares them with).
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
from numba import njit, prange

from ..core.jit import JIT


@njit(parallel=True, **JIT)
def _fill(xy, rot, org, out):
    zero = np.float32(0.0)  # + 0: a −0 component comes out +0, as the matmul's last term made it
    for i in prange(xy.shape[0]):
        x, y = xy[i, 0], xy[i, 1]
        out[i, 0], out[i, 1], out[i, 2] = org[0] + zero, org[1] + zero, org[2] + zero
        out[i, 3] = x * rot[0, 0] + y * rot[0, 1] + rot[0, 2] + zero
        out[i, 4] = x * rot[1, 0] + y * rot[1, 1] + rot[1, 2] + zero
        out[i, 5] = x * rot[2, 0] + y * rot[2, 1] + rot[2, 2] + zero


def pose_rays(xy: np.ndarray, world_from_camera: np.ndarray, origin: np.ndarray) -> o3d.core.Tensor:
    """(n, 6) float32 rays (origin, direction) as an Open3D tensor, for camera-frame directions
    ``(x, y, 1)`` given as ``xy`` (n, 2) float32, from the pose ``world_from_camera`` with the scene's
    local ``origin`` subtracted."""
    xy = np.ascontiguousarray(xy, np.float32).reshape(-1, 2)
    rot = np.ascontiguousarray(world_from_camera[:3, :3], np.float32)
    org = (np.asarray(world_from_camera[:3, 3], np.float64) - origin).astype(np.float32)
    out = np.empty((len(xy), 6), np.float32)
    _fill(xy, rot, org, out)
    return o3d.core.Tensor.from_numpy(out)

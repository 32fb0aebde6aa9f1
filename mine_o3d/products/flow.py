"""Optical flow (``outputs.flow``): ``flow/<frame>.png`` (KITTI) or
``flow/<frame>.flo`` (Middlebury, ``outputs.flow_format: flo``), the forward
flow from each frame to the next at grid resolution, in grid pixels.

For every cell with a depth, the point its centre ray sees (``depth · (x, y,
1)``, the ray through the lens where one is set) is projected into the next
frame's camera (the walk's next pose; through the lens); the flow is that
image point less the cell's centre ``(c + 0.5, r + 0.5)``. It is valid where
the point lands inside the image, in front of the camera and within the view
range, and where nothing hides it: a ray cast from the next camera towards
the point meets no surface more than ``TOLERANCE_M`` plus ``TOLERANCE_REL``
of the distance before it. The scene is
static: this is the flow of the head's motion. The walk's last frame has no
next frame and no flow file.

The cast runs in the scene of the next pose: the camera's own when nothing is
culled, else a raycasting scene of this product culled for the next pose
(what the next camera sees within the view range is in it).
"""

from __future__ import annotations

import hashlib
import struct
import zlib

import numpy as np

from .base import Frame, Product

TOLERANCE_M, TOLERANCE_REL = 1e-3, 1e-4  # a surface closer to the camera than the point by more hides it
KITTI_SCALE, KITTI_ZERO = 64.0, 32768.0  # KITTI's flow PNG: value = u · 64 + 2^15
KITTI_MAX = (65535 - KITTI_ZERO) / KITTI_SCALE  # ±511.98 px: larger flow is stored as invalid
FLO_TAG, FLO_UNKNOWN = 202021.25, 1e10  # Middlebury: the tag 'PIEH'; |value| > 1e9 is unknown flow


class Flow(Product):
    name = "flow"
    key = "outputs.flow"
    doc = ("`scenes/<s>/flow/<frame>.png` forward flow to the next frame (KITTI 16-bit: u, v · 64 + 2^15, valid) "
           "or `.flo` (Middlebury); none for the last frame")
    needs = frozenset({"depth"})
    stage = "flow"
    order = 45

    def __init__(self, cfg, info):
        super().__init__(cfg, info)
        self._labeller = None  # the next pose's culled raycasting scene (None: the camera's, not culled)
        self._rays = None  # (x, y) of the cells' centre rays (x, y, 1), (rows, cols) float64 each
        self.frames = cfg.trajectory.frames

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.flow

    def folders(self) -> tuple[str, ...]:
        return (f"{self.info.scene_dir()}/flow",)

    def labeller(self, work):
        """The raycasting scene for the next pose: the camera's (it is not culled) or one of this product."""
        if self.cfg.tunnel.cull_segment_m is None:
            return work.labeller
        if self._labeller is None:
            from ..core.types import Intrinsics
            from ..sensors.raycast import Labeller

            x, y = widest_ray(work.intr, work.lens)  # a culling reach for any point the image shows
            ray = Intrinsics(1, 1, 1.0, 1.0, 0.5 - x, 0.5 - y)
            self._labeller = Labeller(work.scene, ray, (1, 1), max_range=self.cfg.camera.max_depth_m,
                                      cull_segment=self.cfg.tunnel.cull_segment_m, threads=work.threads)
        self._labeller.threads = work.threads
        return self._labeller

    def prepare(self, work, f: int) -> None:
        if f + 1 < self.frames and self.cfg.tunnel.cull_segment_m is not None:
            self.labeller(work).prepare(work.traj.world_from_camera[f + 1], float(work.traj.stations[f + 1]))

    def capture(self, work, f: int) -> dict:
        if f + 1 >= self.frames:
            return {}
        if self._rays is None:
            from ..sensors.raycast import grid_directions

            rays = grid_directions(work.intr, *self.cfg.grid, work.lens)
            self._rays = (np.ascontiguousarray(rays[..., 0]), np.ascontiguousarray(rays[..., 1]))
        lab, poses = self.labeller(work), work.traj.world_from_camera
        if lab is not work.labeller:
            lab.prepare(poses[f + 1], float(work.traj.stations[f + 1]))
        coeffs = None if work.lens is None else work.lens.coeffs
        return {"flow_next": (lab, poses[f], poses[f + 1], coeffs, work.threads)}

    def write(self, frame: Frame) -> dict[str, str]:
        if "flow_next" not in frame.maps:
            return {}
        flow, valid = forward_flow(frame.maps["depth"], *self._rays, np.array(self.info.grid_k),
                                   self.cfg.camera.max_depth_m, *frame.maps["flow_next"])
        s, level = self.info.scene_dir(), self.cfg.outputs.png_compression
        if self.cfg.outputs.flow_format == "flo":
            rel = f"{s}/flow/{frame.stem}.flo"
            data = encode_flo(flow, valid)
        else:
            rel = f"{s}/flow/{frame.stem}.png"
            data = encode_kitti(flow, valid, level)
        from ..dataset.writers.png import write_bytes

        write_bytes(self.info.tmp / rel, data)
        return {rel: hashlib.sha256(data).hexdigest()}


def widest_ray(intr, lens) -> tuple[float, float]:
    """(x, y) of the camera-frame ray (z = 1) farthest from the axis among those through the image's outline."""
    from ..sensors.lens import undistort

    us, vs = np.linspace(0.0, intr.width, 2 * intr.width + 1), np.linspace(0.0, intr.height, 2 * intr.height + 1)
    u = np.concatenate([us, us, np.zeros_like(vs), np.full_like(vs, intr.width)])  # every half pixel
    v = np.concatenate([np.zeros_like(us), np.full_like(us, intr.height), vs, vs])
    x, y = (u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy
    if lens is not None:
        x, y, _ = undistort(lens.coeffs, x, y)
    k = int(np.argmax(x * x + y * y))
    return float(x[k]), float(y[k])


def forward_flow(depth, rx, ry, k, max_range, lab, pose0, pose1, coeffs, threads):
    """(flow (rows, cols, 2) float64 in grid pixels, valid (rows, cols) bool) of the cells with a depth, from
    the camera at ``pose0`` to the one at ``pose1``; ``(rx, ry, 1)`` the cells' centre rays ((rows, cols)
    each), ``k`` the grid's intrinsics, ``coeffs`` the lens (None: a pinhole); the occlusion cast in ``lab``'s
    scene. The passes over the cells are compiled (mine_o3d/sensors/flow_kernels.py); the lens's
    distortion is numpy's."""
    import open3d as o3d

    from ..sensors.flow_kernels import cast_rays, finish, project

    rows, cols = depth.shape
    rx, ry = np.ascontiguousarray(rx, dtype=np.float64).ravel(), np.ascontiguousarray(ry, dtype=np.float64).ravel()
    d = np.ascontiguousarray(depth).ravel()
    rel = np.ascontiguousarray(np.linalg.solve(pose1, pose0))  # camera 1 from camera 0
    x, y, ok = project(d, rx, ry, rel, float(max_range))
    if coeffs is not None:
        from ..sensors.lens import distort, undistort

        xd, yd = distort(coeffs, x, y)
        bx, by, _ = undistort(coeffs, np.where(ok, xd, 0.0), np.where(ok, yd, 0.0))
        ok &= np.abs(bx - x) + np.abs(by - y) < 1e-9 * (1 + np.abs(x) + np.abs(y))  # not folded back from outside
        x, y = xd, yd
    k = np.asarray(k, dtype=np.float64)
    o32 = (pose1[:3, 3] - lab.origin).astype(np.float32)
    idx, cast = cast_rays(d, rx, ry, x, y, ok, k[0, 0], k[0, 2], k[1, 1], k[1, 2], cols, rows,
                          np.ascontiguousarray(pose0, dtype=np.float64), np.asarray(lab.origin, dtype=np.float64),
                          o32, TOLERANCE_M, TOLERANCE_REL)
    hidden = lab.occluded(o3d.core.Tensor.from_numpy(cast), threads)
    flow = np.empty((rows, cols, 2))
    finish(x, y, ok, idx, hidden, k[0, 0], k[0, 2], k[1, 1], k[1, 2], cols, flow.reshape(-1, 2))
    return flow, ok.reshape(rows, cols)


def encode_kitti(flow: np.ndarray, valid: np.ndarray, level: int) -> bytes:
    """KITTI's flow PNG: 16-bit RGB, R = u · 64 + 2^15, G = v · 64 + 2^15, B = 1 where valid (all 0 where not;
    flow over ±511.98 px, which the format cannot hold, is stored as invalid)."""
    import deflate

    from ..dataset.writers.png import LIBDEFLATE_LEVEL, SIGNATURE, filtered_rows
    from ..sensors.flow_kernels import kitti_pixels

    h, w = valid.shape
    img = np.empty((h, w, 3), np.uint16)
    kitti_pixels(np.ascontiguousarray(flow, dtype=np.float64), np.ascontiguousarray(valid), KITTI_SCALE, KITTI_ZERO,
                 KITTI_MAX, img)
    header = struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0)  # 16 bits per sample, colour type 2 (RGB)
    idat = deflate.zlib_compress(filtered_rows(img), LIBDEFLATE_LEVEL[level])
    return SIGNATURE + _chunk(b"IHDR", header) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))


def encode_flo(flow: np.ndarray, valid: np.ndarray) -> bytes:
    """Middlebury .flo: float32 tag 202021.25 ('PIEH'), int32 width, int32 height, then float32 (u, v) per pixel,
    row by row, little-endian; 1e10 (Middlebury's unknown flow) where not valid."""
    h, w = valid.shape
    data = np.where(valid[..., None], flow, FLO_UNKNOWN).astype("<f4")
    return struct.pack("<fii", FLO_TAG, w, h) + data.tobytes()


PRODUCT = Flow

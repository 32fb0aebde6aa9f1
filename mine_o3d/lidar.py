"""A spinning LiDAR cast by the labelling RaycastingScene: per-scan labelled
point clouds (x, y, z, range, ring, instance id, class id).

LiDAR frame: x forward, y left, z up (the convention of the sensors' own
drivers); ring ``r`` is the channel at the r-th lowest elevation. A scan is
one revolution sampled at ``azimuth_step_deg``, cast at once from one pose
(the walk moves a few centimetres during a 10 Hz revolution; motion
distortion is not modelled). Mounted on the head: ``camera_from_lidar``
(:data:`HELMET`, 12 cm above the camera, level with it).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d

from .label import Labeller


@dataclass(frozen=True)
class Lidar:
    """Channels at ``elevations_deg`` (ascending), one ray per ``azimuth_step_deg``, returns within
    [``min_range_m``, ``max_range_m``]; ``rate_hz`` revolutions per second."""

    name: str
    elevations_deg: tuple
    azimuth_step_deg: float = 0.2
    min_range_m: float = 0.5
    max_range_m: float = 100.0
    rate_hz: float = 10.0

    @property
    def channels(self) -> int:
        return len(self.elevations_deg)

    @property
    def azimuths(self) -> int:
        return int(round(360.0 / self.azimuth_step_deg))


def _linear(lo: float, hi: float, n: int) -> tuple:
    return tuple(float(x) for x in np.linspace(lo, hi, n))


PRESETS = {  # vertical fields of view in the spirit of common 16/32/64/128-channel sensors
    "16": Lidar("16", _linear(-15.0, 15.0, 16), 0.2, 0.5, 100.0),
    "32": Lidar("32", _linear(-30.67, 10.67, 32), 0.2, 0.5, 100.0),
    "64": Lidar("64", _linear(-24.9, 2.0, 64), 0.18, 0.5, 120.0),
    "128": Lidar("128", _linear(-22.5, 22.5, 128), 0.35, 0.3, 120.0),
}

# camera_from_lidar on a helmet: 12 cm above the camera (camera −y), lidar x = camera z, y = −camera x, z = −camera y
HELMET = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, -0.12], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


@functools.lru_cache(maxsize=8)
def directions(lidar: Lidar) -> tuple[np.ndarray, np.ndarray]:
    """((channels · azimuths, 3) float64 unit ray directions in the LiDAR frame, (n,) uint16 ring of each)."""
    el = np.radians(np.asarray(lidar.elevations_deg, dtype=np.float64))[:, None]
    az = np.radians(np.arange(lidar.azimuths) * lidar.azimuth_step_deg)[None, :]
    d = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), -1)
    ring = np.repeat(np.arange(lidar.channels, dtype=np.uint16), lidar.azimuths)
    d = d.reshape(-1, 3)
    d.flags.writeable = ring.flags.writeable = False  # cached: shared by every scan
    return d, ring


def scan(labeller: Labeller, world_from_lidar: np.ndarray, lidar: Lidar) -> dict:
    """One revolution from ``world_from_lidar`` (world frame) through ``labeller``'s scene (built with
    ``cull_segment=None``: a LiDAR sees all around). Returns the returns only: ``xyz`` (n, 3) float32
    in the LiDAR frame, ``range`` (n,) float32 metres, ``ring`` uint16, ``instance`` uint16, ``class_id`` uint8."""
    d, ring = directions(lidar)
    r = world_from_lidar[:3, :3]
    rays = np.empty((len(d), 6), np.float32)
    rays[:, :3] = world_from_lidar[:3, 3] - labeller.origin
    for i in range(3):  # multiply-adds, not a BLAS product (threads that cost more than they save here)
        rays[:, 3 + i] = r[i, 0] * d[:, 0] + r[i, 1] * d[:, 1] + r[i, 2] * d[:, 2]
    ans = labeller.cast_raw(o3d.core.Tensor(rays))
    t = ans["t_hit"].numpy()  # unit directions: t is the range
    keep = np.isfinite(t) & (t >= lidar.min_range_m) & (t <= lidar.max_range_m)
    inst, cls = labeller.ids_of(ans["geometry_ids"].numpy()[keep])
    return {"xyz": (d[keep] * t[keep, None]).astype(np.float32), "range": t[keep].astype(np.float32),
            "ring": ring[keep], "instance": inst.astype(np.uint16), "class_id": cls.astype(np.uint8)}


def write_scan(path: Path, s: dict) -> None:
    """A scan as a binary PLY that ``open3d.t.io.read_point_cloud`` reads with every attribute."""
    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(s["xyz"]))
    pc.point["range"] = o3d.core.Tensor(s["range"][:, None])
    for key in ("ring", "instance", "class_id"):
        pc.point[key] = o3d.core.Tensor(s[key].astype(np.int32)[:, None])
    if not o3d.t.io.write_point_cloud(str(path), pc, write_ascii=False):
        raise OSError(f"{path}: Open3D could not write the scan")

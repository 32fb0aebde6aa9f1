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
from types import MappingProxyType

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


PRESETS = MappingProxyType({  # vertical fields of view in the spirit of common 16/32/64/128-channel sensors
    "16": Lidar("16", _linear(-15.0, 15.0, 16), 0.2, 0.5, 100.0),
    "32": Lidar("32", _linear(-30.67, 10.67, 32), 0.2, 0.5, 100.0),
    "64": Lidar("64", _linear(-24.9, 2.0, 64), 0.18, 0.5, 120.0),
    "128": Lidar("128", _linear(-22.5, 22.5, 128), 0.35, 0.3, 120.0),
})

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


@functools.lru_cache(maxsize=8)
def _axes(lidar: Lidar) -> np.ndarray:
    """(3, n) float32 ray directions, one contiguous row per axis: every per-scan pass below runs over a
    contiguous row of n floats (numpy is slow on (n, 3) arrays, whose innermost loop is 3 long)."""
    a = np.ascontiguousarray(directions(lidar)[0].T, dtype=np.float32)
    a.flags.writeable = False
    return a


def scan_rays(axes: np.ndarray, world_from_lidar: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(n, 6) float32 rays in the labeller's local frame: the origin (float64 difference, then float32) and
    R·d, as per-axis multiply-adds (the products and sums Open3D's matmul of label.py forms, in a third of
    its time)."""
    n = axes.shape[1]
    rays = np.empty((n, 6), np.float32)
    o = (world_from_lidar[:3, 3] - origin).astype(np.float32)
    r = world_from_lidar[:3, :3].astype(np.float32)
    acc, tmp = np.empty(n, np.float32), np.empty(n, np.float32)
    for i in range(3):
        rays[:, i] = o[i]
        np.multiply(axes[0], r[i, 0], out=acc)
        acc += np.multiply(axes[1], r[i, 1], out=tmp)
        acc += np.multiply(axes[2], r[i, 2], out=tmp)
        rays[:, 3 + i] = acc
    return rays


def scan(labeller: Labeller, world_from_lidar: np.ndarray, lidar: Lidar) -> dict:
    """One revolution from ``world_from_lidar`` (world frame) through ``labeller``'s scene (built with
    ``cull_segment=None``: a LiDAR sees all around). Returns the returns only: ``xyz`` (n, 3) float32
    in the LiDAR frame, ``range`` (n,) float32 metres, ``ring`` uint16, ``instance`` uint16, ``class_id`` uint8."""
    axes = _axes(lidar)
    rays = scan_rays(axes, world_from_lidar, labeller.origin)
    ans = labeller.cast_raw(o3d.core.Tensor.from_numpy(rays))  # shares the buffer: no copy
    t = ans["t_hit"].numpy()  # unit directions: t is the range; a miss is inf, outside every range
    keep = (t >= lidar.min_range_m) & (t <= lidar.max_range_m)
    rng = t[keep]  # boolean masks: faster than index arrays on 1-D rows
    xyz = np.empty((len(rng), 3), np.float32)
    for i in range(3):
        np.multiply(axes[i][keep], rng, out=xyz[:, i])
    inst, cls = labeller.ids_of(ans["geometry_ids"].numpy()[keep])
    return {"xyz": xyz, "range": rng, "ring": directions(lidar)[1][keep], "instance": inst, "class_id": cls}


PLY_FIELDS = (("x", "<f4", "float"), ("y", "<f4", "float"), ("z", "<f4", "float"), ("range", "<f4", "float"),
              ("ring", "<i4", "int"), ("instance", "<i4", "int"), ("class_id", "<i4", "int"))
PLY_RECORD = np.dtype([(name, dtype) for name, dtype, _ in PLY_FIELDS])


def ply_header(points: int) -> bytes:
    """The binary PLY header of a scan of ``points`` returns (the properties ``open3d.t.io`` reads back)."""
    props = "".join(f"property {kind} {name}\n" for name, _, kind in PLY_FIELDS)
    return (f"ply\nformat binary_little_endian 1.0\ncomment mine_o3d LiDAR scan, LiDAR frame\n"
            f"element vertex {points}\n{props}end_header\n").encode("ascii")


def write_scan(path: Path, s: dict) -> None:
    """A scan as a binary PLY that ``open3d.t.io.read_point_cloud`` reads with every attribute: the header,
    then the returns as one buffer of packed records."""
    rec = np.empty(len(s["range"]), PLY_RECORD)
    for i, axis in enumerate("xyz"):
        rec[axis] = s["xyz"][:, i]
    for key in ("range", "ring", "instance", "class_id"):
        rec[key] = s[key]
    try:
        with open(path, "wb") as f:
            f.write(ply_header(len(rec)))
            f.write(rec.data)
    except OSError as err:
        raise OSError(f"{path}: the scan could not be written ({err.strerror or err})") from None

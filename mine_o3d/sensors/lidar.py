"""A spinning LiDAR cast by the labelling RaycastingScene: per-scan labelled
point clouds (x, y, z, range, ring, instance id, class id, and time for a sweep).

LiDAR frame: x forward, y left, z up (the convention of the sensors' own
drivers); ring ``r`` is the channel at the r-th lowest elevation. A scan is
one revolution sampled at ``azimuth_step_deg``. :func:`sweep` casts it as a
spinning head fires it: column j (azimuth j · step, counter-clockwise from +x
seen from above) at ``j / (azimuths · rate_hz)`` s after the scan's start, from
the pose at that time, and its points are in the LiDAR frame of that time (as
a driver's raw cloud: a scan taken while moving is distorted). The pose is
per column, not per ray: the channels of a column fire together. :func:`scan`
casts it at once from one pose. Mounted on the head: ``camera_from_lidar``
(:data:`HELMET`, 12 cm above the camera, level with it).
"""

from __future__ import annotations

import functools

import numpy as np
import open3d as o3d

from ..config.lidar import Lidar
from .raycast import Labeller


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


@functools.lru_cache(maxsize=8)
def column_times(lidar: Lidar) -> tuple[np.ndarray, np.ndarray]:
    """((azimuths,) float64 firing time of each column, s from the scan's start, j / (azimuths · rate_hz);
    (n,) float32 the same per ray of :func:`directions`)."""
    col = np.arange(lidar.azimuths) / (lidar.azimuths * lidar.rate_hz)
    per_ray = np.tile(col.astype(np.float32), lidar.channels)
    col.flags.writeable = per_ray.flags.writeable = False
    return col, per_ray


def sweep_rays(axes: np.ndarray, world_from_lidar: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(n, 6) float32 rays of :func:`scan_rays` with one pose per column: ``world_from_lidar`` (azimuths, 4, 4).
    The same float32 operations in the same order, so equal poses give :func:`scan_rays`' rays bit for bit."""
    az = len(world_from_lidar)
    channels = axes.shape[1] // az
    rays = np.empty((channels, az, 6), np.float32)
    o = (world_from_lidar[:, :3, 3] - origin).astype(np.float32)
    r = np.ascontiguousarray(world_from_lidar[:, :3, :3].transpose(1, 2, 0), dtype=np.float32)  # (3, 3, az)
    a = axes.reshape(3, channels, az)
    acc, tmp = np.empty((channels, az), np.float32), np.empty((channels, az), np.float32)
    for i in range(3):
        rays[:, :, i] = o[:, i]
        np.multiply(a[0], r[i, 0], out=acc)
        acc += np.multiply(a[1], r[i, 1], out=tmp)
        acc += np.multiply(a[2], r[i, 2], out=tmp)
        rays[:, :, 3 + i] = acc
    return rays.reshape(-1, 6)


def sweep(labeller: Labeller, world_from_lidar: np.ndarray, lidar: Lidar) -> dict:
    """One revolution fired column by column: column j from ``world_from_lidar[j]`` ((azimuths, 4, 4), the
    poses at :func:`column_times`), all columns in one cast. Returns :func:`scan`'s dict, each point in the
    LiDAR frame of its column's pose, plus ``time`` (n,) float32 s from the scan's start."""
    if world_from_lidar.shape != (lidar.azimuths, 4, 4):
        raise ValueError(f"a sweep takes one pose per column: ({lidar.azimuths}, 4, 4), got {world_from_lidar.shape}")
    axes = _axes(lidar)
    out, keep = _returns(labeller, sweep_rays(axes, world_from_lidar, labeller.origin), axes, lidar)
    out["time"] = column_times(lidar)[1][keep]
    return out


def scan(labeller: Labeller, world_from_lidar: np.ndarray, lidar: Lidar) -> dict:
    """One revolution from ``world_from_lidar`` (world frame) through ``labeller``'s scene (built with
    ``cull_segment=None``: a LiDAR sees all around). Returns the returns only: ``xyz`` (n, 3) float32
    in the LiDAR frame, ``range`` (n,) float32 metres, ``ring`` uint16, ``instance`` uint16, ``class_id`` uint8."""
    axes = _axes(lidar)
    return _returns(labeller, scan_rays(axes, world_from_lidar, labeller.origin), axes, lidar)[0]


def _returns(labeller: Labeller, rays: np.ndarray, axes: np.ndarray, lidar: Lidar) -> tuple[dict, np.ndarray]:
    """Cast ``rays``: the returns within range, and the mask of the rays they are."""
    ans = labeller.cast_raw(o3d.core.Tensor.from_numpy(rays))  # shares the buffer: no copy
    t = ans["t_hit"].numpy()  # unit directions: t is the range; a miss is inf, outside every range
    keep = (t >= lidar.min_range_m) & (t <= lidar.max_range_m)
    rng = t[keep]  # boolean masks: faster than index arrays on 1-D rows
    xyz = np.empty((len(rng), 3), np.float32)
    for i in range(3):
        np.multiply(axes[i][keep], rng, out=xyz[:, i])
    inst, cls = labeller.ids_of(ans["geometry_ids"].numpy()[keep])
    return {"xyz": xyz, "range": rng, "ring": directions(lidar)[1][keep], "instance": inst, "class_id": cls}, keep

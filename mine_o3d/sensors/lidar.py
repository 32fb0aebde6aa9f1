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
from numba import njit, prange

from ..config.lidar import Lidar
from ..core.jit import JIT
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
    """(3, n) float32 ray directions, one contiguous row per axis: what :func:`_rays` rotates and
    :func:`_gather` scales by the range."""
    a = np.ascontiguousarray(directions(lidar)[0].T, dtype=np.float32)
    a.flags.writeable = False
    return a


@njit(parallel=True, **JIT)
def _rays(axes, poses, origin, rays):
    """Fill ``rays`` (n, 6) float32 from the LiDAR-frame directions ``axes`` (3, n) and one pose per column
    (``poses`` (p, 4, 4) float64, any layout; ray k is column k mod p), or one pose for all (p = 1): the
    origin (the float64 difference from ``origin``, then float32), and R·d as float32 products of the
    float32 rotation summed in the order x, y, z (no fused multiply-add)."""
    p = poses.shape[0]
    for c in prange(p):
        o0, o1, o2 = (np.float32(poses[c, 0, 3] - origin[0]), np.float32(poses[c, 1, 3] - origin[1]),
                      np.float32(poses[c, 2, 3] - origin[2]))
        r0, r1, r2 = np.float32(poses[c, 0, 0]), np.float32(poses[c, 0, 1]), np.float32(poses[c, 0, 2])
        s0, s1, s2 = np.float32(poses[c, 1, 0]), np.float32(poses[c, 1, 1]), np.float32(poses[c, 1, 2])
        u0, u1, u2 = np.float32(poses[c, 2, 0]), np.float32(poses[c, 2, 1]), np.float32(poses[c, 2, 2])
        for k in range(c, axes.shape[1], p):
            a0, a1, a2 = axes[0, k], axes[1, k], axes[2, k]
            rays[k, 0], rays[k, 1], rays[k, 2] = o0, o1, o2
            rays[k, 3] = a0 * r0 + a1 * r1 + a2 * r2  # float32 throughout: (x + y) + z
            rays[k, 4] = a0 * s0 + a1 * s1 + a2 * s2
            rays[k, 5] = a0 * u0 + a1 * u1 + a2 * u2


def sweep_rays(axes: np.ndarray, world_from_lidar: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(n, 6) float32 rays in the labeller's local frame, one pose per column (``world_from_lidar``
    (azimuths, 4, 4)) or one for the whole scan ((4, 4)): the origin (float64 difference, then float32) and
    R·d. Equal poses give the one-pose rays bit for bit."""
    rays = np.empty((axes.shape[1], 6), np.float32)
    _rays(axes, world_from_lidar.reshape(-1, 4, 4), np.asarray(origin, dtype=np.float64), rays)
    return rays


@functools.lru_cache(maxsize=8)
def column_times(lidar: Lidar) -> tuple[np.ndarray, np.ndarray]:
    """((azimuths,) float64 firing time of each column, s from the scan's start, j / (azimuths · rate_hz);
    (n,) float32 the same per ray of :func:`directions`)."""
    col = np.arange(lidar.azimuths) / (lidar.azimuths * lidar.rate_hz)
    per_ray = np.tile(col.astype(np.float32), lidar.channels)
    col.flags.writeable = per_ray.flags.writeable = False
    return col, per_ray


def sweep(labeller: Labeller, world_from_lidar: np.ndarray, lidar: Lidar) -> dict:
    """One revolution fired column by column: column j from ``world_from_lidar[j]`` ((azimuths, 4, 4), the
    poses at :func:`column_times`), all columns in one cast. Returns :func:`scan`'s dict, each point in the
    LiDAR frame of its column's pose, plus ``time`` (n,) float32 s from the scan's start."""
    if world_from_lidar.shape != (lidar.azimuths, 4, 4):
        raise ValueError(f"a sweep takes one pose per column: ({lidar.azimuths}, 4, 4), got {world_from_lidar.shape}")
    return _returns(labeller, world_from_lidar, lidar, column_times(lidar)[1])


def scan(labeller: Labeller, world_from_lidar: np.ndarray, lidar: Lidar) -> dict:
    """One revolution from ``world_from_lidar`` (world frame) through ``labeller``'s scene (built with
    ``cull_segment=None``: a LiDAR sees all around). Returns the returns only: ``xyz`` (n, 3) float32
    in the LiDAR frame, ``range`` (n,) float32 metres, ``ring`` uint16, ``instance`` uint16, ``class_id`` uint8."""
    return _returns(labeller, world_from_lidar, lidar, None)


def _returns(labeller: Labeller, world_from_lidar: np.ndarray, lidar: Lidar, times: np.ndarray | None) -> dict:
    """Cast the scan's rays from its pose(s): the labelled returns within range, with ``times`` (n,) per ray
    when given."""
    axes = _axes(lidar)
    ans = labeller.cast_raw(o3d.core.Tensor.from_numpy(sweep_rays(axes, world_from_lidar, labeller.origin)))
    inst, cls = labeller.id_tables()  # unit directions: t is the range; a miss is inf, outside every range
    xyz, rng, ring, ids, cat, t = _gather(ans["t_hit"].numpy(), ans["geometry_ids"].numpy(), axes,
                                          directions(lidar)[1], np.empty(0, np.float32) if times is None else times,
                                          inst, cls, np.float32(lidar.min_range_m), np.float32(lidar.max_range_m))
    out = {"xyz": xyz, "range": rng, "ring": ring, "instance": ids, "class_id": cat}
    if times is not None:
        out["time"] = t
    return out


@njit(**JIT)
def _gather(t_hit, gid, axes, ring_of, time_of, lut_inst, lut_cls, lo, hi):
    """The returns with ``lo`` <= range <= ``hi`` (float32 bounds, as numpy compares), in ray order: xyz =
    d · range (float32), range, ring, instance and class (geometry ids clipped onto the tables' last entry, a
    miss), and the time of each where ``time_of`` is not empty. One pass (the pass is memory-bound: threads and
    a counting pass first were slower), into arrays of the rays' count returned cut to the returns'."""
    n = t_hit.shape[0]
    xyz, rng = np.empty((n, 3), np.float32), np.empty(n, np.float32)
    ring, inst, cls = np.empty(n, np.uint16), np.empty(n, np.uint16), np.empty(n, np.uint8)
    timed = time_of.shape[0] > 0
    t = np.empty(n if timed else 0, np.float32)
    last, j = lut_inst.shape[0] - 1, 0
    for k in range(n):
        r = t_hit[k]
        if r >= lo and r <= hi:
            xyz[j, 0], xyz[j, 1], xyz[j, 2] = axes[0, k] * r, axes[1, k] * r, axes[2, k] * r
            rng[j], ring[j] = r, ring_of[k]
            g = min(gid[k], last)
            inst[j], cls[j] = lut_inst[g], lut_cls[g]
            if timed:
                t[j] = time_of[k]
            j += 1
    return xyz[:j], rng[:j], ring[:j], inst[:j], cls[:j], t[:j] if timed else t

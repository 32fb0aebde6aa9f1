"""Motion compensation of sweeping LiDAR scans (``python -m mine_o3d.map
--source lidar``; on by default for timed scans, ``--no-deskew`` off).

A sweeping scan's point is in the LiDAR frame of its own time (docs/dataset-
format.md, LiDAR). Deskewing moves every point into the frame of its scan's
start, from the motion between the poses the map is built from:

- the motion over one scan period is that of consecutive scans' start poses
  (``world_from_lidar``), scaled to one period when they are further apart
  (``--stride``); the last scan takes the one before it;
- within the period the motion is taken as constant: rotation by ``s · ω`` (ω
  the rotation vector of the period's rotation) and translation ``s · t``,
  ``s`` = point time / period (interpolation on SO(3) × R³: a walking head
  moves its centre along a line, not a screw);
- so a point ``p`` at time τ lies at ``R(s) p + s t`` in the start frame.

With ground-truth poses the one error left is the walk's own curvature
within a scan (one period, 0.1 s at 10 Hz): a few millimetres at 10 m for the
bundled walks' head motion.

With drifting poses and a walk with an IMU (``imu:``), the rotation comes from
the IMU's measured gyroscope instead, as LiDAR-inertial front ends deskew: a
drifting prior's rotation over one period carries its drift, a gyroscope's only
its noise and bias. The rates are integrated over the sweep (linear between
samples, midpoint rule, ``GYRO_STEPS`` steps) and taken to the LiDAR frame
through the two mounts; each point takes the step nearest its time. The
translation stays the prior's.
"""

from __future__ import annotations

import numpy as np

from ..core.geometry import se3_inverse_batch

GYRO_STEPS = 200  # integration steps over one sweep: 0.5 ms at 10 Hz


def period_motions(poses: np.ndarray, times: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Per scan, the rotation vector (n, 3) and translation (n, 3) of the motion over one ``period`` from its
    start pose, in its start frame, from consecutive ``poses`` (n, 4, 4) world_from_lidar at ``times``."""
    from scipy.spatial.transform import Rotation

    n = len(poses)
    if n < 2:
        return np.zeros((n, 3)), np.zeros((n, 3))
    rel = se3_inverse_batch(poses[:-1]) @ poses[1:]
    scale = period / np.maximum(np.diff(times), 1e-12)
    rotvec = Rotation.from_matrix(rel[:, :3, :3]).as_rotvec() * scale[:, None]
    trans = rel[:, :3, 3] * scale[:, None]
    return np.vstack([rotvec, rotvec[-1:]]), np.vstack([trans, trans[-1:]])


def deskew(xyz: np.ndarray, time: np.ndarray, period: float, rotvec: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """Points ``xyz`` (n, 3), each in the LiDAR frame at ``time`` (n,) seconds after the scan's start, in the
    frame of the start, under the constant motion (``rotvec``, ``trans``) over one ``period``."""
    from scipy.spatial.transform import Rotation

    s = (np.asarray(time, dtype=np.float64) / period)[:, None]
    if not len(xyz) or not np.any(rotvec) and not np.any(trans):
        return np.asarray(xyz, dtype=np.float64)
    return Rotation.from_rotvec(s * rotvec).apply(xyz) + s * trans


def gyro_rotations(t_imu: np.ndarray, gyro: np.ndarray, lidar_from_imu: np.ndarray, start: float,
                   period: float) -> np.ndarray:
    """(GYRO_STEPS + 1, 3, 3) rotations lidar(start)_from_lidar(start + j · period / GYRO_STEPS) from the
    angular rates ``gyro`` (m, 3) rad/s of the IMU frame at ``t_imu`` (m,) s, through ``lidar_from_imu`` (3, 3)."""
    from scipy.spatial.transform import Rotation

    edges = start + np.linspace(0.0, period, GYRO_STEPS + 1)
    mid = 0.5 * (edges[:-1] + edges[1:])
    w = np.stack([np.interp(mid, t_imu, gyro[:, j]) for j in range(3)], axis=1)
    out = np.empty((GYRO_STEPS + 1, 3, 3))
    out[0] = np.eye(3)
    for j, step in enumerate(Rotation.from_rotvec(w * (period / GYRO_STEPS)).as_matrix()):
        out[j + 1] = out[j] @ step
    return lidar_from_imu @ out @ lidar_from_imu.T


def deskew_rotations(xyz: np.ndarray, time: np.ndarray, period: float, rotations: np.ndarray,
                     trans: np.ndarray) -> np.ndarray:
    """:func:`deskew` with the rotation of each point from ``rotations`` (:func:`gyro_rotations`) at the step
    nearest its time, and the translation ``s · trans``."""
    s = np.asarray(time, dtype=np.float64) / period
    j = np.clip(np.rint(s * (len(rotations) - 1)).astype(np.int64), 0, len(rotations) - 1)
    return np.einsum("nij,nj->ni", rotations[j], np.asarray(xyz, dtype=np.float64)) + s[:, None] * trans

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

Under ground-truth poses (:func:`deskew_knots`) the motion is taken through
every true pose the dataset holds within the sweep: the scan's start, the
camera's frames (``groundtruth.txt`` through the LiDAR's mount) and the next
scan's start, at a constant rate between consecutive ones. The error left is
the head's turning between those poses: on ``trajectories/mapping.yaml`` (20
fps, scans at 10 Hz) about 1 cm at 10 m (against the exact pose of each
column).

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


def deskew_knots(xyz: np.ndarray, time: np.ndarray, start: float, knot_times: np.ndarray,
                 knot_poses: np.ndarray) -> np.ndarray:
    """Points ``xyz`` (n, 3), each in the LiDAR frame at ``start + time``, in the LiDAR frame at ``start``, under
    the motion through the true poses ``knot_poses`` (k, 4, 4) world_from_lidar at ``knot_times`` (k,) s, sorted,
    the first at or before ``start`` and the last at or after the latest point: SO(3) × R³ at a constant rate
    between consecutive knots."""
    rot0, pos0 = _between_knots(np.array([start]), knot_times, knot_poses)
    rot, pos = _between_knots(start + np.asarray(time, dtype=np.float64), knot_times, knot_poses)
    world = np.einsum("nij,nj->ni", rot, np.asarray(xyz, dtype=np.float64)) + pos
    return (world - pos0) @ rot0[0]  # lidar(start)_from_world: rot0ᵀ (world − pos0), row by row


def _between_knots(at: np.ndarray, knot_times: np.ndarray, knot_poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World_from_lidar at times ``at`` (m,) between the knots either side: rotations (m, 3, 3), positions (m, 3)."""
    from scipy.spatial.transform import Rotation

    seg = np.clip(np.searchsorted(knot_times, at, side="right") - 1, 0, len(knot_times) - 2)
    used, back = np.unique(seg, return_inverse=True)  # a sweep spans a few knots: one rotation vector each
    a, b = knot_poses[used], knot_poses[used + 1]
    w = Rotation.from_matrix(np.swapaxes(a[:, :3, :3], 1, 2) @ b[:, :3, :3]).as_rotvec()[back]
    u = ((at - knot_times[seg]) / (knot_times[seg + 1] - knot_times[seg]))[:, None]
    rot = a[back, :3, :3] @ Rotation.from_rotvec(u * w).as_matrix()
    return rot, a[back, :3, 3] + u * (b[back, :3, 3] - a[back, :3, 3])


def true_knots(scan_times: np.ndarray, scan_poses: np.ndarray, frame_times: np.ndarray,
               world_from_camera: np.ndarray, camera_from_lidar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every true world_from_lidar a dataset holds, sorted by time: the scans' starts and the camera's frames
    through the mount (a frame at a scan's start time counted once)."""
    t = np.concatenate([scan_times, frame_times])
    poses = np.concatenate([scan_poses, world_from_camera @ camera_from_lidar])
    order = np.argsort(t, kind="stable")
    t, poses = t[order], poses[order]
    keep = np.concatenate([[True], np.diff(t) > 1e-6])
    return t[keep], poses[keep]

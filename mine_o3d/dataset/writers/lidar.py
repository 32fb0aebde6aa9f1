"""LiDAR files: a scan as a binary PLY (written here, byte for byte, without
Open3D; ``open3d.t.io.read_point_cloud`` reads every attribute) and the scan
poses as a TUM trajectory of ``world_from_lidar``.

A scan's vertex properties: ``x y z`` float32 metres in the LiDAR frame (x
forward, y left, z up), ``range`` float32 metres, ``ring`` int32 (0 = the
lowest channel), ``instance`` int32 (the instance id of the hit, as in the
label maps) and ``class_id`` uint8 (its category id); a sweep's scans add
``time`` float32 (seconds from the scan's start) as the last property, so
readers by name keep working. Open3D's PLY reader has no 16-bit integers,
hence int32 for ring and instance.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ...core.geometry import quat_from_matrix
from .png import write_bytes

PLY_VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("range", "<f4"), ("ring", "<i4"),
                       ("instance", "<i4"), ("class_id", "u1")])
PLY_TIMED = np.dtype(PLY_VERTEX.descr + [("time", "<f4")])  # a sweep's: the firing time, s from the scan's start
_PLY_TYPES = MappingProxyType({"<f4": "float", "<i4": "int", "|u1": "uchar"})


def scan_ply(scan: dict) -> bytes:
    """The bytes of ``scan`` (mine_o3d.sensors.lidar.scan's dict: xyz (n, 3), range, ring, instance, class_id (n,);
    with ``time`` (n,), a sweep's) as a binary little-endian PLY."""
    n, dtype = len(scan["range"]), PLY_TIMED if "time" in scan else PLY_VERTEX
    rows = np.empty(n, dtype)
    xyz = np.asarray(scan["xyz"], dtype=np.float32).reshape(n, 3)
    rows["x"], rows["y"], rows["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    for key in dtype.names[3:]:
        rows[key] = scan[key]
    props = "".join(f"property {_PLY_TYPES[dtype[k].str]} {k}\n" for k in dtype.names)
    timed = ("; time: seconds from the scan's start, each point in the LiDAR frame at its time" if dtype is PLY_TIMED
             else "")
    header = (f"ply\nformat binary_little_endian 1.0\ncomment mine_o3d LiDAR scan: LiDAR frame (x forward, y left, "
              f"z up), metres{timed}\nelement vertex {n}\n{props}end_header\n")
    return header.encode("ascii") + rows.tobytes()


def write_scan_ply(path: Path, scan: dict) -> str:
    """Write ``scan`` as PLY to ``path``; returns the sha256 of the bytes written."""
    data = scan_ply(scan)
    write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def write_lidar_poses(path: Path, times: np.ndarray, world_from_lidar: np.ndarray) -> None:
    """TUM ``timestamp tx ty tz qx qy qz qw`` of each scan (world frame, 9 decimals), as groundtruth.txt."""
    lines = ["# LiDAR scan poses (mine_o3d): world_from_lidar, LiDAR frame x forward, y left, z up",
             "# timestamp tx ty tz qx qy qz qw"]
    for t, m in zip(times, world_from_lidar):
        q = quat_from_matrix(m[:3, :3])
        x, y, z = m[:3, 3]
        lines.append(f"{t:.6f} {x:.9f} {y:.9f} {z:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="ascii")

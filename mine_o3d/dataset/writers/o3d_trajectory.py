"""Open3D's own camera trajectory file (``PinholeCameraTrajectory`` JSON),
readable by ``open3d.io.read_pinhole_camera_trajectory`` and usable as is
with the legacy TSDF volumes and ``RGBDOdometry``.

Open3D's ``PinholeCameraIntrinsic`` follows OpenCV (integer pixel centres), so
the intrinsics written here are camera.json's ``opencv`` ones; extrinsics are
camera_from_world (world → camera), Open3D's convention for this file.
"""

from __future__ import annotations

import errno
import json
from pathlib import Path

import numpy as np
import open3d as o3d

from ...core.geometry import se3_inverse_batch
from ...core.o3d_convert import pinhole_intrinsic
from ...core.types import Intrinsics


def write_open3d_trajectory(path: Path, intr: Intrinsics, world_from_camera: np.ndarray) -> None:
    traj = o3d.camera.PinholeCameraTrajectory()
    intrinsic = pinhole_intrinsic(intr)
    params = []
    for extrinsic in se3_inverse_batch(world_from_camera):
        p = o3d.camera.PinholeCameraParameters()
        p.intrinsic = intrinsic
        p.extrinsic = extrinsic
        params.append(p)
    traj.parameters = params
    ok = o3d.io.write_pinhole_camera_trajectory(str(path), traj)
    try:  # Open3D reports success even when the disk filled up part-way
        ok = ok and len(json.loads(Path(path).read_text(encoding="utf-8"))["parameters"]) == len(params)
    except (OSError, ValueError, KeyError, TypeError):
        ok = False
    if not ok:  # the machine's fault, not the input's: the run keeps its frames
        raise OSError(errno.EIO, "Open3D could not write the whole camera trajectory (is the disk full?)", str(path))

"""A scene in KITTI's odometry layout (``python -m mine_o3d.export kitti``), as the devkit of the KITTI
odometry benchmark describes it: one sequence's folder.

- ``poses.txt`` (KITTI's ``poses/NN.txt``): per frame 12 numbers, the 3×4 row-major pose of camera 0 in the
  first frame's camera coordinates, ``cam0(0)_from_cam0(i) = world_from_camera(0)⁻¹ · world_from_camera(i)``
  (so line 0 is the identity), OpenCV camera axes as KITTI's;
- ``times.txt``: per frame its time in seconds from the first;
- ``calib.txt``: ``P0:`` … ``P3:`` (3×4 projection matrices, row-major) and ``Tr:`` (camera 0 from Velodyne,
  3×4). There is one camera: all four are ``[K | 0]`` of the RGB image (OpenCV's integer pixel centres);
  ``Tr`` is camera_from_lidar;
- ``velodyne/NNNNNN.bin``: float32 ``x y z intensity`` per return, LiDAR frame (x forward, y left, z up, as a
  Velodyne's), intensity 0 (the scans carry none);
- ``image_2/NNNNNN.png``: the RGB frames (the walk's PNG bytes, or its JPEG frames decoded and written as PNG).

Frame NNNNNN of the sequence is a frame with a scan when the walk has a LiDAR (frame ``k · lidar.every``;
for a sweeping LiDAR, the frame taken at scan k's start, whose points are deskewed into the LiDAR frame of
that start: KITTI's scans are motion-compensated), every frame otherwise; ``frames.txt`` names the dataset
frame of each.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from ..core.errors import OutputError
from ..core.geometry import se3_inverse_batch
from ..dataset.reader import read_png
from ..dataset.writers.png import encode_png


def link_or_copy(src: Path, dst: Path) -> None:
    """A hard link to ``src`` at ``dst`` where the file system allows one (the dataset's files are never
    rewritten in place), else a copy."""
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def _row(m: np.ndarray) -> str:
    return " ".join(f"{v:.12e}" for v in np.asarray(m, dtype=np.float64)[:3, :4].reshape(-1))


def kitti_frames(scene) -> tuple[list[int], list[int]]:
    """(the dataset frames the sequence holds, in order; the number of each one's scan). KITTI pairs each scan
    with the image of its index: a LiDAR on its own clock (``lidar.motion_distortion``) pairs scan k with the
    frame taken at its start, and is refused when a scan starts between frames."""
    if scene.lidar is None:
        return list(range(len(scene.times))), []
    if not scene.lidar.get("motion_distortion", False):
        return list(scene.scan_frames), list(scene.scan_frames)
    at = np.searchsorted(scene.times, scene.scan_times - 1e-6)
    at = np.minimum(at, len(scene.times) - 1)
    off = np.abs(scene.times[at] - scene.scan_times) > 1e-6
    if np.any(off):
        k = int(np.argmax(off))
        raise OutputError(f"{scene.root}: LiDAR scan {scene.scan_frames[k]} starts at {scene.scan_times[k]:.6f} s, "
                          "between frames, but KITTI's layout pairs each scan with an image; walk with "
                          "trajectory.fps a multiple of lidar.rate_hz, or export it as rosbag")
    return [int(f) for f in at], list(scene.scan_frames)


def _velodyne(scene, numbers: list[int]):
    """Per scan, float32 ``x y z intensity`` rows; sweeping scans deskewed into the frame of their start
    through the true poses within the sweep (mapping/deskew.py, deskew_knots), as KITTI's scans are
    motion-compensated."""
    from .deskew import deskew_knots, true_knots

    timed = scene.lidar.get("motion_distortion", False)
    if timed:
        knot_times, knot_poses = true_knots(scene.scan_times, scene.scan_poses, scene.times, scene.poses,
                                            np.array(scene.lidar["camera_from_lidar"], dtype=np.float64))
    for k, number in enumerate(numbers):
        scan = scene.scan(number)
        xyzi = np.zeros((len(scan), 4), dtype="<f4")
        xyz = np.stack([scan["x"], scan["y"], scan["z"]], axis=1).astype(np.float64)
        if timed:
            xyz = deskew_knots(xyz, scan["time"], float(scene.scan_times[k]), knot_times, knot_poses)
        xyzi[:, :3] = xyz
        if "intensity" in scan.dtype.names:
            xyzi[:, 3] = scan["intensity"]
        yield xyzi


def write_kitti(scene, folder: Path) -> int:
    """Scene ``scene`` (mine_o3d.mapping.scene_files.ExportScene) in KITTI's layout into ``folder`` (new);
    returns the number of frames."""
    frames, numbers = kitti_frames(scene)
    folder.mkdir(parents=True)
    poses = scene.poses[frames]
    rel = se3_inverse_batch(poses[:1])[0] @ poses
    (folder / "poses.txt").write_text("".join(_row(m) + "\n" for m in rel), encoding="ascii")
    t = scene.times[frames]
    (folder / "times.txt").write_text("".join(f"{v:.9e}\n" for v in t - t[0]), encoding="ascii")
    (folder / "frames.txt").write_text("".join(f"{f:06d}\n" for f in frames), encoding="ascii")
    k = np.array(scene.camera["opencv"]["K"], dtype=np.float64)
    p = np.hstack([k, np.zeros((3, 1))])
    tr = np.array(scene.lidar["camera_from_lidar"]) if scene.lidar is not None else np.eye(4)
    lines = [f"P{i}: {_row(p)}" for i in range(4)] + [f"Tr: {_row(tr)}"]
    (folder / "calib.txt").write_text("\n".join(lines) + "\n", encoding="ascii")
    if scene.lidar is not None:
        (folder / "velodyne").mkdir()
        for i, xyzi in enumerate(_velodyne(scene, numbers)):
            (folder / "velodyne" / f"{i:06d}.bin").write_bytes(xyzi.tobytes())
    if scene.has("rgb"):
        (folder / "image_2").mkdir()
        for i, f in enumerate(frames):
            src, dst = scene.frame_file("rgb", f), folder / "image_2" / f"{i:06d}.png"
            if src.suffix == ".png":
                link_or_copy(src, dst)
            else:
                dst.write_bytes(encode_png(np.ascontiguousarray(read_png(src)[..., ::-1])))
    return len(frames)

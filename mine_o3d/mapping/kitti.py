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

Frame NNNNNN of the sequence is a frame with a scan when the walk has a LiDAR (frame ``k · lidar.every``),
every frame otherwise; ``frames.txt`` names the dataset frame of each.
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


def kitti_frames(scene) -> list[int]:
    """The dataset frames the sequence holds, in order. KITTI pairs each scan with the image of its index, so
    scans on the LiDAR's own clock (``lidar.motion_distortion``) are refused."""
    if scene.lidar is not None and scene.lidar.get("motion_distortion", False):
        raise OutputError(f"{scene.root}: its LiDAR sweeps on its own clock, but KITTI's layout pairs one scan with "
                          "each image; export it as rosbag, or walk with lidar.motion_distortion: false")
    return list(scene.scan_frames) if scene.lidar is not None else list(range(len(scene.times)))


def write_kitti(scene, folder: Path) -> int:
    """Scene ``scene`` (mine_o3d.mapping.scene_files.ExportScene) in KITTI's layout into ``folder`` (new);
    returns the number of frames."""
    frames = kitti_frames(scene)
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
        for i, f in enumerate(frames):
            scan = scene.scan(f)
            xyzi = np.zeros((len(scan), 4), dtype="<f4")
            for j, name in enumerate(("x", "y", "z", "intensity")):
                if name in scan.dtype.names:
                    xyzi[:, j] = scan[name]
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

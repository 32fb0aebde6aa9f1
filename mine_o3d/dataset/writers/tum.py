"""TUM RGB-D style text files: groundtruth.txt and depth.txt / rgb.txt.

groundtruth.txt: ``timestamp tx ty tz qx qy qz qw``, the camera-to-world pose
of the OpenCV optical frame, world coordinates in metres (float64, 9 decimals).
Written by us because Open3D's TUM writer drops the first pose and keeps 6
decimals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...core.geometry import quat_from_matrix


def write_groundtruth(path: Path, times: np.ndarray, world_from_camera: np.ndarray) -> None:
    lines = [
        "# ground truth trajectory (mine_o3d): camera-to-world, OpenCV optical frame",
        "# timestamp tx ty tz qx qy qz qw",
    ]
    for t, m in zip(times, world_from_camera):
        q = quat_from_matrix(m[:3, :3])
        x, y, z = m[:3, 3]
        lines.append(f"{t:.6f} {x:.9f} {y:.9f} {z:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}")
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def write_file_list(path: Path, kind: str, times: np.ndarray, files: list[str]) -> None:
    lines = [f"# {kind} images (mine_o3d)", "# timestamp filename"]
    lines += [f"{t:.6f} {f}" for t, f in zip(times, files)]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")

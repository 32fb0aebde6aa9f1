"""Camera poses in the formats mapping tools read, written and read back from
the formats' own specifications.

- **COLMAP text model** (colmap.github.io/format.html): ``cameras.txt`` (one
  ``PINHOLE`` camera: fx fy cx cy), ``images.txt`` (per image ``IMAGE_ID QW QX
  QY QZ TX TY TZ CAMERA_ID NAME`` — the *world-to-camera* rotation as a
  Hamilton quaternion, w first, and translation — then a line of 2-D points,
  empty here) and ``points3D.txt`` (no points). COLMAP's camera frame is
  OpenCV's and its pixel centres are at +0.5, as ours: K goes over unchanged.
- **nerfstudio / instant-ngp** ``transforms.json``: intrinsics ``fl_x fl_y cx
  cy w h`` (+0.5 pixel centres, as both tools cast rays) and per frame a
  camera-to-world ``transform_matrix`` in the **OpenGL** camera convention (x
  right, y up, z backward): ``c2w_gl = c2w_cv · diag(1, −1, −1, 1)``.

Both hold world coordinates in metres, as groundtruth.txt; numbers are
written with 17 significant digits, so they read back to the last bit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.errors import OutputError
from ..core.geometry import matrix_from_quat, quat_from_matrix, readonly, se3_inverse_batch

CV_TO_GL = readonly(np.diag([1.0, -1.0, -1.0, 1.0]))  # flips camera y and z: OpenCV optical frame ↔ OpenGL camera


def _g(x: float) -> str:
    return f"{float(x):.17g}"


def write_colmap(folder: Path, K: np.ndarray, width: int, height: int, names: list[str],
                 world_from_camera: np.ndarray) -> list[Path]:
    """COLMAP's text model of one camera and ``names``' poses into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    cam = ["# Camera list with one line of data per camera:", "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
           "# Number of cameras: 1", f"1 PINHOLE {width} {height} " + " ".join(map(_g, (K[0, 0], K[1, 1], K[0, 2],
                                                                                      K[1, 2])))]
    img = ["# Image list with two lines of data per image:",
           "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME", "#   POINTS2D[] as (X, Y, POINT3D_ID)",
           f"# Number of images: {len(names)}, mean observations per image: 0"]
    for i, (name, m) in enumerate(zip(names, se3_inverse_batch(np.asarray(world_from_camera))), 1):
        q = quat_from_matrix(m[:3, :3])  # (x, y, z, w)
        img.append(" ".join([str(i)] + [_g(v) for v in (q[3], q[0], q[1], q[2], *m[:3, 3])] + ["1", name]))
        img.append("")
    pts = ["# 3D point list with one line of data per point:",
           "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)", "# Number of points: 0"]
    paths = [folder / "cameras.txt", folder / "images.txt", folder / "points3D.txt"]
    for p, lines in zip(paths, (cam, img, pts)):
        p.write_text("\n".join(lines) + "\n", encoding="ascii")
    return paths


def read_colmap(folder: Path) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(K, image names, world_from_camera (n, 4, 4)) of a COLMAP text model with one PINHOLE camera."""
    cams = _data_lines(folder / "cameras.txt")
    if len(cams) != 1 or cams[0].split()[1] != "PINHOLE":
        raise OutputError(f"{folder / 'cameras.txt'}: expected one PINHOLE camera")
    fx, fy, cx, cy = (float(v) for v in cams[0].split()[4:8])
    lines = (folder / "images.txt").read_text(encoding="ascii").splitlines()
    lines = [ln for ln in lines if not ln.startswith("#")]
    names, poses = [], []
    for head in lines[0::2]:  # every image is a pose line and a 2-D points line
        v = head.split()
        m = np.eye(4)
        m[:3, :3] = matrix_from_quat(np.array([float(v[2]), float(v[3]), float(v[4]), float(v[1])]))
        m[:3, 3] = [float(x) for x in v[5:8]]
        names.append(v[9])
        poses.append(m)
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), names, se3_inverse_batch(np.array(poses))


def _data_lines(path: Path) -> list[str]:
    return [ln for ln in path.read_text(encoding="ascii").splitlines() if ln.strip() and not ln.startswith("#")]


def write_transforms(path: Path, K: np.ndarray, width: int, height: int, files: list[str],
                     world_from_camera: np.ndarray, depth_files: list[str] | None = None,
                     depth_scale: float | None = None) -> None:
    """nerfstudio / instant-ngp ``transforms.json``; ``files`` relative to its folder."""
    frames = []
    for i, (f, m) in enumerate(zip(files, np.asarray(world_from_camera))):
        fr = {"file_path": f, "transform_matrix": (m @ CV_TO_GL).tolist()}
        if depth_files is not None:
            fr["depth_file_path"] = depth_files[i]
        frames.append(fr)
    doc = {"camera_model": "OPENCV", "fl_x": float(K[0, 0]), "fl_y": float(K[1, 1]), "cx": float(K[0, 2]),
           "cy": float(K[1, 2]), "w": int(width), "h": int(height), "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
           "camera_convention": "transform_matrix: camera-to-world, OpenGL camera axes (x right, y up, z backward)",
           "frames": frames}
    if depth_scale is not None:
        doc["depth_unit_scale_factor"] = 1.0 / depth_scale  # nerfstudio: depth PNG value × this = metres
    path.write_text(json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n", encoding="utf-8")


def read_transforms(path: Path) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(K, file paths, world_from_camera (n, 4, 4) in the OpenCV frame) of a transforms.json."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    k = np.array([[doc["fl_x"], 0, doc["cx"]], [0, doc["fl_y"], doc["cy"]], [0, 0, 1.0]])
    poses = np.array([np.array(fr["transform_matrix"]) @ CV_TO_GL for fr in doc["frames"]])
    return k, [fr["file_path"] for fr in doc["frames"]], poses

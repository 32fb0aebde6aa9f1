"""What one scene of a finished dataset holds, read back for the exports (``python -m mine_o3d.export``):
the camera, its poses and frame files, the LiDAR scans and their poses, and the IMU's samples, each only
where the walk wrote it. Poses are in world coordinates (metres, float64), as the files hold them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ..core.errors import OutputError
from ..dataset.reader import read_json
from .poses import read_lidar_list, read_tum

_PLY_TYPES = MappingProxyType({"float": "<f4", "double": "<f8", "int": "<i4", "uint": "<u4", "short": "<i2",
                               "ushort": "<u2", "uchar": "u1", "char": "i1"})


@dataclass(frozen=True)
class ExportScene:
    """``camera``: camera.json; ``times`` (n,) s and ``poses`` (n, 4, 4) world_from_camera of groundtruth.txt;
    ``lidar``: lidar.json or None, with ``scan_times``, ``scan_poses`` (world_from_lidar) and ``scan_frames``;
    ``imu``: imu.json or None."""

    root: Path
    name: str
    camera: dict
    times: np.ndarray
    poses: np.ndarray
    lidar: dict | None
    scan_times: np.ndarray
    scan_poses: np.ndarray
    scan_frames: tuple
    imu: dict | None

    def frame_file(self, folder: str, f: int) -> Path | None:
        """Frame ``f``'s file in ``folder`` (rgb: .png or .jpg), or None where the walk wrote none."""
        for ext in ((".png", ".jpg") if folder == "rgb" else (".png",)):
            p = self.root / folder / f"{f:06d}{ext}"
            if p.is_file():
                return p
        return None

    def has(self, folder: str) -> bool:
        return (self.root / folder).is_dir()

    def scan(self, f: int) -> np.ndarray:
        """The structured array of frame ``f``'s scan (lidar/<frame>.ply: x y z range ring instance class_id, and
        any other property the scan carries)."""
        return read_ply(self.root / "lidar" / f"{f:06d}.ply")

    def imu_samples(self) -> tuple[list[str], np.ndarray]:
        """imu.csv's column names and (m, columns) float64 rows."""
        return read_imu_csv(self.root / "imu.csv")


def read_imu_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """An imu.csv's column names and (m, columns) float64 rows (docs/dataset-format.md, IMU)."""
    lines = Path(path).read_text(encoding="ascii").splitlines()
    try:
        rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]], dtype=np.float64)
    except ValueError:
        raise OutputError(f"{path}: not a mine_o3d IMU file (numbers after one header line); re-run the "
                          "walk") from None
    names = lines[0].split(",") if lines else []
    if rows.ndim != 2 or rows.shape[1] != len(names):
        raise OutputError(f"{path}: rows do not match the header's {len(names)} columns; re-run the walk")
    return names, rows


def read_ply(path: Path) -> np.ndarray:
    """A binary little-endian PLY of one vertex element (as mine_o3d writes scans) → structured array."""
    data = Path(path).read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise OutputError(f"{path}: not a PLY file; re-run the walk")
    head = data[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in head:
        raise OutputError(f"{path}: not a binary little-endian PLY (as mine_o3d writes scans); re-run the walk")
    fields, n = [], 0
    for line in head:
        w = line.split()
        if w[:2] == ["element", "vertex"]:
            n = int(w[2])
        elif w[:1] == ["property"] and len(w) == 3 and w[1] in _PLY_TYPES:
            fields.append((w[2], _PLY_TYPES[w[1]]))
    dtype = np.dtype(fields)
    body = data[end + len(b"end_header\n"):]
    if len(body) != n * dtype.itemsize:
        raise OutputError(f"{path}: {len(body)} bytes of vertices, expected {n} × {dtype.itemsize}; re-run the walk")
    return np.frombuffer(body, dtype=dtype, count=n)


def _scans(root: Path) -> tuple[dict | None, np.ndarray, np.ndarray, tuple]:
    if not (root / "lidar.json").is_file():
        return None, np.zeros(0), np.zeros((0, 4, 4)), ()
    times, poses, frames = read_lidar_list(root)
    return read_json(root / "lidar.json"), times, poses, frames


def load_export_scene(out: Path, name: str | None) -> ExportScene:
    """Scene ``name`` (default: the first) of dataset ``out``."""
    out = Path(out)
    if not (out / "dataset.json").is_file():
        raise OutputError(f"{out}: not a mine_o3d dataset (no dataset.json); pass the --out of a walk")
    names = sorted(p.name for p in (out / "scenes").glob("scene_*") if p.is_dir())
    name = name or (names[0] if names else "scene_000")
    root = out / "scenes" / name
    if not (root / "camera.json").is_file():
        raise OutputError(f"{root}: no such scene in the dataset (scenes: {', '.join(names) or 'none'}); pass "
                          "--scene NAME")
    times, poses = read_tum(root / "groundtruth.txt")
    lidar, scan_times, scan_poses, frames = _scans(root)
    imu = read_json(root / "imu.json") if (root / "imu.json").is_file() else None
    return ExportScene(root, name, read_json(root / "camera.json"), times, poses, lidar, scan_times, scan_poses,
                       frames, imu)

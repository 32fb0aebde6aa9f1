"""The LiDAR of a run (the config's ``lidar:``): the sensor it describes, the
frames it scans, the raycasting scene it casts into and its scene files.

A scan is part of its frame's unit of work: cast from the frame's pose through
the extrinsic (``world_from_lidar = world_from_camera · camera_from_lidar``),
written and committed with the frame's other files, so resume, ``--workers``
and Ray give the same bytes as for every other file of a frame.

The LiDAR sees all around, farther than the camera's view range: with culling
(``tunnel.cull_segment_m``) it casts into a raycasting scene of its own whose
window of stretches is sized by its ``max_range_m`` (plus the mount's offset
from the camera), so culling never cuts what it sees; without culling it
shares the camera's scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import Config
from .config.lidar import LidarConfig
from .label import Labeller
from .lidar import HELMET, PRESETS, Lidar
from .types import Intrinsics, Scene
from .writers.files import write_json
from .writers.lidar import PLY_VERTEX, write_lidar_poses

DEFAULT_PRESET = 16


def sensor_of(lc: LidarConfig) -> Lidar:
    """The LiDAR ``lc`` describes: its channels from the preset, ``elevations_deg`` or ``vertical_fov_deg`` with
    ``channels``; every other key left null from the preset (16 channels without one)."""
    base = PRESETS[str(lc.preset or DEFAULT_PRESET)]
    name, elevations = base.name, base.elevations_deg
    if lc.elevations_deg is not None:
        name, elevations = "custom", tuple(float(e) for e in lc.elevations_deg)
    elif lc.vertical_fov_deg is not None:
        lo, hi = lc.vertical_fov_deg
        name, elevations = "custom", tuple(float(e) for e in np.linspace(lo, hi, lc.channels))

    def pick(value, default):
        return float(default if value is None else value)

    return Lidar(name, elevations, pick(lc.azimuth_step_deg, base.azimuth_step_deg),
                 pick(lc.min_range_m, base.min_range_m), pick(lc.max_range_m, base.max_range_m),
                 pick(lc.rate_hz, base.rate_hz))


def camera_from_lidar(lc: LidarConfig) -> np.ndarray:
    """(4, 4) float64 extrinsic: the config's, or the helmet mount."""
    return HELMET.copy() if lc.extrinsic is None else np.array(lc.extrinsic, dtype=np.float64)


def scan_frames(lc: LidarConfig, frames: int) -> list[int]:
    """The frames that have a scan: every ``lc.every``-th from the first."""
    return list(range(0, frames, lc.every))


def lidar_labeller(cfg: Config, scene: Scene, threads: int = 0) -> Labeller | None:
    """A raycasting scene culled to what the LiDAR can reach, or None without culling (the LiDAR then casts
    into the camera's whole scene)."""
    if cfg.tunnel.cull_segment_m is None:
        return None
    lc = cfg.lidar
    reach = sensor_of(lc).max_range_m + float(np.linalg.norm(camera_from_lidar(lc)[:3, 3]))
    one_ray = Intrinsics(1, 1, 1.0, 1.0, 0.5, 0.5)  # one ray along the axis: the culling reach is max_range itself
    return Labeller(scene, one_ray, (1, 1), max_range=reach, cull_segment=cfg.tunnel.cull_segment_m, threads=threads)


def lidar_record(cfg: Config, lidar: Lidar, scans: int) -> dict:
    """lidar.json: the sensor, its mount and what its files hold."""
    lc = cfg.lidar
    return {
        "name": lidar.name, "channels": lidar.channels, "elevations_deg": list(lidar.elevations_deg),
        "azimuth_step_deg": lidar.azimuth_step_deg, "azimuths": lidar.azimuths, "min_range_m": lidar.min_range_m,
        "max_range_m": lidar.max_range_m, "rate_hz": lidar.rate_hz, "every": lc.every, "scans": scans,
        "camera_from_lidar": camera_from_lidar(lc).tolist(),
        "frame": "LiDAR frame: x forward, y left, z up, metres; ring 0 is the lowest channel; azimuth 0 along +x, "
                 "counter-clockwise seen from above",
        "scan_files": "lidar/<frame>.ply: binary PLY, one vertex per return, properties "
                      + " ".join(PLY_VERTEX.names) + " (x y z in the LiDAR frame; instance and class_id as the label "
                      "maps)",
        "pose_convention": "lidar_poses.txt: world_from_lidar = world_from_camera · camera_from_lidar, TUM "
                           "(timestamp tx ty tz qx qy qz qw), world coordinates",
        "timing": "a scan is cast at once from its frame's pose and timestamp (no motion distortion)",
    }


def write_lidar_files(cfg: Config, sdir: Path, times: np.ndarray, world_from_camera: np.ndarray) -> list[Path]:
    """lidar/ (the folder), lidar.json, lidar_poses.txt and lidar.txt of one scene; returns the files written."""
    lidar, frames = sensor_of(cfg.lidar), scan_frames(cfg.lidar, len(times))
    (sdir / "lidar").mkdir(exist_ok=True)
    written = [sdir / "lidar.json", sdir / "lidar_poses.txt", sdir / "lidar.txt"]
    write_json(written[0], lidar_record(cfg, lidar, len(frames)), indent=2)
    write_lidar_poses(written[1], times[frames], world_from_camera[frames] @ camera_from_lidar(cfg.lidar))
    lines = ["# LiDAR scans (mine_o3d)", "# timestamp filename"]
    lines += [f"{times[f]:.6f} lidar/{f:06d}.ply" for f in frames]
    written[2].write_text("\n".join(lines) + "\n", encoding="ascii")
    return written

"""LiDAR scans (the config's ``lidar:``): ``lidar/<frame>.ply`` per scanned
frame, ``lidar.json`` (the sensor, its mount, what its files hold),
``lidar_poses.txt`` and ``lidar.txt``.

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

from ..config.lidar import Lidar, camera_from_lidar, sensor_of
from ..core.types import Intrinsics
from ..dataset.writers.files import write_json
from ..dataset.writers.lidar import PLY_VERTEX, write_lidar_poses, write_scan_ply
from .base import Frame, Product


def scan_frames(lc, frames: int) -> list[int]:
    """The frames that have a scan: every ``lc.every``-th from the first."""
    return list(range(0, frames, lc.every))


def lidar_record(cfg, lidar: Lidar, scans: int) -> dict:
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


class LidarScans(Product):
    name = "lidar"
    key = "lidar"
    doc = "`scenes/<s>/lidar/<frame>.ply` labelled returns, `lidar.json`, `lidar_poses.txt`, `lidar.txt`"
    order = 60

    def __init__(self, cfg, info):
        super().__init__(cfg, info)
        self.sensor, self.mount = sensor_of(cfg.lidar), camera_from_lidar(cfg.lidar)
        self._labeller = None  # its own culled raycasting scene, made on the first scan (None: the camera's)
        self._frames = frozenset(scan_frames(cfg.lidar, cfg.trajectory.frames))

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.lidar is not None

    def folders(self) -> tuple[str, ...]:
        return (f"{self.info.scene_dir()}/lidar",)

    def scene_files(self, tmp: Path, variation) -> list[str]:
        times, poses = variation.walk.times, variation.walk.world_from_camera
        frames, s = scan_frames(self.cfg.lidar, len(times)), self.info.scene_dir()
        sdir = Path(tmp) / s
        write_json(sdir / "lidar.json", lidar_record(self.cfg, self.sensor, len(frames)), indent=2)
        write_lidar_poses(sdir / "lidar_poses.txt", times[frames], poses[frames] @ self.mount)
        lines = ["# LiDAR scans (mine_o3d)", "# timestamp filename"]
        lines += [f"{times[f]:.6f} lidar/{f:06d}.ply" for f in frames]
        (sdir / "lidar.txt").write_text("\n".join(lines) + "\n", encoding="ascii")
        return [f"{s}/lidar.json", f"{s}/lidar_poses.txt", f"{s}/lidar.txt"]

    def labeller(self, work):
        """A raycasting scene culled to what the LiDAR can reach, or the camera's (it is not culled)."""
        if self.cfg.tunnel.cull_segment_m is None:
            return work.labeller
        if self._labeller is None:
            from ..sensors.raycast import Labeller

            reach = self.sensor.max_range_m + float(np.linalg.norm(self.mount[:3, 3]))
            one_ray = Intrinsics(1, 1, 1.0, 1.0, 0.5, 0.5)  # one ray along the axis: the culling reach is max_range
            self._labeller = Labeller(work.scene, one_ray, (1, 1), max_range=reach,
                                      cull_segment=self.cfg.tunnel.cull_segment_m, threads=work.threads)
        self._labeller.threads = work.threads
        return self._labeller

    def prepare(self, work, f: int) -> None:
        if self.cfg.tunnel.cull_segment_m is not None:
            self.labeller(work).prepare(work.traj.world_from_camera[f] @ self.mount, float(work.traj.stations[f]))

    def capture(self, work, f: int) -> dict:
        if f not in self._frames:
            return {}
        from ..sensors.lidar import scan

        pose, lab = work.traj.world_from_camera[f] @ self.mount, self.labeller(work)
        if lab is not work.labeller:
            lab.prepare(pose, float(work.traj.stations[f]))
        return {"lidar": scan(lab, pose, self.sensor)}

    def write(self, frame: Frame) -> dict[str, str]:
        if "lidar" not in frame.maps:
            return {}
        rel = f"{self.info.scene_dir()}/lidar/{frame.stem}.ply"
        return {rel: write_scan_ply(self.info.tmp / rel, frame.maps["lidar"])}


PRODUCT = LidarScans

"""LiDAR scans (the config's ``lidar:``): ``lidar/<scan>.ply`` per scan of a
sweeping LiDAR (``lidar/<frame>.ply`` per scanned frame with
``motion_distortion: false``), ``lidar.json`` (the sensor, its mount, what its
files hold), ``lidar_poses.txt`` and ``lidar.txt``.

A sweeping LiDAR scans on its own clock: scan k starts k / rate_hz s into the
walk (every scan whose sweep ends within the walk), and each of its azimuth
columns is cast from the head's pose at its own time
(:class:`mine_o3d.scene.trajectory.WalkClock`, through the extrinsic
``world_from_lidar = world_from_camera · camera_from_lidar``). Scan k belongs
to the unit of work of the frame during which it starts (frame f spans
[f / fps, (f + 1) / fps)): cast, written and committed with that frame's other
files. Its poses are functions of time alone, so resume, ``--workers`` and Ray
give the same bytes as for every other file of a frame. Without motion
distortion a scan is cast at once from its frame's pose, at every
``every``-th frame.

The LiDAR sees all around, farther than the camera's view range: with culling
(``tunnel.cull_segment_m``) it casts into a raycasting scene of its own whose
window of stretches is sized by its ``max_range_m`` (plus the mount's offset
from the camera, plus the walk of one sweep), so culling never cuts what it
sees; without culling it shares the camera's scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config.lidar import Lidar, camera_from_lidar, scan_frame, sensor_of, sweep_starts
from ..core.types import Intrinsics
from ..dataset.writers.files import write_json
from ..dataset.writers.lidar import PLY_TIMED, PLY_VERTEX, write_lidar_poses, write_scan_ply
from .base import Frame, Product


def scan_frames(lc, frames: int) -> list[int]:
    """The frames that have a one-pose scan: every ``lc.every``-th from the first."""
    return list(range(0, frames, lc.every))


def lidar_record(cfg, lidar: Lidar, scans: int) -> dict:
    """lidar.json: the sensor, its mount and what its files hold."""
    lc = cfg.lidar
    rec = {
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
    if not lc.motion_distortion:
        return rec
    del rec["every"]
    return rec | {
        "motion_distortion": True, "sweep_s": 1.0 / lidar.rate_hz,
        "scan_files": "lidar/<scan>.ply (scan index, 6 digits): binary PLY, one vertex per return, properties "
                      + " ".join(PLY_TIMED.names) + " (x y z in the LiDAR frame at the point's time; instance and "
                      "class_id as the label maps; time in seconds from the scan's start)",
        "pose_convention": "lidar_poses.txt: world_from_lidar at each scan's start = world_from_camera · "
                           "camera_from_lidar, TUM (timestamp tx ty tz qx qy qz qw), world coordinates",
        "timing": "scan k starts k / rate_hz s into the walk; column j (azimuth j · azimuth_step_deg) fires "
                  "j / (azimuths · rate_hz) s after it, from the head's pose at that time (one pose per column)",
    }


class LidarScans(Product):
    name = "lidar"
    key = "lidar"
    doc = ("`scenes/<s>/lidar/<scan>.ply` labelled, timed returns (`<frame>.ply` without motion distortion), "
           "`lidar.json`, `lidar_poses.txt`, `lidar.txt`")
    order = 60

    def __init__(self, cfg, info):
        super().__init__(cfg, info)
        self.sensor, self.mount = sensor_of(cfg.lidar), camera_from_lidar(cfg.lidar)
        self._labeller = None  # its own culled raycasting scene, made on the first scan (None: the camera's)
        self._clock = None  # the walk as a function of time (a sweep's), made on first use
        tr = cfg.trajectory
        self.sweeping = cfg.lidar.motion_distortion
        self._frames = frozenset(() if self.sweeping else scan_frames(cfg.lidar, tr.frames))
        self.starts = sweep_starts(self.sensor.rate_hz, tr.frames, tr.fps) if self.sweeping else np.zeros(0)
        self._scans_of: dict[int, list[int]] = {}  # frame → the scans that start during it
        for k, f in enumerate(scan_frame(self.starts, tr.fps).tolist()):
            self._scans_of.setdefault(f, []).append(k)

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.lidar is not None

    def folders(self) -> tuple[str, ...]:
        return (f"{self.info.scene_dir()}/lidar",)

    def clock(self, variation):
        """The variation's walk as a function of time."""
        if self._clock is None:
            from ..core.seeds import STREAM_TRAJECTORY
            from ..scene.trajectory import HeadNoise, WalkClock

            noise = HeadNoise(self.cfg.seed, variation.index, STREAM_TRAJECTORY)  # the walk's own (variation.py)
            self._clock = WalkClock(self.cfg.trajectory, variation.scene.samples, noise)
        return self._clock

    def scene_files(self, tmp: Path, variation) -> list[str]:
        s = self.info.scene_dir()
        sdir = Path(tmp) / s
        if self.sweeping:
            times, names = self.starts, [f"lidar/{k:06d}.ply" for k in range(len(self.starts))]
            poses = self.clock(variation).world_from_camera(times, self.mount)
        else:
            frames = scan_frames(self.cfg.lidar, len(variation.walk.times))
            times, poses = variation.walk.times[frames], variation.walk.world_from_camera[frames] @ self.mount
            names = [f"lidar/{f:06d}.ply" for f in frames]
        write_json(sdir / "lidar.json", lidar_record(self.cfg, self.sensor, len(names)), indent=2)
        write_lidar_poses(sdir / "lidar_poses.txt", times, poses)
        lines = ["# LiDAR scans (mine_o3d)", "# timestamp filename"]
        lines += [f"{t:.6f} {name}" for t, name in zip(times, names)]
        (sdir / "lidar.txt").write_text("\n".join(lines) + "\n", encoding="ascii")
        return [f"{s}/lidar.json", f"{s}/lidar_poses.txt", f"{s}/lidar.txt"]

    def labeller(self, work):
        """A raycasting scene culled to what the LiDAR can reach, or the camera's (it is not culled)."""
        if self.cfg.tunnel.cull_segment_m is None:
            return work.labeller
        if self._labeller is None:
            from ..sensors.raycast import Labeller

            reach = self.sensor.max_range_m + float(np.linalg.norm(self.mount[:3, 3]))
            if self.sweeping:  # the head walks on during a sweep; its window is chosen at the sweep's start
                reach += self.cfg.trajectory.speed_mps / self.sensor.rate_hz
            one_ray = Intrinsics(1, 1, 1.0, 1.0, 0.5, 0.5)  # one ray along the axis: the culling reach is max_range
            self._labeller = Labeller(work.scene, one_ray, (1, 1), max_range=reach,
                                      cull_segment=self.cfg.tunnel.cull_segment_m, threads=work.threads)
        self._labeller.threads = work.threads
        return self._labeller

    def sweep_poses(self, work, k: int) -> np.ndarray:
        """(azimuths, 4, 4) world_from_lidar of scan ``k``'s columns, at their firing times."""
        from ..sensors.lidar import column_times

        return self.clock(work.variation).world_from_camera(self.starts[k] + column_times(self.sensor)[0], self.mount)

    def prepare(self, work, f: int) -> None:
        if self.cfg.tunnel.cull_segment_m is None:
            return
        if not self.sweeping:
            self.labeller(work).prepare(work.traj.world_from_camera[f] @ self.mount, float(work.traj.stations[f]))
        elif f in self._scans_of:
            k = self._scans_of[f][0]
            pose = self.clock(work.variation).world_from_camera(self.starts[k : k + 1], self.mount)[0]
            self.labeller(work).prepare(pose, float(self._clock.stations(self.starts[k])))

    def capture(self, work, f: int) -> dict:
        if self.sweeping:
            return self._sweeps(work, f)
        if f not in self._frames:
            return {}
        from ..sensors.lidar import scan

        pose, lab = work.traj.world_from_camera[f] @ self.mount, self.labeller(work)
        if lab is not work.labeller:
            lab.prepare(pose, float(work.traj.stations[f]))
        return {"lidar": scan(lab, pose, self.sensor)}

    def _sweeps(self, work, f: int) -> dict:
        """The sweeps that start during frame ``f``: {"lidar_sweeps": [(scan index, returns), …]}."""
        if f not in self._scans_of:
            return {}
        from ..sensors.lidar import sweep

        out, lab = [], self.labeller(work)
        for k in self._scans_of[f]:
            poses = self.sweep_poses(work, k)
            if lab is not work.labeller:
                lab.prepare(poses[0], float(self._clock.stations(self.starts[k])))
            out.append((k, sweep(lab, poses, self.sensor)))
        return {"lidar_sweeps": out}

    def write(self, frame: Frame) -> dict[str, str]:
        s, out = self.info.scene_dir(), {}
        if "lidar" in frame.maps:
            rel = f"{s}/lidar/{frame.stem}.ply"
            out[rel] = write_scan_ply(self.info.tmp / rel, frame.maps["lidar"])
        for k, returns in frame.maps.get("lidar_sweeps", ()):
            rel = f"{s}/lidar/{k:06d}.ply"
            out[rel] = write_scan_ply(self.info.tmp / rel, returns)
        return out


PRODUCT = LidarScans

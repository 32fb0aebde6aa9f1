"""The work of one scene variation: its raycaster (and renderer) and the
frames made from them, the unit of work every backend runs.

A process holds one :class:`SceneWork` at a time, in its :class:`WorkCache`.
"""

from __future__ import annotations

import os
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from .config import Config
from .finish import FrameContext, finish_frame
from .label import Labeller
from .lens import lens_of
from .records import record_path
from .sensors import from_config
from .variation import Variation, build_variation


@dataclass
class Timer:
    """Seconds per stage, summed."""

    seconds: dict = field(default_factory=lambda: defaultdict(float))

    def add(self, stage: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.seconds[stage] += t1 - t0
        return t1

    def merge(self, seconds: dict) -> None:
        """Add another timer's seconds (e.g. a unit of work's) to these."""
        for stage, sec in seconds.items():
            self.seconds[stage] += sec

    def take(self) -> dict:
        """The seconds so far, as a plain dict; the timer starts again from zero."""
        out = dict(self.seconds)
        self.seconds.clear()
        return out


class SceneWork:
    """Everything one scene variation needs to make frames. The raycaster
    (and the renderer, with ``render``) start on first use, so building one
    only to read its scene and walk costs neither. ``threads``: raycast
    threads (0 = every core)."""

    def __init__(self, cfg: Config, variation: Variation, *, render: bool, threads: int = 0):
        self.timer = Timer()
        self.variation = variation
        self.cfg, self.v = cfg, variation.index
        self.intr, self.scene, self.traj = variation.intrinsics, variation.scene, variation.walk
        self.lens = lens_of(cfg, self.intr)  # None for a pinhole; its tables are made once, on first use
        by_name = self.scene.classes.by_name
        self.category_of = {obj.id: by_name[obj.class_name].id for obj in self.scene.objects}
        self.thing_ids = [obj.id for obj in self.scene.objects if by_name[obj.class_name].isthing]
        self._render = render
        self._threads = threads
        self.labeller: Labeller | None = None
        self.renderer = None
        self.lidar = None  # (Lidar, camera_from_lidar, frames scanned) with a lidar: section
        if cfg.lidar is not None:
            from .lidar_scans import camera_from_lidar, scan_frames, sensor_of

            self.lidar = (sensor_of(cfg.lidar), camera_from_lidar(cfg.lidar),
                          frozenset(scan_frames(cfg.lidar, len(self.traj.times))))
        self.lidar_labeller: Labeller | None = None  # the LiDAR's own culled scene (None: it shares the camera's)
        self.camera = None  # a camera_model.CameraFx when an effect of camera.sensor or camera.haze is on

    @classmethod
    def build(cls, cfg: Config, v: int, config_path: str | None = None, *, render: bool, threads: int = 0) -> SceneWork:
        """Build variation ``v`` (its scene and walk, timed as ``scene``)."""
        t0 = time.perf_counter()
        work = cls(cfg, build_variation(cfg, v, config_path), render=render, threads=threads)
        work.timer.add("scene", t0)
        return work

    @property
    def threads(self) -> int:
        return self._threads

    @threads.setter
    def threads(self, n: int) -> None:
        self._threads = n
        for lab in (self.labeller, self.lidar_labeller):
            if lab is not None:
                lab.threads = n

    def start(self) -> None:
        """Raycasting scene (and renderer): only where frames are made."""
        if self.labeller is not None:
            return
        cfg, o = self.cfg, self.cfg.outputs
        t0 = time.perf_counter()
        self.labeller = Labeller(self.scene, self.intr, cfg.grid, normals=o.normals, supersample=cfg.camera.supersample,
                                 max_range=cfg.camera.max_depth_m, cull_segment=cfg.tunnel.cull_segment_m,
                                 threads=self._threads, lens=self.lens)
        if self.lidar is not None:
            from .lidar_scans import lidar_labeller

            self.lidar_labeller = lidar_labeller(cfg, self.scene, self._threads)
        t0 = self.timer.add("raycast_setup", t0)
        if self._render:
            from .render import renderer_for

            self.renderer = renderer_for(cfg, self.scene, self.v, plan=self.labeller.cull)
            if self.lens is not None:
                self.lens.maps  # noqa: B018 - the remap's table, made with the set-up
            self.camera = self._camera_model()
            self.timer.add("render_setup", t0)

    def _camera_model(self):
        """The RGB camera of camera.sensor and camera.haze, through the lens if there is one; None when every
        effect is off."""
        from .camera_model import CameraFx

        c, vary = self.cfg.camera, self.cfg.randomise.exposure_varies
        lamp = self.renderer.lighting.cap_lamp_color  # the variation's (randomise.cap_lamp_kelvin): the haze's light
        fx = CameraFx(c.sensor, c.haze, self.intr, lamp_color=lamp, vary_exposure=vary)
        if not fx.on or self.lens is None:
            return fx if fx.on else None
        from .lens import jacobian

        rays = self.lens.directions(self.intr.width, self.intr.height)
        return CameraFx(c.sensor, c.haze, self.intr, lamp_color=lamp, rays=rays,
                        jacobian=jacobian(self.lens.coeffs, rays[..., 0], rays[..., 1]), vary_exposure=vary)

    def prepare(self, f: int) -> None:
        """Raycasting scene (and renderer) ready for frame ``f``, ahead of it:
        set-up work, timed as raycast_setup and kept out of the frame."""
        self.start()
        t0 = time.perf_counter()
        self.labeller.prepare(self.traj.world_from_camera[f], float(self.traj.stations[f]))
        if self.lidar_labeller is not None:
            self.lidar_labeller.prepare(self.traj.world_from_camera[f] @ self.lidar[1], float(self.traj.stations[f]))
        self.timer.add("raycast_setup", t0)

    def context(self, tmp: Path, key: str) -> FrameContext:
        cfg, o = self.cfg, self.cfg.outputs
        record_path(tmp, self.scene.name, 0).parent.mkdir(parents=True, exist_ok=True)
        return FrameContext(
            tmp=str(tmp), scene=self.scene.name, variation=self.v, width=self.intr.width, height=self.intr.height,
            key=key, labels=o.labels, depth=o.depth, normals=o.normals, coverage=o.coverage, rgb=o.rgb, coco=o.coco,
            panoptic=o.panoptic, polygons=o.polygons, min_area_px=o.min_area_px, png_level=o.png_compression,
            depth_scale=cfg.camera.depth_scale, max_depth_m=cfg.camera.max_depth_m,
            category_of=dict(self.category_of), thing_ids=tuple(self.thing_ids),
            void_ids=tuple(o.id for o in self.scene.objects if not self.scene.classes.by_name[o.class_name].labelled),
            sensor=from_config(cfg.camera.depth_sensor), seed=cfg.seed,
            grid_k=tuple(map(tuple, self.intr.scaled(*cfg.grid).matrix.tolist())), jpeg_quality=o.jpeg_quality)

    def maps(self, f: int) -> dict:
        """Raycast (and render) frame ``f``: the maps :func:`finish_frame` turns into files."""
        cfg, timer = self.cfg, self.timer
        pose = self.traj.world_from_camera[f]
        t0 = time.perf_counter()
        labels = self.labeller.cast(pose, station=float(self.traj.stations[f]))
        t0 = timer.add("raycast", t0)
        maps = {"instance": labels.instance, "class_id": labels.class_id, "depth": labels.depth,
                "normals": labels.normals, "coverage": labels.coverage}
        if self.renderer is not None:
            if self.labeller.cull is not None:  # the stretches the raycast used for this pose
                self.renderer.show_window(*self.labeller.window)
            if cfg.randomise.per_frame:  # drawn from the frame's own stream: any worker, any order, same light
                from .scene.randomise import cap_lamp_scale

                self.renderer.set_cap_lamp(cap_lamp_scale(cfg, self.v, f))
            far = 2.0 * cfg.camera.max_depth_m + 100.0
            if self.lens is None:
                maps["rgb"] = self.renderer.render(self.intr, pose, far=far)
            else:  # a wide pinhole render, remapped through the lens
                maps["rgb"] = self.lens.remap(self.renderer.render(self.lens.source, pose, far=far))
            t0 = timer.add("render", t0)
            if self.camera is not None:  # blur, haze, exposure, noise, gamma: the RGB only, never a label
                from .camera_model import camera_frame

                maps["render"] = maps["rgb"]
                from .scene.randomise import exposure_offset

                maps["rgb"] = camera_frame(self.camera, maps["rgb"], labels.depth, self.traj, f, cfg.seed, self.v,
                                           exposure_offset(cfg, self.v, f))
                t0 = timer.add("camera", t0)
        if self.lidar is not None and f in self.lidar[2]:
            maps["lidar"] = self._scan(f)
            timer.add("lidar", t0)
        return maps

    def _scan(self, f: int) -> dict:
        """Frame ``f``'s LiDAR scan (mine_o3d.lidar.scan's dict) from the frame's pose through the extrinsic."""
        from .lidar import scan

        lidar, camera_from_lidar, _ = self.lidar
        pose = self.traj.world_from_camera[f] @ camera_from_lidar
        lab = self.labeller
        if self.lidar_labeller is not None:
            lab = self.lidar_labeller
            lab.prepare(pose, float(self.traj.stations[f]))
        return scan(lab, pose, lidar)

    def make_frames(self, tmp: Path, frames: list[int], key: str, on_frame=None) -> dict:
        """Make ``frames`` into ``tmp``, committing each with its record as
        soon as its files are on disk. ``on_frame()`` is called per commit.
        Returns ``{"frames", "seconds", "pid"}``: the result of a unit of work."""
        if frames:
            self.prepare(frames[0])  # starts the raycaster (and renderer) on first use
        ctx, times = self.context(tmp, key), self.traj.times
        for f in frames:
            finish_frame(ctx, f, times[f], self.maps(f), self.timer)
            if on_frame is not None:
                on_frame()
        return {"frames": len(frames), "seconds": self.timer.take(), "pid": os.getpid()}


class WorkCache:
    """A process's SceneWork, one variation at a time: built on first use,
    replaced when a unit of another variation comes."""

    def __init__(self, cfg: Config, config_path: str | None, *, threads: int = 0):
        self.cfg, self.config_path = cfg, config_path
        self._threads = threads
        self._work: SceneWork | None = None

    def put(self, work: SceneWork) -> None:
        """Keep ``work`` (already built, e.g. while its scene files were written)."""
        work.threads = self._threads
        self._work = work

    def get(self, v: int) -> SceneWork:
        if self._work is None or self._work.v != v:
            self._work = None  # let the last scene go before the next is built
            self._work = SceneWork.build(self.cfg, v, self.config_path, render=self.cfg.outputs.rgb,
                                         threads=self._threads)
        return self._work

    def set_threads(self, n: int) -> None:
        """Raycast threads of this process from now on (0 = every core)."""
        self._threads = n
        if self._work is not None:
            self._work.threads = n

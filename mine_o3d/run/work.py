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

import numpy as np

from ..config import Config
from ..core.jit import use_threads
from ..dataset.records import record_path
from ..dataset.writers.png import encode_threads
from ..products import LABEL_MAPS, RGB_MAPS, Frame, SceneInfo, needs_of, products_for
from ..scene.variation import Variation, build_variation
from ..sensors.lens import lens_of
from ..sensors.raycast import Labeller
from .frame import finish_frame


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
    """Everything one scene variation needs to make frames: its products
    (mine_o3d.products) and what they need cast and rendered. The raycaster
    (and the renderer, when a product needs RGB) start on first use, so
    building one only to read its scene and walk costs neither. ``threads``:
    raycast threads (0 = every core); ``extra``: products besides the built-in
    ones (plug-ins, tests)."""

    def __init__(self, cfg: Config, variation: Variation, *, threads: int = 0, extra: tuple = ()):
        self.timer = Timer()
        self.variation = variation
        self.cfg, self.v = cfg, variation.index
        self.intr, self.scene, self.traj = variation.intrinsics, variation.scene, variation.walk
        self.lens = lens_of(cfg, self.intr)  # None for a pinhole; its tables are made once, on first use
        self._threads = threads
        use_threads(threads)
        encode_threads(threads)
        self.products = tuple(p(cfg, self.info(None)) for p in products_for(cfg, extra))
        self.needs = needs_of(self.products)
        self.labeller: Labeller | None = None
        self.renderer = None
        self.camera = None  # a sensors.camera.CameraFx when an effect of camera.sensor or camera.haze is on

    @classmethod
    def build(cls, cfg: Config, v: int, config_path: str | None = None, *, threads: int = 0,
              extra: tuple = ()) -> SceneWork:
        """Build variation ``v`` (its scene and walk, timed as ``scene``)."""
        t0 = time.perf_counter()
        work = cls(cfg, build_variation(cfg, v, config_path), threads=threads, extra=extra)
        work.timer.add("scene", t0)
        return work

    @property
    def nbytes(self) -> int:
        """Bytes of this build's arrays (meshes, asset files' textures, the walk), each array counted once: what
        keeping it costs, about (its process's memory grows by some 10 % more; arrays it shares with the asset
        library are counted too)."""
        arrays = [a for o in self.scene.objects for a in (o.mesh.vertices, o.mesh.triangles, o.mesh.uvs)]
        for o in self.scene.objects:
            if o.texture is not None:
                arrays += [p.albedo for p in o.texture.paints] + [o.texture.triangle_paint]
        arrays += [self.traj.world_from_camera, self.traj.times, self.traj.stations]
        owners = {id(a.base if a.base is not None else a): a.base if a.base is not None else a
                  for a in arrays if isinstance(a, np.ndarray)}
        return sum(a.nbytes for a in owners.values())

    def info(self, tmp: Path | None) -> SceneInfo:
        """What this scene's products share, for a run staged in ``tmp``."""
        by_name = self.scene.classes.by_name
        return SceneInfo(
            tmp=Path(tmp) if tmp is not None else Path(), scene=self.scene.name, variation=self.v,
            width=self.intr.width, height=self.intr.height,
            category_of={obj.id: by_name[obj.class_name].id for obj in self.scene.objects},
            thing_ids=tuple(obj.id for obj in self.scene.objects if by_name[obj.class_name].isthing),
            void_ids=tuple(o.id for o in self.scene.objects if not by_name[o.class_name].labelled),
            grid_k=tuple(map(tuple, self.intr.scaled(*self.cfg.grid).matrix.tolist())))

    def staged_in(self, tmp: Path) -> SceneInfo:
        """Point every product at the staging directory ``tmp``; returns what they now share."""
        info = self.info(tmp)
        for p in self.products:
            p.info = info
        return info

    def write_scene_files(self, tmp: Path) -> list[str]:
        """The scene's files (each product's) under ``tmp`` and its per-frame folders; returns the files written,
        relative to ``tmp``."""
        self.staged_in(tmp)
        written: list[str] = []
        (Path(tmp) / f"scenes/{self.scene.name}").mkdir(parents=True, exist_ok=True)
        for p in self.products:
            for folder in p.folders():
                (Path(tmp) / folder).mkdir(parents=True, exist_ok=True)
            written += p.scene_files(Path(tmp), self.variation)
        return written

    @property
    def threads(self) -> int:
        return self._threads

    @threads.setter
    def threads(self, n: int) -> None:
        self._threads = n
        use_threads(n)  # the compiled kernels (flow, LiDAR, depth sensor, renderer) take the same share
        encode_threads(n)  # and so do the PNG encoders
        if self.labeller is not None:
            self.labeller.threads = n

    @property
    def renders(self) -> bool:
        """Whether a product needs the RGB camera."""
        return bool(self.needs & RGB_MAPS)

    def start(self) -> None:
        """Raycasting scene (and renderer): only where frames are made."""
        if self.labeller is not None:
            return
        cfg = self.cfg
        t0 = time.perf_counter()
        self.labeller = Labeller(self.scene, self.intr, cfg.grid, normals="normals" in self.needs,
                                 supersample=cfg.camera.supersample, max_range=cfg.camera.max_depth_m,
                                 cull_segment=cfg.tunnel.cull_segment_m, threads=self._threads, lens=self.lens,
                                 keep_hits=self.renders and not cfg.filament)
        t0 = self.timer.add("raycast_setup", t0)
        if self.renders:
            self.renderer = self._renderer()
            self.camera = self._camera_model()
            self.timer.add("render_setup", t0)

    def _renderer(self):
        """The RGB engine of render.engine, with this variation loaded."""
        cfg = self.cfg
        if not cfg.filament:
            from ..sensors.raytrace import RayRenderer

            return RayRenderer(cfg, self.scene, self.v, self.labeller, self.intr, self.lens)
        from ..sensors.render import renderer_for

        renderer = renderer_for(cfg, self.scene, self.v, plan=self.labeller.cull)
        if self.lens is not None:
            self.lens.maps  # noqa: B018 - the remap's table, made with the set-up
        return renderer

    def _camera_model(self):
        """The RGB camera of camera.sensor and camera.haze, through the lens if there is one; None when every
        effect is off."""
        from ..sensors.camera import CameraFx

        c, vary = self.cfg.camera, self.cfg.randomise.exposure_varies
        lamp = self.renderer.lighting.cap_lamp_color  # the variation's (randomise.cap_lamp_kelvin): the haze's light
        fx = CameraFx(c.sensor, c.haze, self.intr, lamp_color=lamp, vary_exposure=vary)
        if not fx.on or self.lens is None:
            return fx if fx.on else None
        from ..sensors.lens import jacobian

        rays = self.lens.directions(self.intr.width, self.intr.height)
        return CameraFx(c.sensor, c.haze, self.intr, lamp_color=lamp, rays=rays,
                        jacobian=jacobian(self.lens.coeffs, rays[..., 0], rays[..., 1]), vary_exposure=vary)

    def prepare(self, f: int) -> None:
        """Raycasting scene (and renderer) ready for frame ``f``, ahead of it:
        set-up work, timed as raycast_setup and kept out of the frame."""
        self.start()
        t0 = time.perf_counter()
        self.labeller.prepare(self.traj.world_from_camera[f], float(self.traj.stations[f]))
        for p in self.products:
            p.prepare(self, f)
        self.timer.add("raycast_setup", t0)

    def maps(self, f: int) -> dict:
        """Raycast (and render) frame ``f``: the maps :func:`finish_frame` turns into files."""
        cfg, timer = self.cfg, self.timer
        pose = self.traj.world_from_camera[f]
        t0 = time.perf_counter()
        maps = {}
        if self.renderer is None and not self.needs & LABEL_MAPS:  # e.g. LiDAR alone: no camera ray is cast
            labels = None
        else:
            labels = self.labeller.cast(pose, station=float(self.traj.stations[f]))
            t0 = timer.add("raycast", t0)
            maps = {"instance": labels.instance, "class_id": labels.class_id, "depth": labels.depth,
                    "normals": labels.normals, "coverage": labels.coverage}
        if self.renderer is not None:
            maps["rgb"] = self._render(f, pose)
            t0 = timer.add("render", t0)
            if self.camera is not None:  # blur, haze, exposure, noise, gamma: the RGB only, never a label
                from ..sensors.camera import camera_frame

                maps["render"] = maps["rgb"]
                from ..scene.randomise import exposure_offset

                maps["rgb"] = camera_frame(self.camera, maps["rgb"], labels.depth, self.traj, f, cfg.seed, self.v,
                                           exposure_offset(cfg, self.v, f))
                t0 = timer.add("camera", t0)
        for p in self.products:
            own = p.capture(self, f)
            if own:
                maps.update(own)
                t0 = timer.add(p.name, t0)
        return maps

    def _render(self, f: int, pose):
        """Frame ``f``'s linear RGB, after its label cast."""
        cfg, renderer = self.cfg, self.renderer
        if cfg.randomise.per_frame:  # drawn from the frame's own stream: any worker, any order, same light
            from ..scene.randomise import cap_lamp_scale

            renderer.set_cap_lamp(cap_lamp_scale(cfg, self.v, f))
        if not cfg.filament:  # shaded from the label cast's hits (or rays of its own through the same scene)
            return renderer.render(pose)
        if self.labeller.cull is not None:  # the stretches the raycast used for this pose
            renderer.show_window(*self.labeller.window)
        far = 2.0 * cfg.camera.max_depth_m + 100.0
        if self.lens is None:
            return renderer.render(self.intr, pose, far=far)
        return self.lens.remap(renderer.render(self.lens.source, pose, far=far))  # a wide render through the lens

    def make_frames(self, tmp: Path, frames: list[int], key: str, on_frame=None) -> dict:
        """Make ``frames`` into ``tmp``, committing each with its record as
        soon as its files are on disk. ``on_frame()`` is called per commit.
        Returns ``{"frames", "seconds", "pid"}``: the result of a unit of work."""
        if frames:
            self.prepare(frames[0])  # starts the raycaster (and renderer) on first use
        info, times = self.staged_in(tmp), self.traj.times
        record_path(tmp, self.scene.name, 0).parent.mkdir(parents=True, exist_ok=True)
        for f in frames:
            finish_frame(self.products, key, Frame(f, float(times[f]), self.maps(f), info), self.timer)
            if on_frame is not None:
                on_frame()
        return {"frames": len(frames), "seconds": self.timer.take(), "pid": os.getpid()}


class WorkCache:
    """A process's SceneWork, one variation at a time: built on first use (or taken from the builds the run
    kept for it, :meth:`keep`), replaced when a unit of another variation comes."""

    def __init__(self, cfg: Config, config_path: str | None, *, threads: int = 0, extra: tuple = ()):
        self.cfg, self.config_path, self.extra = cfg, config_path, extra
        self._threads = threads
        self._work: SceneWork | None = None
        self._kept: dict[int, SceneWork] = {}

    def keep(self, built: dict[int, SceneWork] | None) -> None:
        """Builds (already made, e.g. while their scene files were written) to use instead of building again:
        ``built`` itself, which this cache empties as it goes (so that no one else holds a build it is done
        with). Units come in variation order: a kept build is let go once a unit of a later variation comes."""
        self._kept = built if built is not None else {}

    def get(self, v: int) -> SceneWork:
        if self._work is None or self._work.v != v:
            self._work = None  # let the last scene go before the next is built
            for u in [u for u in self._kept if u < v]:  # passed: made elsewhere, or done
                del self._kept[u]
            work = self._kept.pop(v, None)
            if work is None:
                work = SceneWork.build(self.cfg, v, self.config_path, threads=self._threads, extra=self.extra)
            else:
                work.threads = self._threads
            self._work = work
        return self._work

    def set_threads(self, n: int) -> None:
        """Raycast threads of this process from now on (0 = every core)."""
        self._threads = n
        if self._work is not None:
            self._work.threads = n

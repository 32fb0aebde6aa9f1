"""Depth: ``depth/<frame>.png`` (uint16 z-depth at ``camera.depth_scale``
units per metre) and ``depth.txt``; with ``camera.depth_sensor`` the
sensor's depth in ``depth/`` and the raycast depth in ``depth_gt/``
(``outputs.depth``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..dataset.writers.images import encode_depth
from ..dataset.writers.tum import write_file_list
from .base import Frame, Product


class Depth(Product):
    name = "depth"
    key = "outputs.depth"
    doc = ("`scenes/<s>/depth/<frame>.png` z-depth (uint16, camera.depth_scale per metre), `depth.txt`; "
           "`depth_gt/` with a depth sensor")
    needs = frozenset({"depth"})
    order = 20

    def __init__(self, cfg, info):
        super().__init__(cfg, info)
        from ..sensors.depth import from_config

        self.sensor = from_config(cfg.camera.depth_sensor)  # None for the ideal sensor

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.depth

    def folders(self) -> tuple[str, ...]:
        s = self.info.scene_dir()
        return (f"{s}/depth", f"{s}/depth_gt") if self.sensor is not None else (f"{s}/depth",)

    def scene_files(self, tmp: Path, variation) -> list[str]:
        rel, times = f"{self.info.scene_dir()}/depth.txt", variation.walk.times
        write_file_list(Path(tmp) / rel, "depth", times, [f"depth/{f:06d}.png" for f in range(len(times))])
        return [rel]

    def sensed(self, frame: Frame) -> np.ndarray:
        """The depth the sensor reports for the frame (the raycast depth without one), seeded per frame."""
        if self.sensor is None:
            return frame.maps["depth"]
        from ..core.seeds import STREAM_DEPTH_SENSOR, frame_rng
        from ..sensors.depth import sense

        d = frame.maps["depth"]
        ideal = np.where(np.isfinite(d) & (d <= self.cfg.camera.max_depth_m), d, 0.0)
        rgb = frame.maps.get("render", frame.maps.get("rgb"))  # the surfaces' light, before the camera's effects
        if rgb is not None and rgb.shape[:2] != ideal.shape:
            rgb = None  # the dark-surface rule needs RGB at the grid's size
        rng = frame_rng(self.cfg.seed, self.info.variation, STREAM_DEPTH_SENSOR, frame.index)
        return sense(self.sensor, ideal, np.array(self.info.grid_k), rng, rgb)

    def write(self, frame: Frame) -> dict[str, str]:
        s, c, level = self.info.scene_dir(), self.cfg.camera, self.cfg.outputs.png_compression
        out = frame.png(f"{s}/depth/{frame.stem}.png", encode_depth(self.sensed(frame), c.depth_scale,
                                                                    c.max_depth_m), level)
        if self.sensor is not None:
            out |= frame.png(f"{s}/depth_gt/{frame.stem}.png", encode_depth(frame.maps["depth"], c.depth_scale,
                                                                             c.max_depth_m), level)
        return out


PRODUCT = Depth

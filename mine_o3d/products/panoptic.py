"""COCO panoptic: ``panoptic/<scene>_<frame>.png`` (id = R + 256·G + 256²·B)
and the frame's segments in its record, merged into
``annotations/panoptic.json``; clutter is void (``outputs.panoptic``)."""

from __future__ import annotations

import numpy as np

from ..dataset.writers.images import panoptic_rgb
from .base import Frame, Product
from .coco import image_entry, image_map, runs


class Panoptic(Product):
    name = "panoptic"
    key = "outputs.panoptic"
    doc = "`panoptic/<scene>_<frame>.png` and `annotations/panoptic.json`: COCO panoptic, clutter void"
    needs = frozenset({"instance"})
    stage = "panoptic"
    order = 80

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.panoptic

    def folders(self) -> tuple[str, ...]:
        return ("panoptic",)

    def segments(self, frame: Frame):
        """The frame's panoptic segment map and segments_info; clutter (``void_ids``) is void, so its pixels are
        cleared first."""
        from ..dataset.annotate import panoptic_segments

        info, min_area = self.info, self.cfg.outputs.min_area_px
        if not info.void_ids:
            return panoptic_segments(image_map(frame), info.category_of, min_area, runs(frame))
        full = image_map(frame)
        pan_map = np.where(np.isin(full, info.void_ids), 0, full).astype(full.dtype)
        return panoptic_segments(pan_map, info.category_of, min_area)

    def write(self, frame: Frame) -> dict[str, str]:
        image_entry(self.cfg, frame)
        seg, segments = self.segments(frame)
        name = f"{self.info.scene}_{frame.stem}.png"
        frame.record["panoptic"] = {"file_name": name, "segments_info": segments}
        return frame.png(f"panoptic/{name}", panoptic_rgb(seg), self.cfg.outputs.png_compression)


PRODUCT = Panoptic

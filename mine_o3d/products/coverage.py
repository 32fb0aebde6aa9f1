"""Soft labels: ``coverage/<frame>.png``, the uint8 share (0–255) of a
pixel's supersamples that agree with its label (``outputs.coverage``)."""

from __future__ import annotations

import numpy as np

from .base import Frame, Product


class Coverage(Product):
    name = "coverage"
    key = "outputs.coverage"
    doc = "`scenes/<s>/coverage/<frame>.png` share of supersamples on the label (uint8, 255 = all)"
    needs = frozenset({"coverage"})
    order = 40

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.coverage

    def folders(self) -> tuple[str, ...]:
        return (f"{self.info.scene_dir()}/coverage",)

    def write(self, frame: Frame) -> dict[str, str]:
        return frame.png(f"{self.info.scene_dir()}/coverage/{frame.stem}.png",
                         np.rint(frame.maps["coverage"] * 255).astype(np.uint8), self.cfg.outputs.png_compression)


PRODUCT = Coverage

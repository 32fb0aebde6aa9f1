"""RGB frames: ``rgb/<frame>.jpg`` (or ``.png`` with ``outputs.jpeg_quality:
0``) at image size, and ``rgb.txt`` (``outputs.rgb``)."""

from __future__ import annotations

from pathlib import Path

from ..dataset.writers.images import write_jpeg
from ..dataset.writers.tum import write_file_list
from .base import Frame, Product


def rgb_suffix(jpeg_quality: int) -> str:
    """The RGB frames' file suffix: .jpg with a JPEG quality, else .png."""
    return ".jpg" if jpeg_quality else ".png"


class Rgb(Product):
    name = "rgb"
    key = "outputs.rgb"
    doc = "`scenes/<s>/rgb/<frame>.jpg` (or .png) at image size, `rgb.txt`"
    needs = frozenset({"rgb"})
    order = 50

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.rgb

    def folders(self) -> tuple[str, ...]:
        return (f"{self.info.scene_dir()}/rgb",)

    def scene_files(self, tmp: Path, variation) -> list[str]:
        rel, times = f"{self.info.scene_dir()}/rgb.txt", variation.walk.times
        suffix = rgb_suffix(self.cfg.outputs.jpeg_quality)
        write_file_list(Path(tmp) / rel, "color", times, [f"rgb/{f:06d}{suffix}" for f in range(len(times))])
        return [rel]

    def write(self, frame: Frame) -> dict[str, str]:
        o = self.cfg.outputs
        rel = f"{self.info.scene_dir()}/rgb/{frame.stem}{rgb_suffix(o.jpeg_quality)}"
        if o.jpeg_quality:
            return {rel: write_jpeg(self.info.tmp / rel, frame.maps["rgb"], o.jpeg_quality)}
        return frame.png(rel, frame.maps["rgb"], o.png_compression)


PRODUCT = Rgb

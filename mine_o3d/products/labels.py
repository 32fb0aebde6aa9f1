"""Label maps: ``labels/<frame>.png`` (uint16 instance ids) and
``classes/<frame>.png`` (uint8 category ids) at the ray grid's size
(``outputs.labels``)."""

from __future__ import annotations

from .base import Frame, Product


class Labels(Product):
    name = "labels"
    key = "outputs.labels"
    doc = "`scenes/<s>/labels/<frame>.png` instance ids (uint16), `classes/<frame>.png` category ids (uint8)"
    needs = frozenset({"instance", "class_id"})
    order = 10

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.labels

    def folders(self) -> tuple[str, ...]:
        s = self.info.scene_dir()
        return f"{s}/labels", f"{s}/classes"

    def write(self, frame: Frame) -> dict[str, str]:
        s, level = self.info.scene_dir(), self.cfg.outputs.png_compression
        return {**frame.png(f"{s}/labels/{frame.stem}.png", frame.maps["instance"], level),
                **frame.png(f"{s}/classes/{frame.stem}.png", frame.maps["class_id"], level)}


PRODUCT = Labels

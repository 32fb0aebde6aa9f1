"""COCO instances: each frame's record gets its image entry and one
annotation per visible thing (exact RLE, or polygons for hole-free masks);
the run merges them into ``annotations/instances.json`` (``outputs.coco``)."""

from __future__ import annotations

from .base import Frame, Product
from .rgb import rgb_suffix


def image_file(cfg, scene: str, stem: str) -> str:
    """What COCO's ``images[*].file_name`` names, relative to the dataset root:
    a file this frame writes, because loaders open it. The RGB frame when it is
    rendered; else the panoptic PNG (8-bit RGB at image size, like a photo);
    else the label map, else the depth map (both at grid resolution)."""
    o = cfg.outputs
    for on, rel in ((o.rgb, f"scenes/{scene}/rgb/{stem}{rgb_suffix(o.jpeg_quality)}"),
                    (o.panoptic, f"panoptic/{scene}_{stem}.png"), (o.labels, f"scenes/{scene}/labels/{stem}.png"),
                    (o.depth, f"scenes/{scene}/depth/{stem}.png")):
        if on:
            return rel
    raise ValueError("outputs.coco needs an image file for images[*].file_name: turn on outputs.rgb, "
                     "outputs.panoptic, outputs.labels or outputs.depth")


def image_entry(cfg, frame: Frame) -> dict:
    """The frame's COCO image (without its id, given at the merge), made once for the record."""
    if "image" not in frame.record:
        name, stem, o = frame.info.scene, frame.stem, cfg.outputs
        frame.record["image"] = {
            "file_name": image_file(cfg, name, stem), "width": frame.info.width, "height": frame.info.height,
            "scene": name, "frame": frame.index, "timestamp": round(float(frame.timestamp), 6),
            "label_file": f"scenes/{name}/labels/{stem}.png" if o.labels else None,
            "depth_file": f"scenes/{name}/depth/{stem}.png" if o.depth else None,
        }
    return frame.record["image"]


def image_map(frame: Frame):
    """The instance map at image size (the grid's cells are nearest-neighbour upsampled), once per frame."""
    from ..dataset.annotate import upsample_nearest

    return frame.cached("image_map", lambda: upsample_nearest(frame.maps["instance"], frame.info.width,
                                                              frame.info.height))


def runs(frame: Frame):
    """The image map's runs (the RLE both COCO and panoptic are made from), once per frame."""
    from ..dataset.annotate import Runs

    return frame.cached("runs", lambda: Runs(image_map(frame)))


class Coco(Product):
    name = "coco"
    key = "outputs.coco"
    doc = "`annotations/instances.json`: COCO instances, exact RLE (or polygons), one image per frame"
    needs = frozenset({"instance"})
    stage = "annotate"
    order = 70

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.coco

    def write(self, frame: Frame) -> dict[str, str]:
        from ..dataset.annotate import annotate

        o, info = self.cfg.outputs, self.info
        image_entry(self.cfg, frame)
        frame.record["annotations"] = [
            {"category_id": info.category_of[a.instance_id], "segmentation": a.segmentation, "area": a.area,
             "bbox": list(a.bbox_xywh), "iscrowd": 0, "instance_id": a.instance_id, "num_pieces": a.num_pieces}
            for a in annotate(frame.maps["instance"], list(info.thing_ids), info.width, info.height,
                              polygons=o.polygons, min_area=o.min_area_px, runs=runs(frame))
        ]
        return {}


PRODUCT = Coco

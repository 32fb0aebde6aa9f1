"""COCO instance-segmentation and panoptic JSON.

COCO rules kept here: image, annotation and category ids start at 1; bbox is
[x, y, width, height] in pixels; ``area`` is the mask's pixel count;
``iscrowd`` is 0; panoptic segment ids are encoded in the PNG as
R + 256·G + 256²·B.
"""

from __future__ import annotations

from ..classes import coco_categories, panoptic_categories

INFO = {
    "description": "mine_o3d synthetic underground mine tunnel dataset",
    "url": "https://github.com/mine-o3d/mine_o3d",
}


class CocoBuilder:
    def __init__(self, version: str, seed: int):
        self.images: list[dict] = []
        self.annotations: list[dict] = []
        self.panoptic: list[dict] = []
        self.info = dict(INFO, version=version, seed=seed)

    def add_image(self, **fields) -> int:
        image_id = len(self.images) + 1  # COCO requirement: ids start at 1
        self.images.append(dict(fields, id=image_id))
        return image_id

    def add_annotation(self, image_id: int, category_id: int, ann) -> None:
        self.annotations.append({
            "id": len(self.annotations) + 1,
            "image_id": image_id,
            "category_id": category_id,
            "segmentation": ann.segmentation,
            "area": ann.area,
            "bbox": list(ann.bbox_xywh),
            "iscrowd": 0,
            "instance_id": ann.instance_id,
            "num_pieces": ann.num_pieces,
        })

    def add_record_annotation(self, image_id: int, ann: dict) -> None:
        """An annotation dict as a frame record holds it (no ids yet)."""
        self.annotations.append(dict(ann, id=len(self.annotations) + 1, image_id=image_id))

    def add_panoptic(self, image_id: int, file_name: str, segments: list[dict]) -> None:
        self.panoptic.append({"image_id": image_id, "file_name": file_name, "segments_info": segments})

    def instances_json(self) -> dict:
        return {"info": self.info, "licenses": [], "images": self.images,
                "annotations": self.annotations, "categories": coco_categories()}

    def panoptic_json(self) -> dict:
        images = [{k: im[k] for k in ("id", "file_name", "width", "height")} for im in self.images]
        return {"info": self.info, "licenses": [], "images": images,
                "annotations": self.panoptic, "categories": panoptic_categories()}

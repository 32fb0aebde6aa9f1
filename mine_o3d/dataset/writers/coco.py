"""COCO instance-segmentation and panoptic JSON, streamed.

COCO rules kept here: image, annotation and category ids start at 1; bbox is
[x, y, width, height] in pixels; ``area`` is the mask's pixel count;
``iscrowd`` is 0; panoptic segment ids are encoded in the PNG as
R + 256·G + 256²·B.

Frames arrive one record at a time, in frame order; annotations are written
as they come, so memory does not grow with the dataset (only the small image
entries wait for the end). The text is exactly ``json.dumps(whole,
sort_keys=True, separators=(",", ":"))`` of the finished dict.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from types import MappingProxyType

from ...core.classes import BUILTIN

INFO = MappingProxyType({
    "description": "mine_o3d synthetic underground mine tunnel dataset",
    "url": "https://github.com/mine-o3d/mine_o3d",
})


def _dumps(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


class _JsonArrayFile:
    """``{"annotations":[`` … streamed items … then the remaining sorted keys."""

    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.part = path.with_suffix(".part")
        self.f = open(self.part, "w", encoding="utf-8")
        self.f.write('{"annotations":[')
        self.n = 0

    def add(self, item: dict) -> None:
        self.f.write(("," if self.n else "") + _dumps(item))
        self.n += 1

    def close(self, rest: dict) -> None:
        # keys after "annotations" in sorted order, as sort_keys would write them
        assert all(k > "annotations" for k in rest)
        tail = "".join(f",{_dumps(k)}:{_dumps(rest[k])}" for k in sorted(rest))
        self.f.write("]" + tail + "}\n")
        self.f.close()
        os.replace(self.part, self.path)


class CocoStreamWriter:
    def __init__(self, folder: Path, version: str, seed: int, *, instances: bool, panoptic: bool, classes=BUILTIN):
        self.info = dict(INFO, version=version, seed=seed)
        self.classes = classes  # the run's class table (its categories)
        self.instances = _JsonArrayFile(folder / "instances.json") if instances else None
        self.panoptic = _JsonArrayFile(folder / "panoptic.json") if panoptic else None
        self.images: list[dict] = []
        self.n_annotations = 0

    def add_frame(self, record: dict) -> list[dict]:
        """Give the frame its image id and its annotations theirs; write them.
        Returns the annotations (with ids) for counting."""
        image_id = len(self.images) + 1  # COCO requirement: ids start at 1
        self.images.append(dict(record["image"], id=image_id))
        anns = []
        for a in record.get("annotations", []):
            self.n_annotations += 1
            ann = dict(a, id=self.n_annotations, image_id=image_id)
            anns.append(ann)
            if self.instances:
                self.instances.add(ann)
        if self.panoptic and "panoptic" in record:
            p = record["panoptic"]
            self.panoptic.add({"image_id": image_id, "file_name": p["file_name"], "segments_info": p["segments_info"]})
        return anns

    def close(self) -> None:
        if self.instances:
            self.instances.close(
                {"categories": self.classes.coco_categories(), "images": self.images, "info": self.info, "licenses": []}
            )
        if self.panoptic:
            images = [{k: im[k] for k in ("file_name", "height", "id", "width")} for im in self.images]
            self.panoptic.close(
                {"categories": self.classes.panoptic_categories(), "images": images, "info": self.info, "licenses": []}
            )

"""COCO instance-segmentation and panoptic JSON, streamed.

COCO rules kept here: image, annotation and category ids start at 1; bbox is
[x, y, width, height] in pixels; ``area`` is the mask's pixel count;
``iscrowd`` is 0; panoptic segment ids are encoded in the PNG as
R + 256·G + 256²·B.

Frames arrive one record at a time, in frame order; annotations are written
as they come, so memory does not grow with the dataset (only the small image
entries wait for the end). The text is exactly ``json.dumps(whole,
sort_keys=True, separators=(",", ":"))`` of the finished dict.

With ``outputs.amodal`` the records also hold ``hidden_annotations`` (things in
view with too few visible pixels to be annotated): they are streamed to a side
file and copied into ``instances.json`` under that key at the end, with ids
that go on from the last annotation's, so one id space holds both lists.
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

    def close(self, rest: dict, streamed: dict | None = None) -> None:
        """Write the keys of ``rest`` and the arrays of ``streamed`` (key → a :class:`_JsonLines` of its items)
        after "annotations", in sorted order, as sort_keys would write them."""
        streamed = streamed or {}
        assert all(k > "annotations" for k in (*rest, *streamed))
        self.f.write("]")
        for k in sorted((*rest, *streamed)):
            if k in streamed:
                self.f.write(f",{_dumps(k)}:[")
                streamed[k].copy_to(self.f)
                self.f.write("]")
            else:
                self.f.write(f",{_dumps(k)}:{_dumps(rest[k])}")
        self.f.write("}\n")
        self.f.close()
        os.replace(self.part, self.path)


class _JsonLines:
    """Items of an array written before their ids are known: one JSON object a line in a side file, given
    ``id`` = ``first_id`` + their place when copied into the array (memory stays flat)."""

    def __init__(self, path: Path):
        self.path = path
        self.f = open(path, "w", encoding="utf-8")
        self.first_id = 1

    def add(self, item: dict) -> None:
        self.f.write(_dumps(item) + "\n")

    def copy_to(self, out) -> None:
        self.f.close()
        with open(self.path, encoding="utf-8") as f:
            for n, line in enumerate(f):
                out.write(("," if n else "") + _dumps(dict(json.loads(line), id=self.first_id + n)))
        os.unlink(self.path)


class CocoStreamWriter:
    def __init__(self, folder: Path, version: str, seed: int, *, instances: bool, panoptic: bool, classes=BUILTIN):
        self.info = dict(INFO, version=version, seed=seed)
        self.classes = classes  # the run's class table (its categories)
        self.instances = _JsonArrayFile(folder / "instances.json") if instances else None
        self.panoptic = _JsonArrayFile(folder / "panoptic.json") if panoptic else None
        self.images: list[dict] = []
        self.n_annotations = 0
        self.hidden = None  # hidden_annotations (outputs.amodal), streamed to a side file from the first record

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
        if self.instances and "hidden_annotations" in record:
            if self.hidden is None:
                self.hidden = _JsonLines(self.instances.path.with_suffix(".hidden.part"))
            for a in record["hidden_annotations"]:
                self.hidden.add(dict(a, image_id=image_id))
        if self.panoptic and "panoptic" in record:
            p = record["panoptic"]
            self.panoptic.add({"image_id": image_id, "file_name": p["file_name"], "segments_info": p["segments_info"]})
        return anns

    def close(self) -> None:
        if self.instances:
            streamed = {}
            if self.hidden is not None:  # their ids follow the annotations': one id space for both
                self.hidden.first_id = self.n_annotations + 1
                streamed["hidden_annotations"] = self.hidden
            rest = {"categories": self.classes.coco_categories(), "images": self.images, "info": self.info,
                    "licenses": []}
            self.instances.close(rest, streamed)
        if self.panoptic:
            images = [{k: im[k] for k in ("file_name", "height", "id", "width")} for im in self.images]
            self.panoptic.close(
                {"categories": self.classes.panoptic_categories(), "images": images, "info": self.info, "licenses": []}
            )

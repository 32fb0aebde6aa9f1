"""A mine_o3d dataset as training samples for torchvision's Mask R-CNN, and the
seeded split into training and held-out images.

Samples are the RGB frames (``outputs.rgb: true``) with the COCO instances of
annotations/instances.json: boxes ``[x0, y0, x1, y1]`` in pixels, labels = our
category ids (1-6, 0 is torchvision's background), masks decoded at image size.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import OutputError
from ..core.seeds import STREAM_TRAIN_SPLIT, run_rng

VAL_FRACTION = 29 / 329  # Kilian et al.'s 300 / 29


@dataclass(frozen=True)
class Split:
    """Image ids for training and for evaluation after each epoch; ``by``: 'scene' or 'frame'."""

    train: tuple[int, ...]
    val: tuple[int, ...]
    by: str


def read_instances(root: Path) -> dict:
    """instances.json of the dataset in ``root``, checked to have RGB frames."""
    from ..dataset.reader import read_json

    path = Path(root) / "annotations" / "instances.json"
    if not path.is_file():
        raise OutputError(f"{path}: not found; training needs a dataset written with outputs.coco: true")
    data = read_json(path)
    if not data.get("images"):
        raise OutputError(f"{path}: holds no image; make a dataset with frames")
    for img in data["images"]:
        if "/rgb/" not in img.get("file_name", ""):
            raise OutputError(f"{path}: image {img.get('id')} has no RGB frame ({img.get('file_name')}); training "
                              "needs a dataset written with outputs.rgb: true")
    return data


def split_images(images: list[dict], by: str, val_fraction: float, seed: int) -> Split:
    """A seeded split: by scene (no scene on both sides) or by frame.

    ``by`` 'auto' is 'scene' when there are several scenes, else 'frame'. About
    ``val_fraction`` of the images are held out, at least one image (or scene)
    on each side.
    """
    scenes = sorted({img.get("scene") for img in images})
    if by == "auto":
        by = "scene" if len(scenes) > 1 else "frame"
    rng = run_rng(seed, STREAM_TRAIN_SPLIT)
    ids = sorted(img["id"] for img in images)
    if by == "scene":
        if len(scenes) < 2:
            raise OutputError(f"--split scene: the dataset has {len(scenes)} scene; use --split frame")
        order = [scenes[i] for i in rng.permutation(len(scenes))]
        per_scene = {s: [img["id"] for img in images if img.get("scene") == s] for s in scenes}
        val_scenes, n_val = [], 0
        for s in order[:-1]:
            if n_val and n_val + len(per_scene[s]) / 2 > val_fraction * len(ids):
                break
            val_scenes.append(s)
            n_val += len(per_scene[s])
        val = sorted(i for s in val_scenes for i in per_scene[s])
    else:
        if len(ids) < 2:
            raise OutputError("the dataset has a single image: nothing is left to hold out")
        n_val = min(len(ids) - 1, max(1, round(val_fraction * len(ids))))
        val = sorted(ids[i] for i in rng.permutation(len(ids))[:n_val])
    held = set(val)
    return Split(tuple(i for i in ids if i not in held), tuple(val), by)


def target_of(anns: list[dict], hw: tuple[int, int]):
    """torchvision's target dict for one image (annotations with an empty box are left out)."""
    import torch
    from pycocotools import mask as mask_utils

    from ..evaluation.score import gt_rle

    anns = [a for a in anns if a["bbox"][2] > 0 and a["bbox"][3] > 0]
    boxes = torch.tensor([[a["bbox"][0], a["bbox"][1], a["bbox"][0] + a["bbox"][2], a["bbox"][1] + a["bbox"][3]]
                          for a in anns], dtype=torch.float32).reshape(-1, 4)
    if anns:
        masks = torch.from_numpy(mask_utils.decode([gt_rle(a, hw) for a in anns]).transpose(2, 0, 1).copy())
    else:
        masks = torch.zeros((0, *hw), dtype=torch.uint8)
    labels = torch.tensor([a["category_id"] for a in anns], dtype=torch.int64)
    return {"boxes": boxes, "labels": labels, "masks": masks}


def read_rgb(path: Path):
    """An image file as a float CHW tensor in [0, 1] (RGB order); unreadable files are an OutputError."""
    import cv2
    import torch

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise OutputError(f"{path}: cannot be read as an image; pass PNG or JPEG files")
    return torch.from_numpy(np.ascontiguousarray(img[:, :, ::-1].transpose(2, 0, 1))).float() / 255.0


class Frames:
    """A map-style dataset (torch ``Dataset`` protocol) of (image, target) for ``image_ids``."""

    def __init__(self, root: Path, data: dict, image_ids: tuple[int, ...]):
        self.root = Path(root)
        self.images = {img["id"]: img for img in data["images"]}
        self.anns: dict[int, list] = {i: [] for i in image_ids}
        for a in data["annotations"]:
            if a["image_id"] in self.anns and not a.get("iscrowd", 0):
                self.anns[a["image_id"]].append(a)
        self.ids = tuple(image_ids)

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, k: int):
        img = self.images[self.ids[k]]
        return read_rgb(self.root / img["file_name"]), target_of(self.anns[img["id"]], (img["height"], img["width"]))


def write_ids(path: Path, ids) -> Path:
    """The held-out ids as a file ``mine_o3d.evaluate --images`` reads (one a line)."""
    path.write_text("".join(f"{i}\n" for i in ids), encoding="utf-8")
    return path

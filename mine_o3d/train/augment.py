"""Training-only augmentation: a horizontal flip and a scale jitter that keeps
the image size (zoom in and crop, or zoom out and pad with black), with boxes
recomputed from the moved masks. Every draw comes from a generator seeded by
(seed, epoch, image id), so a resumed run augments the same way.
"""

from __future__ import annotations

import numpy as np

from ..core.seeds import STREAM_TRAIN_AUGMENT, run_rng

FLIP = 0.5  # chance of a horizontal flip
SCALE = (0.8, 1.25)  # the zoom factor's range (uniform)
MIN_AREA_PX = 4  # instances left with fewer pixels are dropped (the walk's outputs.min_area_px default)


def rng_for(seed: int, epoch: int, image_id: int) -> np.random.Generator:
    """The augmentation stream of one image in one pass over the data (core/seeds.py)."""
    return run_rng(seed, STREAM_TRAIN_AUGMENT, epoch, image_id)


def boxes_of(masks):
    """(n, 4) float boxes ``[x0, y0, x1, y1]`` (x1, y1 exclusive) of (n, h, w) uint8 masks, none empty."""
    import torch

    if len(masks) == 0:
        return torch.zeros((0, 4), dtype=torch.float32)
    rows, cols = masks.bool().any(dim=2), masks.bool().any(dim=1)
    h, w = masks.shape[1:]
    ar_h, ar_w = torch.arange(h), torch.arange(w)
    y0 = torch.where(rows, ar_h, h).min(dim=1).values
    y1 = torch.where(rows, ar_h, -1).max(dim=1).values + 1
    x0 = torch.where(cols, ar_w, w).min(dim=1).values
    x1 = torch.where(cols, ar_w, -1).max(dim=1).values + 1
    return torch.stack([x0, y0, x1, y1], dim=1).float()


def zoom(img, masks, s: float, rng: np.random.Generator):
    """``img`` (3, h, w) and ``masks`` (n, h, w) scaled by ``s`` and cropped (s > 1) or padded (s < 1)
    back to (h, w) at a random offset."""
    import torch
    import torch.nn.functional as F

    h, w = img.shape[1:]
    nh, nw = max(1, round(h * s)), max(1, round(w * s))
    img = F.interpolate(img[None], size=(nh, nw), mode="bilinear", align_corners=False)[0].clamp(0, 1)
    if len(masks):
        masks = F.interpolate(masks[None].float(), size=(nh, nw), mode="nearest")[0].to(torch.uint8)
    else:
        masks = torch.zeros((0, nh, nw), dtype=torch.uint8)
    if s >= 1:
        y, x = int(rng.integers(0, nh - h + 1)), int(rng.integers(0, nw - w + 1))
        return img[:, y:y + h, x:x + w], masks[:, y:y + h, x:x + w]
    y, x = int(rng.integers(0, h - nh + 1)), int(rng.integers(0, w - nw + 1))
    out_img = torch.zeros((3, h, w), dtype=img.dtype)
    out_masks = torch.zeros((len(masks), h, w), dtype=torch.uint8)
    out_img[:, y:y + nh, x:x + nw] = img
    out_masks[:, y:y + nh, x:x + nw] = masks
    return out_img, out_masks


def augment(img, target: dict, rng: np.random.Generator, flip: float = FLIP, scale=SCALE):
    """(image, target) flipped with chance ``flip`` and zoomed by a factor drawn from ``scale``; instances
    with fewer than MIN_AREA_PX pixels left are dropped and the boxes are those of the masks."""
    masks = target["masks"]
    if rng.random() < flip:
        img, masks = img.flip(-1), masks.flip(-1)
    s = float(rng.uniform(*scale)) if scale else 1.0
    if s != 1.0:
        img, masks = zoom(img, masks, s, rng)
    keep = masks.flatten(1).sum(dim=1) >= MIN_AREA_PX if len(masks) else masks.new_zeros(0, dtype=bool)
    masks = masks[keep]
    return img.contiguous(), {"boxes": boxes_of(masks), "labels": target["labels"][keep], "masks": masks.contiguous()}

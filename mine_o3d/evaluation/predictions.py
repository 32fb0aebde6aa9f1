"""Reading a model's predictions in the COCO results format, checked entry by
entry against the dataset they claim to describe.

An entry is ``{image_id, category_id, score, segmentation}`` (compressed or
uncompressed RLE at the image's size, or polygons in pixel ``(x, y)``) and may
carry ``bbox`` ``[x, y, w, h]``; a file whose entries all lack
``segmentation`` is a box-only file and gets box metrics only. Every mask
leaves here as compressed RLE, so the rest of the evaluation sees one form.

Compressed RLE is parsed here before pycocotools sees it: pycocotools decodes
a count string without checking that its runs add up to ``h·w`` and writes
past the end of its buffer when they do not, so a malformed string must be
caught first.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import PredictionError

MAX_GROUP_CHARS = 7  # 7 × 5 bits hold any uint32 run length; longer groups overflow pycocotools' long


@dataclass(frozen=True)
class Predictions:
    """The checked entries of one results file.

    entries: list of dicts ``image_id, category_id, score`` plus ``segmentation``
    (compressed RLE, ``counts`` a str) when ``has_masks`` and ``bbox``
    ``[x, y, w, h]`` (floats, pixels) when the file gave one; file order kept.
    """

    path: Path
    entries: tuple[dict, ...]
    has_masks: bool


def rle_counts(counts: str) -> np.ndarray | None:
    """The run lengths encoded in a COCO compressed RLE string, or None when it is malformed.

    The format is pycocotools' ``rleToString``: each run is a group of
    characters ``48 + 6-bit value`` (5 data bits, bit 0x20 = "more follows"),
    little end first, sign-extended from bit 0x10 of the last character; from
    the fourth run on, a run is stored as its difference to the run two before.
    """
    try:
        raw = np.frombuffer(counts.encode("ascii"), np.uint8).astype(np.int64) - 48
    except UnicodeEncodeError:
        return None
    if raw.size == 0:
        return np.zeros(0, np.int64)
    if raw.min() < 0 or raw.max() > 63 or raw[-1] & 0x20:
        return None
    ends = np.flatnonzero((raw & 0x20) == 0)
    starts = np.concatenate([[0], ends[:-1] + 1])
    length = ends - starts + 1
    if length.max() > MAX_GROUP_CHARS:
        return None
    pos = np.arange(raw.size) - np.repeat(starts, length)
    vals = np.add.reduceat((raw & 0x1F) << (5 * pos), starts)
    vals = np.where(raw[ends] & 0x10, vals - (np.int64(1) << (5 * length)), vals)
    runs = vals.copy()
    runs[1::2] = np.cumsum(vals[1::2])  # runs 3, 5, ... are deltas to the run two before
    runs[2::2] = np.cumsum(vals[2::2])  # runs 4, 6, ... likewise; runs 0, 1 and 2 are stored as they are
    return runs


def check_rle(seg: dict, hw: tuple[int, int]) -> str | None:
    """What is wrong with an RLE dict for an image of size ``hw`` (rows, cols), or None."""
    size = seg.get("size")
    if not (isinstance(size, list) and len(size) == 2 and all(type(v) is int for v in size)):
        return "segmentation.size must be [height, width]"
    if tuple(size) != hw:
        return f"mask size {size} is not the image's [{hw[0]}, {hw[1]}]"
    counts = seg.get("counts")
    if isinstance(counts, str):
        runs = rle_counts(counts)
        if runs is None:
            return "segmentation.counts is not a valid compressed RLE string"
    elif isinstance(counts, list) and all(type(v) is int for v in counts):
        runs = np.asarray(counts, np.int64)
    else:
        return "segmentation.counts must be an RLE string or a list of integers"
    if runs.size and (runs.min() < 0 or runs.max() >= 2**32):
        return "segmentation.counts holds a negative or oversized run"
    if int(runs.sum()) != hw[0] * hw[1]:
        return f"segmentation.counts runs add up to {int(runs.sum())} pixels, not {hw[0]}×{hw[1]}"
    return None


def check_polygons(seg: list) -> str | None:
    """What is wrong with a COCO polygon list, or None."""
    for ring in seg:
        if not isinstance(ring, list) or len(ring) < 6 or len(ring) % 2:
            return "each polygon must be a list of at least 3 (x, y) pairs"
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in ring):
            return "polygon coordinates must be finite numbers"
    return None if seg else "segmentation is an empty polygon list"


def to_rle(seg, hw: tuple[int, int]) -> dict:
    """A checked segmentation (RLE dict or polygons) as compressed RLE with a str ``counts``."""
    from pycocotools import mask as mask_utils

    if isinstance(seg, list):
        rle = mask_utils.merge(mask_utils.frPyObjects(seg, hw[0], hw[1]))
    elif isinstance(seg["counts"], list):
        rle = mask_utils.frPyObjects(seg, hw[0], hw[1])
    else:
        return {"size": list(hw), "counts": seg["counts"]}
    return {"size": [int(v) for v in rle["size"]], "counts": rle["counts"].decode("ascii")}


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def check_entry(e, images: dict, categories: set[int]) -> str | None:
    """What is wrong with one result entry (before its segmentation), or None."""
    if not isinstance(e, dict):
        return "not a JSON object"
    if type(e.get("image_id")) is not int or e["image_id"] not in images:
        return f"image_id {e.get('image_id')!r} is not an image of the dataset"
    if type(e.get("category_id")) is not int or e["category_id"] not in categories:
        return f"category_id {e.get('category_id')!r} is not a category of the dataset ({sorted(categories)})"
    if not _number(e.get("score")) or not math.isfinite(e["score"]) or e["score"] < 0:
        return f"score {e.get('score')!r} must be a finite number >= 0"
    box = e.get("bbox")
    if box is not None and not (isinstance(box, list) and len(box) == 4 and all(_number(v) and math.isfinite(v)
                                                                                 for v in box)
                                and box[2] >= 0 and box[3] >= 0):
        return "bbox must be [x, y, w, h], finite, with w and h >= 0"
    if "segmentation" not in e and box is None:
        return "has neither segmentation nor bbox"
    return None


def _normalise(e: dict, hw: tuple[int, int], has_masks: bool) -> tuple[dict | None, str | None]:
    """(the checked entry in our one form, None) or (None, what is wrong)."""
    out = {"image_id": e["image_id"], "category_id": e["category_id"], "score": float(e["score"])}
    if e.get("bbox") is not None:
        out["bbox"] = [float(v) for v in e["bbox"]]
    if not has_masks:
        return out, None
    seg = e.get("segmentation")
    if isinstance(seg, dict):
        why = check_rle(seg, hw)
    elif isinstance(seg, list):
        why = check_polygons(seg)
    else:
        why = "segmentation must be an RLE object or a list of polygons"
    if why is None:
        out["segmentation"] = to_rle(seg, hw)
    return (None, why) if why else (out, None)


def read_results(path: Path) -> list:
    """The JSON list in a results file; anything else is a one-line PredictionError."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        why = getattr(err, "strerror", None) or str(err).splitlines()[0][:120]
        raise PredictionError(f"{path}: cannot be read as JSON ({why}); pass a COCO results file") from None
    if not isinstance(data, list):
        raise PredictionError(f"{path}: expected a JSON list of COCO results, got a {type(data).__name__}")
    return data


def load_predictions(path: Path, images: dict[int, tuple[int, int]], categories: set[int]) -> Predictions:
    """Read and check ``path`` against ``images`` (id → (height, width)) and ``categories`` (ids).

    The first bad entry raises a PredictionError naming its index and image.
    """
    data = read_results(path)
    has_masks = not data or any(isinstance(e, dict) and "segmentation" in e for e in data)  # empty: AP 0, PQ 0
    entries = []
    for i, e in enumerate(data):
        why = check_entry(e, images, categories)
        if why is None and has_masks and "segmentation" not in e:
            why = "has no segmentation while other entries do (give masks for all or for none)"
        if why is None:
            norm, why = _normalise(e, images[e["image_id"]], has_masks)
        if why is not None:
            where = f" (image_id {e['image_id']})" if isinstance(e, dict) and "image_id" in e else ""
            raise PredictionError(f"{path}: entry {i}{where}: {why}; fix or drop the entry")
        entries.append(norm)
    return Predictions(Path(path), tuple(entries), has_masks)

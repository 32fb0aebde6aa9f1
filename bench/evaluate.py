"""Speed of ``mine_o3d.evaluate`` on a large split.

    python bench/evaluate.py [--images 1000] [--per-image 20] [--quick]

Writes a synthetic ground truth of ``--images`` 640×480 frames in mine_o3d's
layout (instances.json, panoptic.json, panoptic PNGs: 16 equipment rectangles
over a wall, a void strip) and ``--per-image`` predictions per frame (the
instances shifted and grown at random, some dropped, a few invented, random
scores), then times the whole evaluation (reading, checking, COCOeval segm and
bbox, the panoptic merge, PQ and the IoUs) and each of its stages, and writes
the ``evaluate`` block of docs/performance.md. The target: 1,000 images with
20 predictions each in under a minute on 2 cores. ``--quick``: 50 images.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_utils
from report import publish, table

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mine_o3d.core.classes import panoptic_categories  # noqa: E402
from mine_o3d.evaluation.run import run  # noqa: E402

H, W, THINGS = 480, 640, 16


def rle(m: np.ndarray) -> dict:
    r = mask_utils.encode(np.asfortranarray(m.astype(np.uint8)))
    return {"size": [H, W], "counts": r["counts"].decode("ascii")}


def frame(rng: np.random.Generator) -> tuple[np.ndarray, list]:
    """One frame's segment map (wall = 2, void = 0 in the bottom rows) and its things (id, category, mask)."""
    ids = np.full((H, W), 2, np.int64)
    ids[-8:] = 0
    things = []
    for k in range(THINGS):
        y, x = int(rng.integers(0, H - 60)), int(rng.integers(0, W - 80))
        ids[y:y + int(rng.integers(8, 60)), x:x + int(rng.integers(8, 80))] = 4 + k
    for k in range(THINGS):
        m = ids == 4 + k
        if m.sum() >= 4:
            things.append((4 + k, int(rng.integers(1, 7)), m))
    return ids, things


def predictions(rng: np.random.Generator, image_id: int, things: list, n: int) -> list[dict]:
    out = []
    for _, cat, m in things[:n]:
        if rng.random() < 0.15:
            continue
        g = np.roll(m, tuple(rng.integers(-4, 5, 2)), axis=(0, 1))
        out.append({"image_id": image_id, "category_id": cat, "segmentation": rle(g), "score": float(rng.random())})
    while len(out) < n:
        m = np.zeros((H, W), bool)
        y, x = int(rng.integers(0, H - 40)), int(rng.integers(0, W - 40))
        m[y:y + 30, x:x + 30] = True
        out.append({"image_id": image_id, "category_id": int(rng.integers(1, 7)), "segmentation": rle(m),
                    "score": float(rng.random())})
    return out


def make(root: Path, n_images: int, per_image: int) -> Path:
    """The synthetic dataset in root/data and its predictions in root/pred.json."""
    rng = np.random.default_rng(0)
    data = root / "data"
    (data / "annotations").mkdir(parents=True)
    (data / "panoptic").mkdir()
    images, anns, pan, preds = [], [], [], []
    for i in range(1, n_images + 1):
        ids, things = frame(rng)
        name = f"scene_000_{i:06d}.png"
        bgr = np.stack([ids // 65536, (ids // 256) % 256, ids % 256], axis=-1).astype(np.uint8)
        cv2.imwrite(str(data / "panoptic" / name), bgr)
        images.append({"id": i, "width": W, "height": H, "file_name": f"panoptic/{name}", "scene": "scene_000"})
        segs = [{"id": 2, "category_id": 8, "area": int((ids == 2).sum()), "iscrowd": 0}]
        for sid, cat, m in things:
            r = rle(m)
            anns.append({"id": len(anns) + 1, "image_id": i, "category_id": cat, "segmentation": r,
                         "area": int(m.sum()), "bbox": mask_utils.toBbox(r).tolist(), "iscrowd": 0})
            segs.append({"id": sid, "category_id": cat, "area": int(m.sum()), "iscrowd": 0})
        pan.append({"image_id": i, "file_name": name, "segments_info": segs})
        preds += predictions(rng, i, things, per_image)
    cats = [c for c in panoptic_categories() if c["isthing"]]
    (data / "annotations" / "instances.json").write_text(json.dumps(
        {"images": images, "annotations": anns, "categories": [{"id": c["id"], "name": c["name"]} for c in cats]}))
    (data / "annotations" / "panoptic.json").write_text(json.dumps(
        {"images": images, "annotations": pan, "categories": panoptic_categories()}))
    (root / "pred.json").write_text(json.dumps(preds))
    return data


def stages(data: Path, pred: Path) -> dict[str, float]:
    """Seconds of each stage of one evaluation, run apart."""
    from mine_o3d.evaluation.predictions import load_predictions
    from mine_o3d.evaluation.score import coco_scores, load_ground_truth, pixel_scores, select_images

    t = {}
    t0 = time.perf_counter()
    gt = load_ground_truth(data)
    ids = select_images(gt, None)
    t["read ground truth"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    preds = load_predictions(pred, gt.sizes(), set(gt.things))
    t["read + check predictions"] = time.perf_counter() - t0
    entries = list(preds.entries)
    for name, fn in (("COCOeval segm", lambda: coco_scores(gt, entries, ids, "segm")),
                     ("COCOeval bbox", lambda: coco_scores(gt, entries, ids, "bbox")),
                     ("merge + PQ + IoUs", lambda: pixel_scores(gt, entries, ids))):
        t0 = time.perf_counter()
        fn()
        t[name] = time.perf_counter() - t0
    return t


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--images", type=int, default=1000)
    p.add_argument("--per-image", type=int, default=20)
    p.add_argument("--quick", action="store_true")
    args = p.parse_args(argv)
    n = 50 if args.quick else args.images
    with tempfile.TemporaryDirectory() as tmp:
        data = make(Path(tmp), n, args.per_image)
        t0 = time.perf_counter()
        m = run(data, Path(tmp) / "pred.json", Path(tmp) / "ev")
        total = time.perf_counter() - t0
        parts = stages(data, Path(tmp) / "pred.json")
    rows = [[k, f"{v:.1f}"] for k, v in parts.items()]
    rows.append(["**whole run** (`mine_o3d.evaluate.run`, files written)", f"**{total:.1f}**"])
    body = (f"{n} images of {W}×{H}, {m['predictions']} predictions ({args.per_image} per image), "
            f"{m['gt_instances']} ground-truth instances; the target is 1,000 images in under 60 s on 2 cores.\n\n"
            + table(["stage", "seconds"], rows))
    publish("evaluate", "## Evaluation speed (`bench/evaluate.py`)", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Scores by how much of each instance is visible: mask AP and PQ in bands of the ground truth's
``visible_fraction`` (a walk with ``outputs.amodal``), what an amodal ground truth is for.

A ground-truth instance belongs to the band of its visible fraction (visible pixels over amodal
pixels). A band's figures count the ground truth of that band alone; a prediction counts in the band
of the instance it is matched to, and an unmatched one (a false positive) in the band of the
instance it overlaps most, or in every band when it overlaps no instance (a detection on the rock
is as wrong beside an occluded pump as beside a clear one):

- **mask AP**: COCOeval's segm AP (IoU 0.50:0.95, per class, averaged) with the instances outside
  the band ignored, as COCO's area ranges ignore them;
- **PQ, SQ, RQ**: panopticapi's matching and counts (mine_o3d/evaluation/metrics.py), pooled over
  the thing classes (a band holds too few instances of a class for a per-class mean).
"""

from __future__ import annotations

import contextlib
import copy
import io

import numpy as np

# (label, lowest visible fraction, highest): a fraction on a boundary goes to the band above it
BANDS = (("≥ 0.75", 0.75, 1.0), ("0.25–0.75", 0.25, 0.75), ("< 0.25", 0.0, 0.25))
SCALE = 1e6  # visible fractions as COCOeval "areas", so that its area ranges are the bands


def band_of(fraction: float) -> int:
    """Index into BANDS of a visible fraction."""
    return next(k for k, (_, lo, _) in enumerate(BANDS) if fraction >= lo)


def has_visibility(gt) -> bool:
    """Whether the ground truth has visible fractions (a walk with outputs.amodal)."""
    return any("visible_fraction" in a for a in gt.coco.dataset.get("annotations", []))


def fractions(gt, image_id: int) -> dict[int, float]:
    """Instance id → visible fraction of the image's annotated instances."""
    anns = gt.coco.loadAnns(gt.coco.getAnnIds(imgIds=[image_id], iscrowd=False))
    return {a["instance_id"]: float(a["visible_fraction"]) for a in anns if "visible_fraction" in a}


def new_counts() -> list[list]:
    """Per band [tp, fp, fn, Σ IoU]."""
    return [[0, 0, 0, 0.0] for _ in BANDS]


def add_image(counts: list[list], trace: dict, pairs: dict, vis: dict[int, float]) -> None:
    """One image's PQ matches (``trace`` of metrics.pq_image, ``pairs`` its overlaps) into ``counts``."""
    for g, iou in trace["tp"].items():
        if g in vis:
            c = counts[band_of(vis[g])]
            c[0] += 1
            c[3] += iou
    for g in trace["fn"]:
        if g in vis:
            counts[band_of(vis[g])][2] += 1
    for p in trace["fp"]:
        over = {g: n for (g, q), n in pairs.items() if q == p and g in vis}
        if over:
            counts[band_of(vis[max(sorted(over), key=over.get)])][1] += 1
        else:
            for c in counts:
                c[1] += 1


def band_ap(gt, entries: list[dict], image_ids: list[int]) -> list[float | None]:
    """Mask AP of each band (None where the band has no ground truth)."""
    from pycocotools import mask as mask_utils
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    data = copy.deepcopy(gt.coco.dataset)
    for a in data["annotations"]:
        a["area"] = SCALE * float(a.get("visible_fraction", 1.0))
    with contextlib.redirect_stdout(io.StringIO()):
        coco = COCO()
        coco.dataset = data
        coco.createIndex()
    res = [{k: e[k] for k in ("image_id", "category_id", "score", "segmentation")} for e in entries]
    best = _best_fractions(coco, res, mask_utils)
    out = []
    for k, (_, lo, hi) in enumerate(BANDS):
        top = hi * SCALE if k == 0 else hi * SCALE - 1.0
        if not any(lo * SCALE <= a["area"] <= top for a in data["annotations"] if a["image_id"] in image_ids):
            out.append(None)
            continue
        if not res:
            out.append(0.0)
            continue
        with contextlib.redirect_stdout(io.StringIO()):
            dets = coco.loadRes(copy.deepcopy(res))
            for j, d in enumerate(dets.dataset["annotations"]):  # unmatched: the band of the instance it overlaps
                d["area"] = best[j] if best[j] is not None else (lo + hi) / 2 * SCALE
            ev = COCOeval(coco, dets, "segm")
            ev.params.imgIds, ev.params.catIds = image_ids, sorted(gt.things)
            ev.params.areaRng, ev.params.areaRngLbl = [[lo * SCALE, top]], ["band"]
            ev.evaluate()
            ev.accumulate()
        prec = ev.eval["precision"][:, :, :, 0, -1]
        out.append(float(prec[prec > -1].mean()) if (prec > -1).any() else None)
    return out


def _best_fractions(coco, res: list[dict], mask_utils) -> list[float | None]:
    """Per result: the scaled visible fraction of the same-class instance it overlaps most (None: none)."""
    out = []
    for r in res:
        anns = coco.loadAnns(coco.getAnnIds(imgIds=[r["image_id"]], catIds=[r["category_id"]], iscrowd=False))
        if not anns:
            out.append(None)
            continue
        ious = np.asarray(mask_utils.iou([r["segmentation"]], [coco.annToRLE(a) for a in anns], [0] * len(anns)))
        j = int(np.argmax(ious[0]))
        out.append(anns[j]["area"] if ious[0, j] > 0 else None)
    return out


def summary(ap: list[float | None], counts: list[list]) -> list[dict]:
    """The figures of metrics.json's ``occlusion``: one entry per band."""
    out = []
    for (label, lo, hi), a, (tp, fp, fn, iou) in zip(BANDS, ap, counts, strict=True):
        denom = tp + 0.5 * fp + 0.5 * fn
        out.append({"band": label, "visible_fraction": [lo, hi], "gt_instances": tp + fn, "segm_ap": a,
                    "pq": iou / denom if tp + fn else None, "sq": iou / tp if tp else None,
                    "rq": tp / denom if tp + fn else None, "tp": tp, "fp": fp, "fn": fn})
    return out

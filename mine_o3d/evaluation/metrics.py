"""Segmentation metrics on boolean masks and segment maps: IoU, Dice,
boundary F-score and Panoptic Quality.

Panoptic Quality is panopticapi's ``pq_compute`` (Kirillov et al. 2019), rule
for rule: a predicted and a ground-truth segment match only when they have the
same category and IoU > 0.5 (which makes matches unique), the union leaves out
the prediction's pixels on ground-truth void, crowd segments are never matched
nor missed, an unmatched prediction lying more than half on void (or on its
class's crowd region) is no false positive, and PQ = Σ IoU / (TP + ½ FP + ½ FN)
per category, averaged over the categories with any TP, FP or FN.
tests/test_evaluate.py checks it against panopticapi-lite to 1e-9.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks; 1.0 when both are empty."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def dice(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    total = np.count_nonzero(a) + np.count_nonzero(b)
    return 1.0 if total == 0 else 2 * np.count_nonzero(a & b) / total


def boundary(mask: np.ndarray) -> np.ndarray:
    """Pixels of the mask with a 4-neighbour outside it."""
    m = np.asarray(mask, bool)
    return m & ~ndimage.binary_erosion(m, structure=ndimage.generate_binary_structure(2, 1), border_value=0)


def boundary_f(pred: np.ndarray, ref: np.ndarray, tol_px: float = 1.0) -> float:
    """Boundary F-score: boundary pixels within ``tol_px`` of the other's boundary."""
    bp, br = boundary(pred), boundary(ref)
    if not bp.any() and not br.any():
        return 1.0
    if not bp.any() or not br.any():
        return 0.0
    dist_to_ref = ndimage.distance_transform_edt(~br)
    dist_to_pred = ndimage.distance_transform_edt(~bp)
    precision = float(np.mean(dist_to_ref[bp] <= tol_px))
    recall = float(np.mean(dist_to_pred[br] <= tol_px))
    return 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)


def max_inscribed_width(mask: np.ndarray) -> float:
    """Width in pixels of the widest disc that fits in the mask (2 × max distance to outside)."""
    m = np.pad(np.asarray(mask, bool), 1)
    return 0.0 if not m.any() else 2.0 * float(ndimage.distance_transform_edt(m).max())


PQ_MATCH_IOU = 0.5  # panopticapi: a match needs IoU > 0.5
VOID_SHARE = 0.5  # panopticapi: an unmatched prediction more than half on void (or crowd) is ignored
ID_SPAN = 2**32  # segment ids are below 2^24 in panoptic PNGs; pairs are keyed as gt · 2^32 + pred


def segment_overlaps(gt_ids: np.ndarray, pred_ids: np.ndarray, void: int = 0) -> tuple[dict, dict]:
    """Pixel counts of two segment-id maps (same shape, ids >= 0 and < 2^32).

    Returns ``(pairs, pred_area)``: ``pairs[(g, p)]`` the pixels with ground-truth
    id ``g`` and predicted id ``p`` for every predicted id ``p != void`` (``g`` may
    be void), ``pred_area[p]`` the pixels of each predicted segment.
    """
    gt_ids, pred_ids = np.asarray(gt_ids), np.asarray(pred_ids)
    if gt_ids.shape != pred_ids.shape:
        raise ValueError(f"segment maps differ in shape: {gt_ids.shape} vs {pred_ids.shape}")
    sel = pred_ids != void
    p = pred_ids[sel].astype(np.int64)
    keys, counts = np.unique(gt_ids[sel].astype(np.int64) * ID_SPAN + p, return_counts=True)
    pairs = {(int(k // ID_SPAN), int(k % ID_SPAN)): int(c) for k, c in zip(keys, counts)}
    ids, areas = np.unique(p, return_counts=True)
    return pairs, {int(i): int(a) for i, a in zip(ids, areas)}


def pq_image(pairs: dict, pred_area: dict, gt_segments: dict, pred_categories: dict, void: int = 0,
             trace: dict | None = None) -> dict:
    """One image's PQ counts per category, as panopticapi's ``pq_compute_single_core``.

    ``pairs``, ``pred_area``: from ``segment_overlaps``; ``gt_segments``: id →
    ``{category_id, area, iscrowd}`` (the ground truth's segments_info: areas as
    recorded there); ``pred_categories``: predicted id → category id (segments
    without a pixel are not segments). Returns category → [tp, fp, fn, Σ IoU].
    ``trace``, if given, is filled with the matches: ``tp`` {gt id: IoU}, ``fn``
    [gt ids], ``fp`` [predicted ids].
    """
    if trace is not None:
        trace.update(tp={}, fn=[], fp=[])
    stats: dict[int, list] = {}

    def add(cat: int, k: int, v: float = 1.0) -> None:
        stats.setdefault(cat, [0, 0, 0, 0.0])[k] += v

    gt_matched, pred_matched = set(), set()
    for (g, p), inter in pairs.items():
        seg = gt_segments.get(g)
        if seg is None or seg.get("iscrowd", 0) == 1 or seg["category_id"] != pred_categories.get(p):
            continue
        union = pred_area[p] + seg["area"] - inter - pairs.get((void, p), 0)
        if inter / union > PQ_MATCH_IOU:
            add(seg["category_id"], 0)
            add(seg["category_id"], 3, inter / union)
            if trace is not None:
                trace["tp"][g] = inter / union
            gt_matched.add(g)
            pred_matched.add(p)
    crowd = {}
    for g, seg in gt_segments.items():
        if g in gt_matched:
            continue
        if seg.get("iscrowd", 0) == 1:
            crowd[seg["category_id"]] = g  # as panopticapi: the last crowd segment of a class
            continue
        add(seg["category_id"], 2)
        if trace is not None:
            trace["fn"].append(g)
    for p, area in pred_area.items():
        if p in pred_matched:
            continue
        cat = pred_categories[p]
        ignored = pairs.get((void, p), 0) + (pairs.get((crowd[cat], p), 0) if cat in crowd else 0)
        if ignored / area <= VOID_SHARE:
            add(cat, 1)
            if trace is not None:
                trace["fp"].append(p)
    return stats


def pq_accumulate(total: dict, stats: dict) -> dict:
    """Add one image's ``pq_image`` counts into ``total`` (changed in place and returned)."""
    for cat, s in stats.items():
        t = total.setdefault(cat, [0, 0, 0, 0.0])
        for k in range(4):
            t[k] += s[k]
    return total


def pq_average(total: dict, categories) -> tuple[dict, dict]:
    """(pq, sq, rq, n) averaged over the ``categories`` with any TP, FP or FN, and
    the figures per category (None where a category has none): panopticapi's
    ``pq_average``, except that no category present gives None instead of a
    ZeroDivisionError."""
    per, n, sums = {}, 0, np.zeros(3)
    for cat in categories:
        tp, fp, fn, iou_sum = total.get(cat, [0, 0, 0, 0.0])
        if tp + fp + fn == 0:
            per[cat] = {"pq": None, "sq": None, "rq": None, "tp": 0, "fp": 0, "fn": 0}
            continue
        denom = tp + 0.5 * fp + 0.5 * fn
        q = (iou_sum / denom, iou_sum / tp if tp else 0.0, tp / denom)
        per[cat] = {"pq": q[0], "sq": q[1], "rq": q[2], "tp": int(tp), "fp": int(fp), "fn": int(fn)}
        sums += q
        n += 1
    mean = (sums / n).tolist() if n else [None] * 3
    return {"pq": mean[0], "sq": mean[1], "rq": mean[2], "n": n}, per


def panoptic_quality(pred: np.ndarray, ref: np.ndarray, pred_category: dict, ref_category: dict,
                     void: int = 0) -> dict:
    """PQ of one pair of segment-id maps (same shape); id ``void`` is void in both.

    ``pred_category``, ``ref_category``: segment id → category id. The reference's
    areas are counted from ``ref``. Returns pq, sq, rq (averaged over the
    categories present), n, and tp, fp, fn summed over categories.
    """
    ids, areas = np.unique(np.asarray(ref), return_counts=True)
    gt_segments = {int(i): {"category_id": ref_category[int(i)], "area": int(a), "iscrowd": 0}
                   for i, a in zip(ids, areas) if i != void}
    pairs, pred_area = segment_overlaps(ref, pred, void)
    stats = pq_image(pairs, pred_area, gt_segments, pred_category, void)
    summary, _ = pq_average(stats, sorted(stats))
    tp, fp, fn = (sum(int(s[k]) for s in stats.values()) for k in range(3))
    return {**summary, "tp": tp, "fp": fp, "fn": fn}

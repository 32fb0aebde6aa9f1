"""Segmentation metrics on boolean masks and instance maps: IoU, Dice,
boundary F-score and Panoptic Quality.

PQ = Σ IoU(matched) / (TP + ½ FP + ½ FN), a match being a pair with IoU > 0.5
(unique by construction, Kirillov et al. 2019).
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


def panoptic_quality(pred: np.ndarray, ref: np.ndarray, ignore: int = 0) -> dict:
    """PQ of two segment-id maps (same shape); segments with id ``ignore`` are void.

    Returns pq, sq (mean IoU of matches), rq, tp, fp, fn.
    """
    pred, ref = np.asarray(pred).ravel(), np.asarray(ref).ravel()
    pairs, counts = np.unique(np.stack([pred, ref]), axis=1, return_counts=True)
    area_p = dict(zip(*np.unique(pred, return_counts=True)))
    area_r = dict(zip(*np.unique(ref, return_counts=True)))
    matched_p, matched_r, ious = set(), set(), []
    for (p, r), inter in zip(pairs.T, counts):
        if p == ignore or r == ignore:
            continue
        u = area_p[p] + area_r[r] - inter
        v = inter / u
        if v > 0.5:
            matched_p.add(p)
            matched_r.add(r)
            ious.append(v)
    tp = len(ious)
    fp = sum(1 for p in area_p if p != ignore and p not in matched_p)
    fn = sum(1 for r in area_r if r != ignore and r not in matched_r)
    denom = tp + 0.5 * fp + 0.5 * fn
    pq = 0.0 if denom == 0 else float(sum(ious)) / denom
    sq = 0.0 if tp == 0 else float(np.mean(ious))
    rq = 0.0 if denom == 0 else tp / denom
    return {"pq": pq, "sq": sq, "rq": rq, "tp": tp, "fp": fp, "fn": fn}

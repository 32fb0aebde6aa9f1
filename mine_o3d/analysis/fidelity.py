"""Label fidelity: an exact supersampled reference and the label variants we
compare with it (grid size, grid→image mapping, tracer, simplification).

The reference casts s×s rays per image pixel through sub-pixel centres
``(x + (i + ½)/s, y + (j + ½)/s)`` and keeps, per pixel, the majority instance
(ties → the smaller id) and its coverage fraction.
"""

from __future__ import annotations

from types import MappingProxyType

import cv2
import numpy as np
from pycocotools import mask as mask_utils
from skimage import measure

from ..dataset.annotate import trace, upsample_nearest
from ..sensors.raycast import majority

# The fidelity criterion the default labels are held to, against the REFERENCE_S×REFERENCE_S
# reference (docs/fidelity.md): IoU pooled over every thing instance of at least MIN_PX
# reference pixels, and the per-instance mean over those of at least MEAN_MIN_PX. A mean
# over instances of a few pixels is not used: there it measures the reference's own
# aliasing (bench/reference_check.py compares 8×8 with 16×16).
REFERENCE_S = 8
MIN_PX = 4
MEAN_MIN_PX = 100
POOLED_IOU_MIN = 0.995
MEAN_IOU_MIN = 0.985


def reference(labeller_hi, world_from_camera: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
    """Majority instance map and coverage from a Labeller built with an
    (W·s, H·s) grid (its cell centres are the sub-pixel sample points)."""
    return majority(labeller_hi.cast(world_from_camera).instance, s)


# ---------------------------------------------------------------- variants
def polygons_package(mask: np.ndarray) -> tuple[list[np.ndarray], bool]:
    """Our pixel-edge outlines: (outer polygons in (x, y), has_holes)."""
    lines = trace(mask)
    return lines.outer, bool(lines.holes)


def polygons_opencv(mask: np.ndarray) -> tuple[list[np.ndarray], bool]:
    """cv2.findContours on pixel centres (CHAIN_APPROX_SIMPLE), outer borders."""
    cs, hier = cv2.findContours(mask.astype(np.uint8), cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    outer = [c[:, 0, :].astype(np.float64) for c, h in zip(cs, hier[0]) if h[3] == -1] if cs else []
    holes = bool(cs) and any(h[3] != -1 for h in hier[0])
    return outer, holes


def polygons_skimage(mask: np.ndarray) -> tuple[list[np.ndarray], bool]:
    """skimage.measure.find_contours at level 0.5 (sub-pixel, pixel centres), (row, col) → (x, y)."""
    padded = np.pad(mask.astype(np.float32), 1)
    cs = measure.find_contours(padded, 0.5)
    return [c[:, ::-1] - 1.0 for c in cs], False  # holes are not told apart from pieces


TRACERS = MappingProxyType({"package": polygons_package, "opencv": polygons_opencv, "skimage": polygons_skimage})


def simplify(poly: np.ndarray, tol_px: float) -> np.ndarray:
    if tol_px <= 0 or len(poly) < 4:
        return poly
    return cv2.approxPolyDP(poly.astype(np.float32)[:, None, :], tol_px, True)[:, 0, :].astype(np.float64)


def decode_polygons(polys: list[np.ndarray], h: int, w: int) -> np.ndarray:
    flat = [p.ravel().tolist() for p in polys if len(p) >= 3]
    if not flat:
        return np.zeros((h, w), bool)
    return mask_utils.decode(mask_utils.merge(mask_utils.frPyObjects(flat, h, w))).astype(bool)


def variant_mask(grid_map: np.ndarray, i: int, width: int, height: int, *, mapping: str,
                 tracer: str = "package", tol_px: float = 0.0) -> tuple[np.ndarray, dict]:
    """The image-size mask that a label variant yields for instance ``i``.

    mapping : "rle" (nearest upsampling of the grid, exact RLE) or "polygon"
        (trace on the grid, scale to the image, decode as COCO does).
    Returns the mask and {'segmentation': what would be written}.
    """
    rows, cols = grid_map.shape
    if mapping == "rle":
        m = upsample_nearest(grid_map, width, height) == i
        rle = mask_utils.encode(np.asfortranarray(m.astype(np.uint8)))
        rle["counts"] = rle["counts"].decode("ascii")
        return m, {"segmentation": rle}
    polys, _ = TRACERS[tracer](grid_map == i)
    scale = np.array([width / cols, height / rows])
    if tracer != "package":  # pixel-centre tracers: centres sit at +0.5 in image coordinates
        polys = [(p + 0.5) for p in polys]
    polys = [simplify(p * scale, tol_px) for p in polys]
    m = decode_polygons(polys, height, width)
    return m, {"segmentation": [[round(float(v), 2) for v in p.ravel()] for p in polys]}


def annotated_ids(scene) -> frozenset[int]:
    """The instance ids of a scene that COCO annotates: things of a labelled class (not clutter, not stuff)."""
    by_name = scene.classes.by_name
    return frozenset(o.id for o in scene.objects if by_name[o.class_name].isthing and by_name[o.class_name].labelled)


def overlaps(pred_map: np.ndarray, ref_map: np.ndarray, first_id: int, ids: frozenset[int] | None = None) -> np.ndarray:
    """(n, 3) int64 rows (reference area, intersection, union) of every
    instance id ≥ ``first_id`` (and in ``ids``, when given: the annotated
    ones, :func:`annotated_ids`) with at least MIN_PX pixels in ``ref_map``;
    both maps (H, W) at image resolution."""
    found, areas = np.unique(ref_map, return_counts=True)
    rows = []
    for i, a in zip(found, areas):
        if i < first_id or a < MIN_PX or (ids is not None and int(i) not in ids):
            continue
        p, r = pred_map == i, ref_map == i
        rows.append((int(a), int(np.count_nonzero(p & r)), int(np.count_nonzero(p | r))))
    return np.array(rows, dtype=np.int64).reshape(-1, 3)


def criterion(rows: np.ndarray) -> dict:
    """The fidelity criterion on :func:`overlaps` rows (of any number of poses):
    pooled IoU, mean IoU over instances of ≥ MEAN_MIN_PX, and whether both pass."""
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, 3)
    big = rows[rows[:, 0] >= MEAN_MIN_PX]
    pooled = float(rows[:, 1].sum() / rows[:, 2].sum()) if len(rows) else float("nan")
    mean = float(np.mean(big[:, 1] / big[:, 2])) if len(big) else float("nan")
    return {"pooled_iou": pooled, "mean_iou_100": mean, "instances": len(rows), "instances_100": len(big),
            "passes": bool(pooled >= POOLED_IOU_MIN and mean >= MEAN_IOU_MIN)}

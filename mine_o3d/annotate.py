"""Instance maps → per-instance COCO annotations: RLE, polygons, bbox, area.

Outlines: each 8-connected piece of an instance is traced along the pixel
*edges* (vertices at pixel corners), so that the polygon covers exactly the
pixels of the piece: pycocotools rasterises such a polygon back to the same
pixels, and a one-pixel-wide ladder rung keeps its width. Outer outlines run
clockwise in image coordinates (x right, y down), hole outlines
counter-clockwise.

The tracing is boundary following (Suzuki & Abe's border follower, as in
OpenCV) run on the mask's closure on the corner lattice: a (2h+1)×(2w+1) image
in which pixel (r, c) is the lattice point (2r+1, 2c+1) and its edges and
corners are the points between, so the border pixels of the closure are the
corners and edges of the outline.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pycocotools import mask as mask_utils
from scipy import ndimage

_EIGHT = np.ones((3, 3), dtype=bool)
_FOUR = ndimage.generate_binary_structure(2, 1)


def upsample_nearest(grid_map: np.ndarray, width: int, height: int) -> np.ndarray:
    """Map a (rows, cols) label grid to (height, width) image pixels: pixel
    (y, x) takes the grid cell that contains its centre (x + 0.5, y + 0.5)."""
    rows, cols = grid_map.shape[:2]
    if (rows, cols) == (height, width):
        return grid_map
    ci = np.minimum(((np.arange(width) + 0.5) * cols / width).astype(np.int64), cols - 1)
    ri = np.minimum(((np.arange(height) + 0.5) * rows / height).astype(np.int64), rows - 1)
    return grid_map[ri[:, None], ci[None, :]]


def _closure_lattice(mask: np.ndarray) -> np.ndarray:
    h, w = mask.shape
    m = mask.astype(np.uint8)
    p = np.pad(m, 1)
    lat = np.zeros((2 * h + 1, 2 * w + 1), np.uint8)
    lat[0::2, 0::2] = p[:-1, :-1] | p[1:, :-1] | p[:-1, 1:] | p[1:, 1:]
    lat[1::2, 1::2] = m
    lat[1::2, 0::2] = p[1:-1, :-1] | p[1:-1, 1:]
    lat[0::2, 1::2] = p[:-1, 1:-1] | p[1:, 1:-1]
    return lat


def _outer_outlines(mask: np.ndarray) -> list[np.ndarray]:
    """Corner-lattice outer outlines of every 8-connected piece, (k, 2) (x, y)."""
    lat = _closure_lattice(mask)
    contours, hierarchy = cv2.findContours(lat, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    out = []
    for c, h in zip(contours, hierarchy[0] if hierarchy is not None else []):
        if h[3] != -1:  # a hole of the closure: traced separately below
            continue
        pts = _simplify(_restore_corners(c[:, 0, :].astype(np.int64))).astype(np.float64) / 2.0
        if signed_area(pts) < 0:
            pts = pts[::-1]
        out.append(pts)
    return out


def _restore_corners(p: np.ndarray) -> np.ndarray:
    """Put back the pixel corners the 8-connected follower cuts.

    Border points of the closure are pixel edges (one odd lattice coordinate)
    and corners (both even); the follower may step diagonally from one edge
    point to the next, skipping the corner between them. The skipped point is
    the one of the two candidates whose coordinates are both even.
    """
    if len(p) < 2:
        return p
    q = np.roll(p, -1, axis=0)
    d = q - p
    diag = (np.abs(d[:, 0]) == 1) & (np.abs(d[:, 1]) == 1)
    if not diag.any():
        return p
    a = np.stack([q[:, 0], p[:, 1]], -1)  # (x_next, y_cur)
    b = np.stack([p[:, 0], q[:, 1]], -1)  # (x_cur, y_next)
    a_even = (a[:, 0] % 2 == 0) & (a[:, 1] % 2 == 0)
    mid = np.where(a_even[:, None], a, b)
    idx = np.flatnonzero(diag)
    return np.insert(p, idx + 1, mid[idx], axis=0)


def _simplify(p: np.ndarray) -> np.ndarray:
    """Drop points where the outline goes straight on (exact, no tolerance)."""
    if len(p) < 4:
        return p
    prev = p - np.roll(p, 1, axis=0)
    nxt = np.roll(p, -1, axis=0) - p
    turn = (prev[:, 0] * nxt[:, 1] - prev[:, 1] * nxt[:, 0] != 0) | (np.sum(prev * nxt, axis=1) <= 0)
    return p[turn]


def signed_area(pts: np.ndarray) -> float:
    """Shoelace area in image coordinates: > 0 for clockwise on screen (y down)."""
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


@dataclass(frozen=True)
class Outlines:
    outer: list[np.ndarray]  # clockwise, one per 8-connected piece
    holes: list[np.ndarray]  # counter-clockwise, one per 4-connected hole


def trace(mask: np.ndarray, offset: tuple[float, float] = (0.0, 0.0)) -> Outlines:
    """Trace a binary mask (h, w). Returns pixel-corner outlines in (x, y),
    shifted by ``offset`` (x0, y0), e.g. a crop's origin."""
    mask = np.asarray(mask, dtype=bool)
    outer = _outer_outlines(mask)
    filled = ndimage.binary_fill_holes(mask, structure=_FOUR)
    holes_mask = filled & ~mask
    holes = []
    if holes_mask.any():
        lab, n = ndimage.label(holes_mask, structure=_FOUR)
        for k in range(1, n + 1):
            for pts in _outer_outlines(lab == k):
                holes.append(pts[::-1])
    off = np.asarray(offset, dtype=np.float64)
    return Outlines([p + off for p in outer], [p + off for p in holes])


def count_pieces(mask: np.ndarray) -> int:
    return int(ndimage.label(mask, structure=_EIGHT)[1])


# ---------------------------------------------------------------- COCO
def rle_from_runs(instance_map: np.ndarray, ids: np.ndarray) -> dict[int, dict]:
    """Compressed COCO RLE for every id in ``ids`` from one pass over the map.

    COCO RLE counts alternate background/foreground run lengths over the
    image in column-major order, starting with background.
    """
    h, w = instance_map.shape
    flat = np.asarray(instance_map).ravel(order="F")
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [flat.size]])
    vals = flat[starts]
    order = np.argsort(vals, kind="stable")
    vals_sorted = vals[order]
    out = {}
    for i in ids:
        lo, hi = np.searchsorted(vals_sorted, [i, i + 1])
        sel = order[lo:hi]
        s, e = starts[sel], ends[sel]
        counts = np.empty(2 * len(s) + 1, dtype=np.int64)
        counts[0] = s[0]
        counts[1:-1:2] = e - s
        counts[2:-1:2] = s[1:] - e[:-1]
        counts[-1] = flat.size - e[-1]
        rle = mask_utils.frPyObjects({"counts": counts.tolist(), "size": [h, w]}, h, w)
        rle["counts"] = rle["counts"].decode("ascii")
        out[int(i)] = rle
    return out


@dataclass(frozen=True)
class InstanceAnnotation:
    instance_id: int
    area: int
    bbox_xywh: tuple[int, int, int, int]
    num_pieces: int
    segmentation: object  # COCO RLE dict or list of polygons


def annotate(grid_map: np.ndarray, ids: list[int], width: int, height: int, *, polygons: bool,
             min_area: int) -> list[InstanceAnnotation]:
    """COCO annotations for ``ids`` of a (rows, cols) instance grid, in the
    pixels of a ``width × height`` image.

    RLE, area and bbox come from the grid mapped to the image by
    :func:`upsample_nearest` (exact). With ``polygons``, masks without holes
    get polygons traced on the grid and scaled to the image (corner (c, r) →
    (c·W/cols, r·H/rows)); masks with holes keep RLE, since COCO polygons
    cannot hold holes (pycocotools unions the parts).
    min_area : instances with fewer image pixels are left out.
    """
    rows, cols = grid_map.shape
    image_map = upsample_nearest(grid_map, width, height)
    slices = ndimage.find_objects(image_map)
    areas = np.bincount(image_map.ravel(), minlength=len(slices) + 1)
    keep = [i for i in ids if 0 < i < len(areas) and areas[i] >= min_area]
    rles = rle_from_runs(image_map, np.array(keep, dtype=image_map.dtype)) if keep else {}
    grid_slices = ndimage.find_objects(grid_map) if polygons else None
    scale = np.array([width / cols, height / rows])
    out = []
    for i in keep:
        sl = slices[i - 1]
        y0, x0 = sl[0].start, sl[1].start
        seg: object = rles[i]
        if polygons:
            gs = grid_slices[i - 1]
            lines = trace(grid_map[gs] == i, (gs[1].start, gs[0].start))
            if not lines.holes:
                seg = [[round(float(v), 4) for v in (p * scale).ravel()] for p in lines.outer]
            pieces = len(lines.outer)
        else:
            pieces = count_pieces(image_map[sl] == i)
        out.append(
            InstanceAnnotation(
                instance_id=int(i),
                area=int(areas[i]),
                bbox_xywh=(int(x0), int(y0), int(sl[1].stop - x0), int(sl[0].stop - y0)),
                num_pieces=pieces,
                segmentation=seg,
            )
        )
    return out


def panoptic_segments(image_map: np.ndarray, category_of: dict[int, int], min_area: int) -> tuple[np.ndarray, list[dict]]:
    """COCO panoptic segments of an image-resolution id map (H, W).

    Segment ids are the scene's instance ids (stuff surfaces included);
    segments under ``min_area`` pixels become void (0). Returns the segment
    map and ``segments_info`` sorted by id.
    """
    areas = np.bincount(image_map.ravel())
    small = np.flatnonzero((areas > 0) & (areas < min_area))
    seg = image_map
    if len(small):
        seg = np.where(np.isin(image_map, small), 0, image_map).astype(image_map.dtype)
    slices = ndimage.find_objects(seg)
    info = []
    for i, sl in enumerate(slices, start=1):
        if sl is None:
            continue
        info.append({
            "id": i,
            "category_id": category_of[i],
            "area": int(areas[i]),
            "bbox": [int(sl[1].start), int(sl[0].start), int(sl[1].stop - sl[1].start), int(sl[0].stop - sl[0].start)],
            "iscrowd": 0,
        })
    return seg, info

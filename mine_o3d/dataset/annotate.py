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

from ..core._cv import LUT16
from ..core.geometry import readonly

_FOUR = readonly(ndimage.generate_binary_structure(2, 1))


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
    """Number of 8-connected pieces of a binary mask."""
    n, _ = cv2.connectedComponents(np.ascontiguousarray(mask, dtype=np.uint8), connectivity=8)
    return int(n) - 1  # label 0 is the background


# ---------------------------------------------------------------- COCO
class Runs:
    """Column-major runs of equal ids in an (H, W) id map, split at column
    boundaries: one pass over the image gives every id's area, bounding box
    and COCO RLE (COCO RLE is column-major, starting with background).

    Everything is computed per id at once, on the runs sorted by id (within
    an id they stay in image order): no per-id pass over the image and no
    per-id numpy work but a slice.
    """

    def __init__(self, id_map: np.ndarray):
        h, w = id_map.shape
        self.shape = (h, w)
        if id_map.dtype in (np.uint8, np.uint16, np.int32):  # OpenCV's transpose: ~8x numpy's copy
            flat = cv2.transpose(np.ascontiguousarray(id_map)).ravel()  # column-major order
        else:
            flat = np.ascontiguousarray(id_map.T).ravel()
        change = flat[1:] != flat[:-1]
        change[h - 1 :: h] = True  # runs never cross into the next column
        starts = np.flatnonzero(np.concatenate([[True], change]))
        lengths = np.diff(np.append(starts, flat.size))
        values = flat[starts].astype(np.int64)
        order = np.argsort(values, kind="stable")  # by id, image order within an id
        s, ln, v = starts[order], lengths[order], values[order]
        first = np.flatnonzero(np.concatenate([[True], v[1:] != v[:-1]]))  # each id's first run
        last = np.append(first[1:], len(v)) - 1
        ids = v[first]
        n = int(ids[-1]) + 1
        self.area = np.zeros(n, np.int64)
        self.area[ids] = np.add.reduceat(ln, first)
        col = s // h
        row0 = s - col * h
        self._box = np.zeros((n, 4), np.int64)  # x0, y0, x1, y1 (inclusive)
        self._box[ids, 0] = col[first]  # runs of an id come in column order
        self._box[ids, 1] = np.minimum.reduceat(row0, first)
        self._box[ids, 2] = col[last]
        self._box[ids, 3] = np.maximum.reduceat(row0 + ln - 1, first)
        # COCO counts per id: merge the runs of an id split only at a column
        # boundary; then [gap, run, gap, run, …, tail] with gaps from the end
        # of the id's previous run (0 for its first) and the tail to the end.
        e = s + ln
        head = np.zeros(len(v), bool)
        head[first] = True
        keep = head.copy()
        keep[1:] |= s[1:] != e[:-1]
        idx = np.flatnonzero(keep)
        ms, me = s[idx], e[np.append(idx[1:], len(v)) - 1]
        group = np.cumsum(head[idx]) - 1  # merged run → its id's position in ids
        g_first = np.flatnonzero(head[idx])
        prev_end = np.concatenate([[0], me[:-1]])
        prev_end[g_first] = 0
        m = len(idx)
        counts = np.empty(2 * m + len(ids), np.int64)
        pos = 2 * np.arange(m) + group
        counts[pos] = ms - prev_end
        counts[pos + 1] = me - ms
        g_end = np.append(g_first[1:], m)  # one past each id's last merged run
        tail = 2 * g_end + np.arange(len(ids))
        counts[tail] = h * w - me[g_end - 1]
        self._counts = counts
        self._span = np.zeros((n, 2), np.int64)  # id → slice of counts
        self._span[ids, 0] = 2 * g_first + np.arange(len(ids))
        self._span[ids, 1] = tail + (counts[tail] > 0)  # no zero tail, as pycocotools encodes a mask
        self._rles: dict[int, dict] = {}

    def bbox_xywh(self, i: int) -> tuple[int, int, int, int]:
        x0, y0, x1, y1 = self._box[i].tolist()
        return x0, y0, x1 - x0 + 1, y1 - y0 + 1

    def counts(self, i: int) -> np.ndarray:
        """Uncompressed COCO RLE counts of id ``i`` (present in the map)."""
        a, b = self._span[i]
        return self._counts[a:b]

    def encode(self, ids) -> None:
        """Compress the RLE of every id in ``ids`` in one pycocotools call."""
        todo = [int(i) for i in ids if int(i) not in self._rles]
        if not todo:
            return
        h, w = self.shape
        objs = [{"counts": self.counts(i).tolist(), "size": [h, w]} for i in todo]
        for i, rle in zip(todo, mask_utils.frPyObjects(objs, h, w)):
            rle["counts"] = rle["counts"].decode("ascii")
            self._rles[i] = rle

    def rle(self, i: int) -> dict:
        """Compressed COCO RLE of id ``i`` (pycocotools' own string encoding)."""
        self.encode([i])
        return self._rles[int(i)]


@dataclass(frozen=True)
class InstanceAnnotation:
    instance_id: int
    area: int
    bbox_xywh: tuple[int, int, int, int]
    num_pieces: int
    segmentation: object  # COCO RLE dict or list of polygons


def annotate(grid_map: np.ndarray, ids: list[int], width: int, height: int, *, polygons: bool,
             min_area: int, runs: Runs | None = None) -> list[InstanceAnnotation]:
    """COCO annotations for ``ids`` of a (rows, cols) instance grid, in the
    pixels of a ``width × height`` image.

    RLE, area and bbox come from the grid mapped to the image by
    :func:`upsample_nearest` (exact). With ``polygons``, a mask gets polygons
    only where pycocotools decodes them to exactly the RLE's pixels (so area
    and bbox describe the decoded mask too); otherwise it keeps RLE: masks
    with holes (COCO polygons cannot hold them) and any outline that would
    rasterise differently. Outlines are traced on the grid and scaled when the
    image is a whole multiple of the grid (corners stay on pixel corners), and
    on the image-resolution mask otherwise (scaled corners would fall between
    pixel corners).
    min_area : instances with fewer image pixels are left out.
    runs : the image map's :class:`Runs`, if the caller already has them.
    """
    rows, cols = grid_map.shape
    image_map = upsample_nearest(grid_map, width, height)
    runs = Runs(image_map) if runs is None else runs
    keep = [i for i in ids if 0 < i < len(runs.area) and runs.area[i] >= min_area]
    runs.encode(keep)
    whole = width % cols == 0 and height % rows == 0
    grid_slices = ndimage.find_objects(grid_map) if polygons and whole and keep else None
    scale = np.array([width // cols, height // rows], dtype=np.float64)
    out = []
    for i in keep:
        x0, y0, bw, bh = runs.bbox_xywh(i)
        seg: object = runs.rle(i)
        if polygons:
            if whole:
                gs = grid_slices[i - 1]
                lines = trace(grid_map[gs] == i, (gs[1].start, gs[0].start))
                outer = [p * scale for p in lines.outer]
            else:
                lines = trace(image_map[y0 : y0 + bh, x0 : x0 + bw] == i, (x0, y0))
                outer = lines.outer
            if not lines.holes:
                poly = [[round(float(v), 4) for v in p.ravel()] for p in outer]
                if polygons_decode_exactly(poly, seg, height, width):
                    seg = poly
            pieces = len(lines.outer)
        else:
            crop = image_map[y0 : y0 + bh, x0 : x0 + bw]
            cv_ok = crop.dtype in (np.uint8, np.uint16) and i <= np.iinfo(crop.dtype).max
            pieces = count_pieces(cv2.compare(crop, int(i),
                                              cv2.CMP_EQ) if cv_ok else crop == i)  # 0/255 mask in one step
        out.append(InstanceAnnotation(int(i), int(runs.area[i]), (x0, y0, bw, bh), pieces, seg))
    return out


def polygons_decode_exactly(poly: list[list[float]], rle: dict, height: int, width: int) -> bool:
    """Whether pycocotools rasterises ``poly`` to exactly the mask of ``rle``:
    the same calls a COCO loader makes (frPyObjects, merge), and equal
    compressed RLE strings mean equal masks."""
    merged = mask_utils.merge(mask_utils.frPyObjects(poly, height, width))
    counts = merged["counts"]
    return (counts.decode("ascii") if isinstance(counts, bytes) else counts) == rle["counts"]


def panoptic_segments(image_map: np.ndarray, category_of: dict[int, int], min_area: int,
                      runs: Runs | None = None) -> tuple[np.ndarray, list[dict]]:
    """COCO panoptic segments of an image-resolution id map (H, W).

    Segment ids are the scene's instance ids (stuff surfaces included);
    segments under ``min_area`` pixels become void (0). Returns the segment
    map and ``segments_info`` sorted by id.
    """
    runs = Runs(image_map) if runs is None else runs
    present = np.flatnonzero(runs.area)
    small = present[(present > 0) & (runs.area[present] < min_area)]
    seg = image_map
    if len(small) and image_map.dtype == np.uint16 and LUT16:  # one table look-up per pixel
        table = np.arange(1 << 16, dtype=np.uint16)
        table[small] = 0
        seg = cv2.LUT(image_map, table)
    elif len(small):
        seg = np.where(np.isin(image_map, small), 0, image_map).astype(image_map.dtype)
    info = []
    for i in present:
        if i == 0 or runs.area[i] < min_area:
            continue
        info.append({
            "id": int(i),
            "category_id": category_of[int(i)],
            "area": int(runs.area[i]),
            "bbox": list(runs.bbox_xywh(int(i))),
            "iscrowd": 0,
        })
    return seg, info

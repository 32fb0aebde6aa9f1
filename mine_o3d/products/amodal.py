"""Amodal masks and visibility (``outputs.amodal``): every COCO annotation
gains ``amodal_segmentation``, ``amodal_bbox``, ``amodal_area`` and
``visible_fraction``; the instances in view but hidden (too few visible pixels
to be annotated) go to ``hidden_annotations`` of ``instances.json``.

An instance's amodal mask is what it would label with nothing else in the
scene: the frame's own sample rays (every supersample, through the lens where
one is set) cast against the instance alone, one small raycasting scene per
instance, made on its first frame in view and kept for the variation. Only the
rays that can reach it are cast: those whose direction lies inside the
bounds of its convex hull seen from the camera (exact, also for a hull that
reaches behind the camera). A cell is in the mask when the instance is the
majority of its samples there (ties to the miss, as the labels' rule gives),
or when it is the cell's visible label: with supersampling a label can win a
cell with half of its samples or fewer when the others split among several
instances, and the amodal mask always contains the visible one.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .base import Frame, Product
from .coco import runs

MARGIN = 1e-5  # normalised units (≈ 0.01 px at f = 1000): float32 rays against float64 bounds
ONE_RAY = (1, 1, 1.0, 1.0, 0.5, 0.5)  # the per-instance scenes cast given rays only: their own grid is one ray


def hull_of(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(points (k, 3), edges (m, 2)) of a polytope holding ``vertices``: their convex hull, or the bounding box
    where the hull is degenerate (a flat part)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(vertices)
        new = np.full(len(vertices), -1, np.int64)
        new[hull.vertices] = np.arange(len(hull.vertices))
        tri = new[hull.simplices]
        edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
        return vertices[hull.vertices], edges
    except (QhullError, ValueError):
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        corners = np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)])
        edges = np.array([(i, i | 1 << k) for i in range(8) for k in range(3) if not i >> k & 1])
        return corners, edges


def normalised_bounds(q: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) of x/z and y/z over a polytope of camera-frame points ``q`` (k, 3) with ``edges``, for its part
    in front of the camera (None: none is). The image of that part is the convex hull of the front vertices'
    projections plus the cone of the points where edges cross z = 0: a crossing with x ≥ 0 (x ≤ 0) opens the
    bounds to +∞ (−∞)."""
    z = q[:, 2]
    front = z > 0
    if not front.any():
        return None
    xy = q[front, :2] / z[front, None]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    if not front.all():
        a, b = edges[:, 0], edges[:, 1]
        cross = front[a] != front[b]
        qa, qb = q[a[cross]], q[b[cross]]
        s = qa[:, 2] / (qa[:, 2] - qb[:, 2])
        c = qa[:, :2] + s[:, None] * (qb[:, :2] - qa[:, :2])
        hi = np.where((c >= 0).any(axis=0), np.inf, hi)
        lo = np.where((c <= 0).any(axis=0), -np.inf, lo)
    return lo - MARGIN * (1 + np.abs(lo)), hi + MARGIN * (1 + np.abs(hi))


def frame_rays(lab, pose: np.ndarray) -> np.ndarray:
    """(rows, cols, 6) float32: the rays the labels of this pose were cast with (every sample)."""
    bands = [lab.rays(pose, r0, min(lab.band_rows, lab.rows - r0)).numpy() for r0 in range(0, lab.rows, lab.band_rows)]
    return (bands[0] if len(bands) == 1 else np.concatenate(bands)).reshape(lab.rows, lab.cols, 6)


class Amodal(Product):
    name = "amodal"
    key = "outputs.amodal"
    doc = ("`annotations/instances.json`: `amodal_segmentation`, `amodal_bbox`, `amodal_area`, `visible_fraction` "
           "per annotation; `hidden_annotations`: instances in view with too few visible pixels")
    needs = frozenset({"instance"})
    stage = "amodal"
    order = 75  # after coco: it adds to the annotations coco put in the record

    def __init__(self, cfg, info):
        super().__init__(cfg, info)
        self._shapes = None  # instance id → (hull points in the local frame, edges), made on the first frame
        self._scenes = {}  # instance id → a Labeller of that instance alone, made on its first frame in view
        self._dirs = None  # (rows, cols, 2) float32 sample directions, and their per-column / per-row ranges

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.amodal

    def _setup(self, work) -> None:
        from ..sensors.raycast import grid_directions

        lab, things = work.labeller, set(self.info.thing_ids)
        self._shapes = {o.id: hull_of((o.mesh.vertices - lab.origin).astype(np.float32).astype(np.float64))
                        for o in work.scene.objects if o.id in things and len(o.mesh.vertices)}
        d = grid_directions(work.intr, lab.cols, lab.rows, work.lens).astype(np.float32)[..., :2]
        self._dirs = (d, d[..., 0].min(axis=0), d[..., 0].max(axis=0), d[..., 1].min(axis=1), d[..., 1].max(axis=1))

    def _alone(self, work, i: int):
        """A Labeller holding instance ``i`` alone (all its triangles: the view range makes culling moot)."""
        if i not in self._scenes:
            from ..core.types import Intrinsics
            from ..sensors.raycast import Labeller

            obj = next(o for o in work.scene.objects if o.id == i)
            scene = dataclasses.replace(work.scene, objects=(obj,), samples=None)
            self._scenes[i] = Labeller(scene, Intrinsics(*ONE_RAY), (1, 1), threads=work.threads)
        return self._scenes[i]

    def _block(self, lo: np.ndarray, hi: np.ndarray, s: int):
        """(r0, r1, c0, c1) of the samples, whole cells, whose rays may lie inside [lo, hi]; None: none."""
        _, cmin, cmax, rmin, rmax = self._dirs
        cols = np.flatnonzero((cmax >= lo[0]) & (cmin <= hi[0]))
        rows = np.flatnonzero((rmax >= lo[1]) & (rmin <= hi[1]))
        if not len(cols) or not len(rows):
            return None
        return rows[0] // s * s, -(-(rows[-1] + 1) // s) * s, cols[0] // s * s, -(-(cols[-1] + 1) // s) * s

    def capture(self, work, f: int) -> dict:
        if self._shapes is None:
            self._setup(work)
        lab, pose, s = work.labeller, work.traj.world_from_camera[f], work.labeller.supersample
        rot, o32 = pose[:3, :3], (pose[:3, 3] - lab.origin).astype(np.float32).astype(np.float64)
        far = np.inf if lab.max_range is None else lab.max_range
        rays, out = None, {}
        for i, (pts, edges) in self._shapes.items():
            q = (pts - o32) @ rot
            bounds = normalised_bounds(q, edges) if q[:, 2].min() <= far else None
            block = None if bounds is None else self._block(*bounds, s)
            if block is None:
                continue
            rays = frame_rays(lab, pose) if rays is None else rays
            hit = self._cast(work, i, rays, block, bounds, far)
            if hit is None:
                continue
            r0, r1, c0, c1 = block
            count = hit if s == 1 else hit.reshape((r1 - r0) // s, s, (c1 - c0) // s, s).sum(axis=(1, 3))
            out[i] = (r0 // s, c0 // s, 2 * count > s * s)  # the majority of the s² samples; a tie is a miss
        return {"amodal": out}

    def _cast(self, work, i: int, rays: np.ndarray, block, bounds, far: float) -> np.ndarray | None:
        """Which samples of ``block`` hit instance ``i`` alone within the view range (None: no ray can)."""
        import open3d as o3d

        r0, r1, c0, c1 = block
        sub = rays[r0:r1, c0:c1]
        inside = None
        if work.lens is not None:  # distorted directions are not separable: the rays inside the bounds
            (lo, hi), d = bounds, self._dirs[0][r0:r1, c0:c1]
            inside = (d[..., 0] >= lo[0]) & (d[..., 0] <= hi[0]) & (d[..., 1] >= lo[1]) & (d[..., 1] <= hi[1])
            if not inside.any():
                return None
            sub = sub[inside]
        t_hit = self._alone(work, i).cast_raw(o3d.core.Tensor(np.ascontiguousarray(sub).reshape(-1, 6)),
                                              work.threads)["t_hit"].numpy()
        if inside is None:
            return (t_hit <= far).reshape(r1 - r0, c1 - c0)
        hit = np.zeros(inside.shape, bool)
        hit[inside] = t_hit <= far
        return hit

    def write(self, frame: Frame) -> dict[str, str]:
        info, inst = self.info, frame.maps["instance"]
        masks = {}
        for i, (r0, c0, alone) in frame.maps["amodal"].items():
            cells = alone | (inst[r0 : r0 + alone.shape[0], c0 : c0 + alone.shape[1]] == i)
            m = image_mask(cells, r0, c0, inst.shape, info.width, info.height)
            if m is not None:
                masks[i] = m
        rles = encode(masks, info.width, info.height)
        anns = frame.record["annotations"]
        for a in anns:
            i = a["instance_id"]
            _, _, area, box = masks[i]  # an annotated instance is in view: its rays were cast
            a.update(amodal_segmentation=rles[i], amodal_bbox=box, amodal_area=area,
                     visible_fraction=a["area"] / area)
        seen, area_of = {a["instance_id"] for a in anns}, runs(frame).area
        frame.record["hidden_annotations"] = [
            {"category_id": info.category_of[i], "instance_id": i, "iscrowd": 0, "area": vis,
             "amodal_segmentation": rles[i], "amodal_bbox": masks[i][3], "amodal_area": masks[i][2],
             "visible_fraction": vis / masks[i][2]}
            for i in sorted(masks) if i not in seen and masks[i][2] >= self.cfg.outputs.min_area_px
            for vis in [int(area_of[i]) if i < len(area_of) else 0]]
        return {}


def image_mask(cells: np.ndarray, r0: int, c0: int, grid_shape, width: int, height: int):
    """A block of grid cells (at cell ``(r0, c0)``) at image size, as the labels go to the image: pixel (x, y)
    takes the cell holding its centre. Returns (crop, (x0, y0), area, bbox [x, y, w, h]); None when empty."""
    rows, cols = grid_shape
    ci = np.minimum(((np.arange(width) + 0.5) * cols / width).astype(np.int64), cols - 1)
    ri = np.minimum(((np.arange(height) + 0.5) * rows / height).astype(np.int64), rows - 1)
    x0, x1 = np.searchsorted(ci, [c0, c0 + cells.shape[1]])
    y0, y1 = np.searchsorted(ri, [r0, r0 + cells.shape[0]])
    crop = cells[ri[y0:y1, None] - r0, ci[None, x0:x1] - c0]
    ys, xs = np.flatnonzero(crop.any(axis=1)), np.flatnonzero(crop.any(axis=0))
    if not len(ys):
        return None
    box = [int(x0 + xs[0]), int(y0 + ys[0]), int(xs[-1] - xs[0] + 1), int(ys[-1] - ys[0] + 1)]
    return crop, (int(x0), int(y0)), int(crop.sum()), box


def rle_counts(crop: np.ndarray, x0: int, y0: int, width: int, height: int) -> list[int]:
    """Uncompressed COCO RLE counts (column-major, from a run of zeros) of a ``height × width`` mask that is
    ``crop`` at (x0, y0) and zero elsewhere."""
    ch, cw = crop.shape
    cols = np.zeros((cw, height), np.uint8)
    cols[:, y0 : y0 + ch] = crop.T
    flat = cols.ravel()
    edges = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    counts = np.diff(np.concatenate([[0], edges, [flat.size]])).tolist()
    if flat[0]:
        counts.insert(0, 0)
    counts[0] += x0 * height
    tail = (width - x0 - cw) * height
    if tail and len(counts) % 2:  # the last run is zeros: it goes on to the end
        counts[-1] += tail
    elif tail:
        counts.append(tail)
    return counts


def encode(masks: dict, width: int, height: int) -> dict:
    """Compressed COCO RLE (str counts, pycocotools' encoding) of every mask of ``masks``, in one call."""
    from pycocotools import mask as mask_utils

    ids = list(masks)
    objs = [{"counts": rle_counts(masks[i][0], *masks[i][1], width, height), "size": [height, width]} for i in ids]
    out = {}
    for i, rle in zip(ids, mask_utils.frPyObjects(objs, height, width) if objs else []):
        out[i] = {"size": rle["size"], "counts": rle["counts"].decode("ascii")}
    return out


PRODUCT = Amodal

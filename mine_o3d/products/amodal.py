"""Amodal masks and visibility (``outputs.amodal``): every COCO annotation
gains ``amodal_segmentation``, ``amodal_bbox``, ``amodal_area`` and
``visible_fraction``; the instances in view but hidden (too few visible pixels
to be annotated) go to ``hidden_annotations`` of ``instances.json``.

An instance's amodal mask is what it would label with nothing else in the
scene: the frame's own sample rays (every supersample, through the lens where
one is set) asked against the instance alone whether they meet it within the
view range (an any-hit query), one small raycasting scene per instance, made on
its first frame in view and kept for the variation. Only the rays that can
reach it are asked: those whose direction lies inside the bounds seen from the
camera of one of its pieces' convex hulls (slabs of PIECE_M along its longest
axis; exact, also for a hull reaching behind the camera), bounds found for
every piece of every instance in one pass, the rays of all made together (the
labels' ray bits) in chunks of at most MAX_RAYS_PER_CAST, as the labels' bands.
A cell is in the mask when the instance is the majority of its samples there
(ties to the miss, as the labels' rule gives), or when it is the cell's
visible label: with supersampling a label can win a cell with half of its
samples or fewer when the others split among several instances, and the
amodal mask always contains the visible one.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from .base import Frame, Product
from .coco import runs

PIECE_M = 2.0  # an object's pieces along its longest axis, metres: the rays cast are those the pieces may reach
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


def pieces_of(vertices: np.ndarray, triangles: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The polytopes (:func:`hull_of`) of an object cut into slabs of PIECE_M along its longest axis, each
    holding the triangles whose centroid lies in it (so their union holds every triangle): a long pipe's pieces
    cover a band of the image where its one hull would cover a rectangle."""
    centre = vertices.mean(axis=0)
    axis = np.linalg.eigh(np.cov((vertices - centre).T))[1][:, -1]
    along = (vertices[triangles].mean(axis=1) - centre) @ axis
    slab = ((along - along.min()) // PIECE_M).astype(np.int64)
    return [hull_of(vertices[np.unique(triangles[slab == k])]) for k in np.unique(slab)]


def normalised_bounds(q: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) of x/z and y/z over a polytope of camera-frame points ``q`` (k, 3) with ``edges``, for its part
    in front of the camera (None: none is): :func:`bounds_of` for one polytope."""
    lo, hi, ok = bounds_of(q, np.array([0]), np.asarray(edges).reshape(-1, 2), np.zeros(len(edges), np.int64))
    return (lo[0], hi[0]) if ok[0] else None


def bounds_of(q: np.ndarray, starts: np.ndarray, edges: np.ndarray, edge_piece: np.ndarray):
    """(lo (p, 2), hi (p, 2), ok (p,)): the bounds of x/z and y/z over the part in front of the camera of each
    of p polytopes, whose camera-frame points are the runs of ``q`` (k, 3) from ``starts`` and whose ``edges``
    (indices into ``q``) belong to ``edge_piece``; ok is False for a polytope with no point in front. The image
    of that part is the convex hull of the front vertices' projections plus the cone of the points where edges
    cross z = 0: a crossing with x ≥ 0 (x ≤ 0) opens the bounds to +∞ (−∞)."""
    z = q[:, 2]
    front = z > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = q[:, :2] / z[:, None]
    lo = np.minimum.reduceat(np.where(front[:, None], xy, np.inf), starts)
    hi = np.maximum.reduceat(np.where(front[:, None], xy, -np.inf), starts)
    ok = np.maximum.reduceat(front, starts)
    a, b = edges[:, 0], edges[:, 1]
    cross = front[a] != front[b]
    if cross.any():
        qa, qb, piece = q[a[cross]], q[b[cross]], edge_piece[cross]
        s = qa[:, 2] / (qa[:, 2] - qb[:, 2])
        c = qa[:, :2] + s[:, None] * (qb[:, :2] - qa[:, :2])
        up, down = np.zeros((len(starts), 2), bool), np.zeros((len(starts), 2), bool)
        np.logical_or.at(up, piece, c >= 0)
        np.logical_or.at(down, piece, c <= 0)
        hi, lo = np.where(up, np.inf, hi), np.where(down, -np.inf, lo)
    with np.errstate(invalid="ignore"):  # ±∞ stays ±∞; a polytope with no front point is not ok
        return lo - MARGIN * (1 + np.abs(lo)), hi + MARGIN * (1 + np.abs(hi)), ok


class Pieces(NamedTuple):
    """Every piece (:func:`pieces_of`) of every instance as flat arrays: the hulls' points (k, 3) in the local
    frame, the start of each piece's run of them (p,), their edges (e, 2) as indices into the points and the
    piece of each edge (e,), and (instance id, first piece, end piece) per instance."""

    points: np.ndarray
    starts: np.ndarray
    edges: np.ndarray
    edge_piece: np.ndarray
    instances: list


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
        self._shapes: Pieces | None = None  # made on the first frame
        self._scenes = {}  # instance id → a Labeller of that instance alone, made on its first frame in view
        self._dirs = None  # (rows, cols, 2) float32 sample directions, and their per-column / per-row ranges

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.amodal

    def _setup(self, work) -> None:
        from ..sensors.raycast import grid_directions

        lab, things = work.labeller, set(self.info.thing_ids)
        shapes = [(o.id, pieces_of((o.mesh.vertices - lab.origin).astype(np.float32).astype(np.float64),
                                   o.mesh.triangles))
                  for o in work.scene.objects if o.id in things and len(o.mesh.triangles)]
        if not shapes:
            self._shapes = Pieces(np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros((0, 2), np.int64),
                                  np.zeros(0, np.int64), [])
            return
        pts, edges, edge_piece, starts, first = [], [], [], [], [0]
        for _, pieces in shapes:
            for hull, e in pieces:
                starts.append(sum(map(len, pts)))
                edges.append(e + starts[-1])
                edge_piece.append(np.full(len(e), len(starts) - 1))
                pts.append(hull)
            first.append(len(starts))
        spans = [(i, first[k], first[k + 1]) for k, (i, _) in enumerate(shapes)]
        self._shapes = Pieces(np.concatenate(pts), np.array(starts), np.concatenate(edges), np.concatenate(edge_piece),
                              spans)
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

    def capture(self, work, f: int) -> dict:
        from ..sensors.raycast import MAX_RAYS_PER_CAST
        from ..sensors.rays import pose_rays

        if self._shapes is None:
            self._setup(work)
        lab, pose, s = work.labeller, work.traj.world_from_camera[f], work.labeller.supersample
        rot, o32 = pose[:3, :3], (pose[:3, 3] - lab.origin).astype(np.float32).astype(np.float64)
        far = np.inf if lab.max_range is None else lab.max_range
        out = {}
        if not self._shapes.instances:
            return {"amodal": out}
        blocks, bounds = self._blocks(rot, o32, far, s)
        wanted = []
        for i, p0, p1 in self._shapes.instances:
            w = self._wanted(blocks[p0:p1], bounds[0][p0:p1], bounds[1][p0:p1], work.lens is not None)
            if w is not None:
                (r0, r1, c0, c1), mask = w
                dirs = self._dirs[0][r0:r1, c0:c1]
                wanted.append((i, w, (dirs if mask.all() else dirs[mask]).reshape(-1, 2)))
        if not wanted:
            return {"amodal": out}
        ends = np.cumsum([len(xy) for *_, xy in wanted])
        every, hits = np.concatenate([xy for *_, xy in wanted]), np.empty(int(ends[-1]), bool)
        for a in range(0, len(every), MAX_RAYS_PER_CAST):  # rays (the labels' ray bits) in bounded chunks
            b = min(a + MAX_RAYS_PER_CAST, len(every))
            rays = pose_rays(every[a:b], pose, lab.origin)
            for k in range(int(np.searchsorted(ends, a, side="right")), len(wanted)):
                lo, hi = max(a, int(ends[k]) - len(wanted[k][2])), min(b, int(ends[k]))
                if lo >= hi:
                    break
                # each instance's rays against the instance alone
                hits[lo:hi] = self._alone(work, wanted[k][0]).occluded(rays[lo - a : hi - a], work.threads, tfar=far)
        for (i, ((r0, r1, c0, c1), mask), xy), end in zip(wanted, ends):
            hit = hits[end - len(xy) : end]
            if len(xy) != mask.size:
                hit, sparse = np.zeros(mask.shape, bool), hit
                hit[mask] = sparse
            hit = hit.reshape(mask.shape)
            count = hit if s == 1 else hit.reshape((r1 - r0) // s, s, (c1 - c0) // s, s).sum(axis=(1, 3))
            out[i] = (r0 // s, c0 // s, 2 * count > s * s)  # the majority of the s² samples; a tie is a miss
        return {"amodal": out}

    def _blocks(self, rot, o32, far: float, s: int):
        """Of every piece of every instance, seen from the camera at ``o32`` turned by ``rot``: (blocks (p, 4)
        int: r0, r1, c0, c1 of the samples, whole cells, whose rays may reach it, r0 = −1 where none may;
        (lo, hi) its bounds, :func:`bounds_of`), in one pass over all pieces."""
        pts, starts, edges, edge_piece, _ = self._shapes
        _, cmin, cmax, rmin, rmax = self._dirs
        q = (pts - o32) @ rot
        lo, hi, ok = bounds_of(q, starts, edges, edge_piece)
        ok &= np.minimum.reduceat(q[:, 2], starts) <= far
        with np.errstate(invalid="ignore"):  # the bounds of a piece that is not ok may be NaN: its rows are dropped
            cols = (cmax >= lo[:, :1]) & (cmin <= hi[:, :1])
            rows = (rmax >= lo[:, 1:]) & (rmin <= hi[:, 1:])
        ok &= cols.any(axis=1) & rows.any(axis=1)
        c0, c1 = cols.argmax(axis=1), cols.shape[1] - cols[:, ::-1].argmax(axis=1)
        r0, r1 = rows.argmax(axis=1), rows.shape[1] - rows[:, ::-1].argmax(axis=1)
        blocks = np.stack([r0 // s * s, -(-r1 // s) * s, c0 // s * s, -(-c1 // s) * s], axis=1)
        blocks[~ok, 0] = -1
        return blocks, (lo, hi)

    def _wanted(self, blocks: np.ndarray, lo: np.ndarray, hi: np.ndarray, lens: bool):
        """((r0, r1, c0, c1), mask): the samples (whole cells) whose rays may reach one of an instance's pieces
        (their ``blocks`` and bounds from :meth:`_blocks`), and which of them to cast (None: none may)."""
        keep = blocks[:, 0] >= 0
        if not keep.any():
            return None
        blocks, lo, hi = blocks[keep], lo[keep], hi[keep]
        r0, r1 = int(blocks[:, 0].min()), int(blocks[:, 1].max())
        c0, c1 = int(blocks[:, 2].min()), int(blocks[:, 3].max())
        mask = np.zeros((r1 - r0, c1 - c0), bool)
        for (a0, a1, b0, b1), low, high in zip(blocks.tolist(), lo, hi):
            if lens:  # distorted directions are not separable: the rays inside the bounds
                d = self._dirs[0][a0:a1, b0:b1]
                mask[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0] |= ((d[..., 0] >= low[0]) & (d[..., 0] <= high[0])
                                                               & (d[..., 1] >= low[1]) & (d[..., 1] <= high[1]))
            else:
                mask[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0] = True
        return ((r0, r1, c0, c1), mask) if mask.any() else None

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

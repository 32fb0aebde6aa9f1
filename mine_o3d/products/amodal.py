"""Amodal masks and visibility (``outputs.amodal``): every COCO annotation
gains ``amodal_segmentation``, ``amodal_bbox``, ``amodal_area`` and
``visible_fraction``; the instances in view but hidden (too few visible pixels
to be annotated) go to ``hidden_annotations`` of ``instances.json``.

An instance's amodal mask is what it would label with nothing else in the
scene: the frame's own sample rays (every supersample, through the lens where
one is set) cast against the instance alone, one small raycasting scene per
instance, made on its first frame in view and kept for the variation. Only the
rays that can reach it are cast: those whose direction lies inside the bounds
seen from the camera of one of its pieces' convex hulls (slabs of PIECE_M
along its longest axis; exact, also for a hull reaching behind the camera).
A cell is in the mask when the instance is the majority of its samples there
(ties to the miss, as the labels' rule gives), or when it is the cell's
visible label: with supersampling a label can win a cell with half of its
samples or fewer when the others split among several instances, and the
amodal mask always contains the visible one.
"""

from __future__ import annotations

import dataclasses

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


def pose_matrix(pose: np.ndarray, origin: np.ndarray):
    """M = [[0, Rᵀ], [o, 0]] (4, 6) float32 as an Open3D tensor: [x, y, 1, 1] · M is the ray (origin o, relative
    to ``origin``, and direction R·(x, y, 1)), as the labels' rays are made (mine_o3d/sensors/raycast.py)."""
    import open3d as o3d

    m = np.zeros((4, 6), np.float32)
    m[3, :3] = pose[:3, 3] - origin  # float64 difference, then float32
    m[:3, 3:] = pose[:3, :3].T
    return o3d.core.Tensor(m)


def rays_of(xy: np.ndarray, m):
    """(n, 6) rays of float32 directions ``xy`` (n, 2) (z = 1) for the pose matrix ``m`` (:func:`pose_matrix`):
    one Open3D matmul, whose every row is the labels' ray for the same direction bit for bit, whatever rows
    are cast together (tests/test_amodal.py checks it)."""
    import open3d as o3d

    h = np.ones((len(xy), 4), np.float32)
    h[:, :2] = xy
    return o3d.core.Tensor(h).matmul(m)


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
        self._shapes = {o.id: pieces_of((o.mesh.vertices - lab.origin).astype(np.float32).astype(np.float64),
                                        o.mesh.triangles)
                        for o in work.scene.objects if o.id in things and len(o.mesh.triangles)}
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
        m, out = pose_matrix(pose, lab.origin), {}
        for i, pieces in self._shapes.items():
            wanted = self._wanted(pieces, rot, o32, far, s, work.lens is not None)
            if wanted is None:
                continue
            (r0, r1, c0, c1), mask = wanted
            hit = self._cast(work, i, self._dirs[0][r0:r1, c0:c1], mask, m, far)
            count = hit if s == 1 else hit.reshape((r1 - r0) // s, s, (c1 - c0) // s, s).sum(axis=(1, 3))
            out[i] = (r0 // s, c0 // s, 2 * count > s * s)  # the majority of the s² samples; a tie is a miss
        return {"amodal": out}

    def _wanted(self, pieces, rot, o32, far: float, s: int, lens: bool):
        """((r0, r1, c0, c1), mask): the samples (whole cells) whose rays may reach one of ``pieces`` seen from
        the camera at ``o32`` turned by ``rot``, and which of them to cast (None: none may)."""
        found = []
        for pts, edges in pieces:
            q = (pts - o32) @ rot
            bounds = normalised_bounds(q, edges) if q[:, 2].min() <= far else None
            block = None if bounds is None else self._block(*bounds, s)
            if block is not None:
                found.append((bounds, block))
        if not found:
            return None
        r0, c0 = min(b[0] for _, b in found), min(b[2] for _, b in found)
        r1, c1 = max(b[1] for _, b in found), max(b[3] for _, b in found)
        mask = np.zeros((r1 - r0, c1 - c0), bool)
        for (lo, hi), (a0, a1, b0, b1) in found:
            if lens:  # distorted directions are not separable: the rays inside the bounds
                d = self._dirs[0][a0:a1, b0:b1]
                mask[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0] |= ((d[..., 0] >= lo[0]) & (d[..., 0] <= hi[0])
                                                               & (d[..., 1] >= lo[1]) & (d[..., 1] <= hi[1]))
            else:
                mask[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0] = True
        return ((r0, r1, c0, c1), mask) if mask.any() else None

    def _cast(self, work, i: int, dirs: np.ndarray, mask: np.ndarray, m, far: float) -> np.ndarray:
        """Which samples of a block (their directions ``dirs``) hit instance ``i`` alone within the view range;
        only those of ``mask`` are cast, with the labels' rays (pose matrix ``m``)."""
        whole = bool(mask.all())
        xy = (dirs if whole else dirs[mask]).reshape(-1, 2)
        t_hit = self._alone(work, i).cast_raw(rays_of(xy, m), work.threads)["t_hit"].numpy()
        if whole:
            return (t_hit <= far).reshape(mask.shape)
        hit = np.zeros(mask.shape, bool)
        hit[mask] = t_hit <= far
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

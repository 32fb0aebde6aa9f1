"""Scores of a fused map against the exported ground-truth meshes, in the
manner of Tanks and Temples (Knapitsch et al. 2017):

- accuracy: distance from each fused surface point to the nearest GT surface;
- completeness: distance from each point of the *observed* GT surface (the
  ideal depth back-projected with GT poses, thinned to one point per half
  voxel) to the fused surface;
- precision / recall: the shares of each within ``tau``; F-score their
  harmonic mean;
- per-instance coverage: the share of an instance's whole surface (area-
  weighted samples, seeded) within ``tau`` of the fused surface;
- semantic accuracy: the share of fused points whose voted class is the class
  of the GT surface nearest to them (of the points that got a vote), overall
  and per class (of the points nearest to that class's surfaces).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import open3d as o3d

from ..core.seeds import STREAM_MAP_SAMPLES, run_rng
from .dataset import SceneData
from .fusion import to_world, voxel_key

o3c = o3d.core
SAMPLES_PER_M2 = 400  # coverage samples per square metre of GT surface (one per 5 cm × 5 cm)


def gt_scene(meshes) -> tuple[o3d.t.geometry.RaycastingScene, np.ndarray]:
    """A RaycastingScene of the GT meshes and the category id of each geometry id."""
    scene = o3d.t.geometry.RaycastingScene()
    cats = []
    for rec, mesh in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        cats.append(int(rec["category_id"]))  # the dataset's own ids: classes added in a YAML and clutter too
    return scene, np.array(cats, np.int64)


def observed_points(data: SceneData, frames, max_range: float, voxel: float) -> np.ndarray:
    """(n, 3) local-frame points of the GT surface seen by the ideal depth with GT poses, one per half voxel."""
    k, chunks = data.K, []
    for f in frames:
        d = data.depth(f, ideal=True)
        rows, cols = np.nonzero((d > 0) & (d <= max_range))
        z = d[rows, cols].astype(np.float64)
        pts = to_world(data.poses[f], ((cols + 0.5) - k[0, 2]) / k[0, 0] * z, ((rows + 0.5) - k[1, 2]) / k[1, 1] * z,
                       z)
        chunks.append(_thin(pts, voxel / 2))
        if len(chunks) > 32:  # keep memory flat on long walks
            chunks = [_thin(np.concatenate(chunks), voxel / 2)]
    return _thin(np.concatenate(chunks), voxel / 2) if chunks else np.zeros((0, 3))


def _thin(points: np.ndarray, cell: float) -> np.ndarray:
    """The first point of each ``cell``-sized cube, in a deterministic order."""
    if len(points) == 0:
        return points
    _, first = np.unique(voxel_key(points, cell), return_index=True)
    return points[np.sort(first)]


def surface_samples(mesh: o3d.geometry.TriangleMesh, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) points uniform over the mesh's area, SAMPLES_PER_M2 per m² (at least 50)."""
    v, t = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    tri = v[t]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    n = max(50, int(round(area.sum() * SAMPLES_PER_M2)))
    pick = rng.choice(len(t), size=n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n))[:, None], rng.random(n)[:, None]
    a, b, c = tri[pick, 0], tri[pick, 1], tri[pick, 2]
    return (1 - r1) * a + r1 * (1 - r2) * b + r1 * r2 * c


def _stats(d: np.ndarray) -> dict:
    return {"mean": float(np.mean(d)), "median": float(np.median(d))}


def score(fused: o3d.geometry.TriangleMesh, meshes, observed: np.ndarray, tau: float, seed: int = 0,
          fused_classes: np.ndarray | None = None) -> dict:
    """The metrics of :mod:`mine_o3d.mapping.metrics` (distances in metres),
    and under ``_accuracy`` each fused vertex's distance to GT (n,).
    ``fused`` must hold triangles; ``observed`` at least one point."""
    fused_scene = o3d.t.geometry.RaycastingScene()
    fused_scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(fused))

    def to_fused(q: np.ndarray) -> np.ndarray:
        return fused_scene.compute_distance(o3c.Tensor(q.astype(np.float32))).numpy()

    return score_points(np.asarray(fused.vertices), to_fused, meshes, observed, tau, seed, fused_classes)


def score_points(points: np.ndarray, to_fused, meshes, observed: np.ndarray, tau: float, seed: int = 0,
                 fused_classes: np.ndarray | None = None) -> dict:
    """:func:`score` of any fused map: ``points`` (n, 3) its surface points (a mesh's vertices, a point
    cloud's points), ``to_fused(q)`` the distance (m,) of query points (m, 3) to the map's surface."""
    gt, cats = gt_scene(meshes)
    pts = np.asarray(points, dtype=np.float32)
    ans = gt.compute_closest_points(o3c.Tensor(pts))
    acc = np.linalg.norm(ans["points"].numpy() - pts, axis=1)
    comp = to_fused(observed)
    precision, recall = float(np.mean(acc < tau)), float(np.mean(comp < tau))
    f = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    out = {"tau_m": tau, "accuracy_m": _stats(acc), "completeness_m": _stats(comp), "precision": precision,
           "recall": recall, "fscore": f, "fused_points": int(len(pts)), "observed_points": int(len(observed)),
           "_accuracy": acc}
    out["instances"], out["coverage_per_class"] = _coverage(to_fused, meshes, tau, seed)
    if fused_classes is not None:
        voted = fused_classes > 0
        truth = cats[ans["geometry_ids"].numpy().astype(np.int64)]
        out["semantic_accuracy"] = float(np.mean(fused_classes[voted] == truth[voted])) if voted.any() else 0.0
        out["semantic_voted_share"] = float(np.mean(voted))
        names = {int(rec["category_id"]): rec["class"] for rec, _ in meshes}
        out["semantic_accuracy_per_class"] = _semantic_per_class(fused_classes[voted], truth[voted], names)
    return out


def _semantic_per_class(voted: np.ndarray, truth: np.ndarray, names: dict) -> dict:
    """Per GT class (by name, ``names``: category id → class): the share of the voted points nearest to
    it whose vote is that class."""
    out = {}
    for c in np.unique(truth):
        near = truth == c
        out[names[int(c)]] = {"accuracy": float(np.mean(voted[near] == c)), "vertices": int(near.sum())}
    return dict(sorted(out.items()))


def _coverage(to_fused, meshes, tau: float, seed: int) -> tuple[list, dict]:
    """Per instance: the share of its surface within ``tau`` of the fused map; per class: area-weighted."""
    rng = run_rng(seed, STREAM_MAP_SAMPLES)
    rows, per_class = [], defaultdict(lambda: [0, 0])
    for rec, mesh in meshes:
        s = surface_samples(mesh, rng)
        hit = int(np.sum(to_fused(s) < tau))
        rows.append({"id": rec["id"], "class": rec["class"], "name": rec["name"], "coverage": hit / len(s),
                     "area_m2": len(s) / SAMPLES_PER_M2})
        per_class[rec["class"]][0] += hit
        per_class[rec["class"]][1] += len(s)
    return rows, {k: v[0] / v[1] for k, v in sorted(per_class.items())}

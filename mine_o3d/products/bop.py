"""BOP (``outputs.bop``): each scene variation as a dataset in the format of the BOP benchmark for 6D object
pose estimation, ``bop/<scene>/``, with every labelled equipment instance's 6D pose and 3D box.

- ``models/obj_NNNNNN.ply`` (millimetres, with vertex normals) and ``models/models_info.json``
  (``diameter``, ``min_x`` … ``size_z``, millimetres): every labelled equipment instance is its own model
  (``obj_id`` = its instance id): a parametric shape is drawn with sizes of its own, and a model per
  instance keeps every pose exact. A model's frame is its instance's principal axes (longest first, a
  right-handed frame) through the centre of its box in those axes, so a model's ``min``/``size`` are its
  oriented 3D box.
- ``train/000000/``: ``scene_camera.json`` (``cam_K`` with OpenCV's integer pixel centres, ``depth_scale``,
  ``cam_R_w2c``, ``cam_t_w2c``), ``scene_gt.json`` (``obj_id``, ``cam_R_m2c``, ``cam_t_m2c``: millimetres),
  ``scene_gt_info.json`` (``bbox_obj``, ``bbox_visib``, ``px_count_all``, ``px_count_valid``,
  ``px_count_visib``, ``visib_fract``), ``rgb/`` (with outputs.rgb), ``depth/`` (the exact z-depth,
  millimetres × depth_scale), ``mask/`` (amodal) and ``mask_visib/`` (visible) PNGs named
  ``<im_id>_<gt_id>.png``, ``im_id`` the frame index and ``gt_id`` the instance's place in the frame's
  ``scene_gt`` list (the frame's COCO annotations, in order); and beside BOP's files ``scene_gt_boxes.json``:
  each instance's oriented 3D box in the camera frame and its 8 corners as COCO keypoints with visibility
  flags from the raycast depth.

The world frame of ``cam_R_w2c`` is the scene's (metres × 1000). The per-frame entries go into the frame's
record and the three scene files are written at the end of the run (:func:`write_scene_files`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.geometry import readonly
from ..dataset.writers.files import write_json
from ..dataset.writers.png import write_bytes
from .base import Frame, Product

SPLIT = "train/000000"


def model_frame(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), c (3,)): world_from_model of an instance: its principal axes (columns, longest first,
    each pointing where most of its extent lies, det +1) through the centre of its box in those axes."""
    v = np.asarray(vertices, np.float64)
    mean = v.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov((v - mean).T) + 1e-12 * np.eye(3))
    r = vecs[:, ::-1].copy()
    for k in range(2):  # a deterministic sign: the far side of the box along the axis is the positive one
        q = (v - mean) @ r[:, k]
        if q.max() < -q.min():
            r[:, k] = -r[:, k]
    r[:, 2] = np.cross(r[:, 0], r[:, 1])
    local = (v - mean) @ r
    return r, mean + r @ ((local.min(axis=0) + local.max(axis=0)) / 2)


def with_box(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R, c, half sizes): :func:`model_frame` and the half sizes of the box it centres (metres)."""
    r, c = model_frame(vertices)
    return r, c, np.abs((np.asarray(vertices, np.float64) - c) @ r).max(axis=0)


def model_ply(vertices_mm: np.ndarray, triangles: np.ndarray) -> bytes:
    """Binary PLY (float x y z nx ny nz, uchar/int faces) of a model: vertices in millimetres, area-weighted
    vertex normals."""
    from ..core.geometry import vertex_normals

    n = vertex_normals(vertices_mm, triangles)
    verts = np.concatenate([vertices_mm.astype("<f4"), n.astype("<f4")], axis=1)
    faces = np.empty(len(triangles), np.dtype([("n", "u1"), ("i", "<i4", (3,))]))
    faces["n"], faces["i"] = 3, triangles
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {len(verts)}\nproperty float x\nproperty float y\nproperty float z\n"
              "property float nx\nproperty float ny\nproperty float nz\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    return header.encode("ascii") + np.ascontiguousarray(verts).tobytes() + faces.tobytes()


def model_info(vertices_mm: np.ndarray) -> dict:
    """models_info.json's entry: the diameter (largest distance of two vertices) and the box, millimetres."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        pts = vertices_mm[ConvexHull(vertices_mm).vertices]
    except (QhullError, ValueError):
        pts = vertices_mm
    diameter = max(float(np.linalg.norm(pts[i] - pts[i:], axis=1).max()) for i in range(len(pts)))
    lo, hi = vertices_mm.min(axis=0), vertices_mm.max(axis=0)
    return {"diameter": diameter, "min_x": float(lo[0]), "min_y": float(lo[1]), "min_z": float(lo[2]),
            "size_x": float(hi[0] - lo[0]), "size_y": float(hi[1] - lo[1]), "size_z": float(hi[2] - lo[2])}


def _decode(seg: dict | list, height: int, width: int) -> np.ndarray:
    from pycocotools import mask as mask_utils

    if isinstance(seg, list):  # polygons (outputs.polygons)
        seg = mask_utils.merge(mask_utils.frPyObjects(seg, height, width))
    return mask_utils.decode(seg).astype(bool)


class Bop(Product):
    name = "bop"
    key = "outputs.bop"
    doc = ("`bop/<s>/`: the scene in BOP's format (models in mm, `train/000000/` with scene_camera, scene_gt, "
           "scene_gt_info, rgb, depth, mask, mask_visib)")
    needs = frozenset({"instance", "depth"})
    stage = "bop"
    order = 80  # after coco and amodal: it reads the frame's annotations and their amodal masks

    def __init__(self, cfg, info):
        from ..scene.variation import intrinsics_of

        super().__init__(cfg, info)
        self._models: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # instance id → (R, c) world_from_model
        self._k = intrinsics_of(cfg).opencv_matrix  # integer pixel centres, as BOP's toolkit projects

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.outputs.bop

    def root(self) -> str:
        return f"bop/{self.info.scene}"

    def folders(self) -> tuple[str, ...]:
        base = f"{self.root()}/{SPLIT}"
        return (f"{self.root()}/models", f"{base}/depth", f"{base}/mask", f"{base}/mask_visib",
                *((f"{base}/rgb",) if self.cfg.outputs.rgb else ()))

    def _meshes(self, scene) -> dict:
        labelled = set(self.info.thing_ids)
        return {o.id: (o.mesh.vertices, o.mesh.triangles) for o in scene.objects
                if o.id in labelled and len(o.mesh.triangles)}

    def scene_files(self, tmp: Path, variation) -> list[str]:
        self._models, files = write_models(Path(tmp) / self.root() / "models", self._meshes(variation.scene))
        return [p.relative_to(tmp).as_posix() for p in files]

    def capture(self, work, f: int) -> dict:
        if not self._models:  # a helper process: the models' frames, as scene_files made them
            self._models = {i: with_box(v) for i, (v, _) in self._meshes(work.scene).items()}
        return {"bop_pose": work.traj.world_from_camera[f]}

    def write(self, frame: Frame) -> dict[str, str]:
        from ..dataset.annotate import upsample_nearest
        from ..dataset.writers.images import write_jpeg
        from .depth import encode_depth
        from .rgb import rgb_suffix

        info, o, cam = self.info, self.cfg.outputs, self.cfg.camera
        base, stem, level = f"{self.root()}/{SPLIT}", frame.stem, o.png_compression
        depth = upsample_nearest(frame.maps["depth"], info.width, info.height)
        out = frame.png(f"{base}/depth/{stem}.png", encode_depth(depth, cam.depth_scale, cam.max_depth_m), level)
        if o.rgb:
            rel = f"{base}/rgb/{stem}{rgb_suffix(o.jpeg_quality)}"
            rgb = frame.maps["rgb"]
            out |= ({rel: write_jpeg(info.tmp / rel, rgb, o.jpeg_quality)} if o.jpeg_quality
                    else frame.png(rel, rgb, level))
        w2c = np.linalg.inv(frame.maps["bop_pose"])
        gts, gt_info, boxes, masks = frame_entries(frame.record.get("annotations", []), w2c, self._models, depth,
                                                   info.height, info.width, self._k)
        for k, (full, seen) in enumerate(masks):
            for folder, m in (("mask", full), ("mask_visib", seen)):
                out |= frame.png(f"{base}/{folder}/{stem}_{k:06d}.png", m.astype(np.uint8) * 255, level)
        frame.record["bop"] = {"camera": camera_entry(self._k, cam.depth_scale, w2c), "gt": gts, "gt_info": gt_info,
                               "boxes": boxes}
        return out


def camera_entry(k: np.ndarray, depth_scale: float, w2c: np.ndarray) -> dict:
    """scene_camera.json's entry of a frame: K (OpenCV's centres), the depth PNG's millimetres per unit (the
    dataset's ``depth_scale`` units per metre) and the world-to-camera transform (millimetres)."""
    return {"cam_K": np.asarray(k, np.float64).reshape(-1).tolist(), "depth_scale": 1000.0 / depth_scale,
            "cam_R_w2c": w2c[:3, :3].reshape(-1).tolist(), "cam_t_w2c": (1000.0 * w2c[:3, 3]).tolist()}


# a box's corners in the model frame, as signs of its half sizes: the face z < 0 anticlockwise seen from +z,
# then the face z > 0 (the order of the keypoints in scene_gt_boxes.json)
CORNERS = readonly([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]])


def box_entry(r_m2c: np.ndarray, t_m2c: np.ndarray, half: np.ndarray, k: np.ndarray, depth: np.ndarray) -> dict:
    """scene_gt_boxes.json's entry of an instance: its oriented 3D box in the camera frame (metres) and its 8
    corners projected as COCO keypoints [u, v, visibility]·8 (OpenCV's pixel centres): 2 where the raycast
    depth there is no nearer than the corner (nothing hides it), 1 hidden, 0 outside the image or behind the
    camera (u = v = 0)."""
    corners = (CORNERS * half) @ r_m2c.T + t_m2c
    h, w = depth.shape
    keypoints = []
    for x, y, z in corners:
        u, v = (k[0, 0] * x / z + k[0, 2], k[1, 1] * y / z + k[1, 2]) if z > 0 else (-1.0, -1.0)
        col, row = int(np.rint(u)), int(np.rint(v))
        if z <= 0 or not (0 <= col < w and 0 <= row < h):
            keypoints += [0.0, 0.0, 0]
            continue
        seen = depth[row, col] >= z - (0.01 * z + 0.02)
        keypoints += [float(u), float(v), 2 if seen else 1]
    return {"centre": t_m2c.tolist(), "half_size": half.tolist(), "R": r_m2c.reshape(-1).tolist(),
            "corners": corners.tolist(), "keypoints": keypoints,
            "num_keypoints": sum(1 for v in keypoints[2::3] if v)}  # COCO: the keypoints labelled (v > 0)


def frame_entries(anns: list[dict], w2c: np.ndarray, models: dict, depth: np.ndarray, height: int, width: int,
                  k: np.ndarray) -> tuple[list[dict], list[dict], list[dict], list[tuple[np.ndarray, np.ndarray]]]:
    """(scene_gt, scene_gt_info and scene_gt_boxes entries, (amodal, visible) masks) of a frame's COCO
    annotations (with their amodal masks), its world-to-camera ``w2c``, z-depth (metres at image size,
    inf = none) and K (OpenCV's centres); ``models``: instance id → (R, c, half sizes) of the model's frame."""
    gts, gt_info, boxes, masks = [], [], [], []
    for a in anns:
        r, c, half = models[a["instance_id"]]
        boxes.append(box_entry(w2c[:3, :3] @ r, w2c[:3, :3] @ c + w2c[:3, 3], half, k, depth))
        gts.append({"obj_id": int(a["instance_id"]), "cam_R_m2c": (w2c[:3, :3] @ r).reshape(-1).tolist(),
                    "cam_t_m2c": (1000.0 * (w2c[:3, :3] @ c + w2c[:3, 3])).tolist()})
        full, seen = _decode(a["amodal_segmentation"], height, width), _decode(a["segmentation"], height, width)
        masks.append((full, seen))
        gt_info.append({"bbox_obj": [int(round(v)) for v in a["amodal_bbox"]],
                        "bbox_visib": [int(round(v)) for v in a["bbox"]], "px_count_all": int(full.sum()),
                        "px_count_valid": int((full & np.isfinite(depth)).sum()), "px_count_visib": int(seen.sum()),
                        "visib_fract": float(seen.sum() / max(full.sum(), 1))})
    return gts, gt_info, boxes, masks


def write_models(folder: Path, meshes: dict) -> tuple[dict, list[Path]]:
    """``obj_<id>.ply`` and ``models_info.json`` into ``folder`` for ``meshes`` (instance id → (vertices,
    triangles) in the world frame); returns (instance id → (R, c) world_from_model, the files written)."""
    models, info, written = {}, {}, []
    for i, (vertices, triangles) in sorted(meshes.items()):
        models[i] = with_box(vertices)
        r, c, _ = models[i]
        mm = 1000.0 * (vertices - c) @ r
        write_bytes(folder / f"obj_{i:06d}.ply", model_ply(mm, triangles))
        info[str(i)] = model_info(mm)
        written.append(folder / f"obj_{i:06d}.ply")
    write_json(folder / "models_info.json", info, indent=2)
    return models, [folder / "models_info.json", *written]


def write_scene_files(tmp: Path, scene: str, entries: list[dict]) -> list[str]:
    """``bop/<scene>/train/000000/scene_{camera,gt,gt_info,gt_boxes}.json`` from the frames' ``bop`` record
    entries, in frame order."""
    base = f"bop/{scene}/{SPLIT}"
    out = []
    for name, key in (("scene_camera", "camera"), ("scene_gt", "gt"), ("scene_gt_info", "gt_info"),
                      ("scene_gt_boxes", "boxes")):
        rel = f"{base}/{name}.json"
        write_json(Path(tmp) / rel, {str(f): e[key] for f, e in enumerate(entries)}, indent=2)
        out.append(rel)
    return out


PRODUCT = Bop

"""``python -m mine_o3d.export bop OUT --out DIR``: a scene of a dataset in BOP's format, made from the
dataset's files (the same files as ``outputs.bop`` writes, mine_o3d/products/bop.py): the instances' meshes
(``meshes/``, outputs.meshes), their amodal masks (``annotations/instances.json``, outputs.amodal), the poses
(``groundtruth.txt``), the z-depth (``depth_gt/``, or ``depth/`` without a depth sensor) and the RGB frames."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from ..core.errors import OutputError
from ..dataset.writers.files import write_json
from ..dataset.writers.png import write_png
from ..products.bop import SPLIT, camera_entry, frame_entries, write_models
from .kitti import link_or_copy
from .scene_files import ExportScene


def _annotations(dataset: Path, scene: ExportScene) -> dict[int, list[dict]]:
    """Frame → its COCO annotations (with amodal masks) of the scene."""
    path = dataset / "annotations" / "instances.json"
    if not path.is_file():
        raise OutputError(f"{path}: missing; the BOP export needs a walk with outputs.coco and outputs.amodal")
    coco = json.loads(path.read_text(encoding="utf-8"))
    frame_of = {im["id"]: im["frame"] for im in coco["images"] if im.get("scene") == scene.name}
    out: dict[int, list[dict]] = {f: [] for f in frame_of.values()}
    for a in coco["annotations"]:
        if a["image_id"] in frame_of:
            if "amodal_segmentation" not in a:
                raise OutputError(f"{path}: annotations without amodal_segmentation; walk with outputs.amodal: true")
            out[frame_of[a["image_id"]]].append(a)
    return out


def _meshes(scene: ExportScene) -> dict:
    """Instance id → (vertices, triangles), world frame, of every equipment instance (a thing with triangles)."""
    import open3d as o3d

    index = scene.root / "meshes" / "instances.json"
    if not index.is_file():
        raise OutputError(f"{index}: missing; the BOP export needs the instances' meshes: walk with outputs.meshes")
    out = {}
    for e in json.loads(index.read_text(encoding="utf-8"))["instances"]:
        if e["isthing"] and e["triangles"]:
            m = o3d.io.read_triangle_mesh(str(scene.root / e["file"]))  # file: relative to the scene folder
            out[e["id"]] = (np.asarray(m.vertices, np.float64), np.asarray(m.triangles, np.int64))
    return out


def _depth(scene: ExportScene, f: int, width: int, height: int) -> np.ndarray:
    """Frame ``f``'s exact z-depth (metres, inf = none) at image size."""
    from ..dataset.annotate import upsample_nearest

    folder = "depth_gt" if scene.has("depth_gt") else "depth"
    path = scene.root / folder / f"{f:06d}.png"
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise OutputError(f"{path}: missing or unreadable; the BOP export needs the walk's depth (outputs.depth)")
    z = np.where(img > 0, img.astype(np.float64) / scene.camera["depth_scale"], np.inf)
    return upsample_nearest(z, width, height)


def write_bop(dataset: Path, scene: ExportScene, stage: Path) -> int:
    """The scene as a BOP dataset in ``stage`` (models/, train/000000/); returns the frames written."""
    cam = scene.camera
    if cam.get("distortion"):
        raise OutputError(f"{scene.root / 'camera.json'}: distortion {cam['distortion']}: BOP's cameras are "
                          "pinholes; make the dataset with camera.distortion: null")
    anns = _annotations(dataset, scene)
    (stage / "models").mkdir(parents=True)
    models, _ = write_models(stage / "models", _meshes(scene))
    k, w, h = np.asarray(cam["opencv"]["K"], np.float64), cam["width"], cam["height"]
    split = stage / SPLIT
    for folder in ("mask", "mask_visib", "depth"):
        (split / folder).mkdir(parents=True, exist_ok=True)
    tables: dict[str, dict] = {"camera": {}, "gt": {}, "gt_info": {}, "boxes": {}}
    for f in range(len(scene.times)):
        w2c = np.linalg.inv(scene.poses[f])
        depth = _depth(scene, f, w, h)
        gts, info, boxes, masks = frame_entries(anns.get(f, []), w2c, models, depth, h, w, k)
        for j, (full, seen) in enumerate(masks):
            for folder, m in (("mask", full), ("mask_visib", seen)):
                write_png(split / folder / f"{f:06d}_{j:06d}.png", m.astype(np.uint8) * 255, 1)
        units = np.where(np.isfinite(depth), np.rint(depth * cam["depth_scale"]), 0).clip(0, 65535)
        write_png(split / "depth" / f"{f:06d}.png", units.astype(np.uint16), 1)
        rgb = scene.frame_file("rgb", f)
        if rgb is not None:
            (split / "rgb").mkdir(parents=True, exist_ok=True)
            link_or_copy(rgb, split / "rgb" / f"{f:06d}{rgb.suffix}")
        for key, entry in (("camera", camera_entry(k, cam["depth_scale"], w2c)), ("gt", gts), ("gt_info", info),
                           ("boxes", boxes)):
            tables[key][str(f)] = entry
    for name, key in (("scene_camera", "camera"), ("scene_gt", "gt"), ("scene_gt_info", "gt_info"),
                      ("scene_gt_boxes", "boxes")):
        write_json(split / f"{name}.json", tables[key], indent=2)
    return len(scene.times)

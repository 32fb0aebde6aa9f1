"""Turning one frame's maps into its files and its record.

This runs in the thread that raycasts, between casts: Open3D's ``cast_rays``
holds the GIL for the whole cast while it uses every core, so a writer thread
cannot run beside it; what can overlap writing with casting is whole frames
made by several processes with fewer raycast threads each (mine_o3d.backends.local;
``python bench/labels.py`` compares one process with several). It needs no
Open3D, only the maps.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .annotate import Runs, annotate, panoptic_segments, upsample_nearest
from .records import RECORD_VERSION, record_path
from .writers.images import encode_depth, panoptic_rgb, write_jpeg
from .writers.png import write_bytes, write_png


@dataclass(frozen=True)
class FrameContext:
    """What turning a scene's frames into files needs: no scene, no Open3D."""

    tmp: str
    scene: str
    variation: int
    width: int
    height: int
    key: str  # config hash, stored in every record
    labels: bool
    depth: bool
    normals: bool
    coverage: bool
    rgb: bool
    coco: bool
    panoptic: bool
    polygons: bool
    min_area_px: int
    png_level: int
    depth_scale: float
    max_depth_m: float
    category_of: dict = field(default_factory=dict)
    thing_ids: tuple = ()
    void_ids: tuple = ()  # instance ids that are void in panoptic (clutter)
    sensor: object = None  # a sensors.DepthSensor: depth/ is what it reports, depth_gt/ the raycast depth
    seed: int = 0
    grid_k: tuple = ()  # the ray grid's K, row by row (the sensor's focal length and rays)
    jpeg_quality: int = 0  # 0: RGB frames as PNG; else as JPEG of this quality



def _panoptic(ctx: FrameContext, image_map: np.ndarray, runs: Runs):
    """Panoptic segments of a frame; clutter (``ctx.void_ids``) is void, so its pixels are cleared first."""
    if not ctx.void_ids:
        return panoptic_segments(image_map, ctx.category_of, ctx.min_area_px, runs)
    pan_map = np.where(np.isin(image_map, ctx.void_ids), 0, image_map).astype(image_map.dtype)
    return panoptic_segments(pan_map, ctx.category_of, ctx.min_area_px)


def write_npy(path: Path, array: np.ndarray) -> str:
    """``np.save`` to ``path``; returns the sha256 of the bytes written."""
    import hashlib
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    path.write_bytes(buf.getvalue())
    return hashlib.sha256(buf.getvalue()).hexdigest()


def image_file(ctx: FrameContext, stem: str) -> str:
    """What COCO's ``images[*].file_name`` names, relative to the dataset root:
    a file this frame writes, because loaders open it. The RGB frame when it is
    rendered; else the panoptic PNG (8-bit RGB at image size, like a photo);
    else the label map, else the depth map (both at grid resolution)."""
    name, rgb = ctx.scene, f"{stem}{rgb_suffix(ctx.jpeg_quality)}"
    for on, rel in ((ctx.rgb, f"scenes/{name}/rgb/{rgb}"), (ctx.panoptic, f"panoptic/{name}_{stem}.png"),
                    (ctx.labels, f"scenes/{name}/labels/{stem}.png"), (ctx.depth, f"scenes/{name}/depth/{stem}.png")):
        if on:
            return rel
    raise ValueError("outputs.coco needs an image file for images[*].file_name: turn on outputs.rgb, "
                     "outputs.panoptic, outputs.labels or outputs.depth")


def rgb_suffix(jpeg_quality: int) -> str:
    """The RGB frames' file suffix: .jpg with a JPEG quality, else .png."""
    return ".jpg" if jpeg_quality else ".png"


def sensed_depth(ctx: FrameContext, f: int, maps: dict) -> np.ndarray:
    """The depth ``ctx.sensor`` reports for frame ``f`` (the raycast depth without one), seeded per frame."""
    if ctx.sensor is None:
        return maps["depth"]
    from .sensors import frame_rng, sense

    d = maps["depth"]
    ideal = np.where(np.isfinite(d) & (d <= ctx.max_depth_m), d, 0.0)
    rgb = maps.get("render", maps.get("rgb"))  # the surfaces' light, before the RGB camera's effects
    if rgb is not None and rgb.shape[:2] != ideal.shape:
        rgb = None  # the dark-surface rule needs RGB at the grid's size
    return sense(ctx.sensor, ideal, np.array(ctx.grid_k), frame_rng(ctx.seed, ctx.variation, f), rgb)


def _write_maps(ctx: FrameContext, f: int, maps: dict) -> dict[str, str]:
    """The frame's map files, as configured; returns file → sha256 in the order written."""
    tmp, name, stem = Path(ctx.tmp), ctx.scene, f"{f:06d}"
    digests: dict[str, str] = {}

    def put(rel: str, image) -> None:
        digests[rel] = write_png(tmp / rel, image, ctx.png_level)

    if ctx.labels:
        put(f"scenes/{name}/labels/{stem}.png", maps["instance"])
        put(f"scenes/{name}/classes/{stem}.png", maps["class_id"])
    if ctx.depth:
        put(f"scenes/{name}/depth/{stem}.png", encode_depth(sensed_depth(ctx, f, maps), ctx.depth_scale,
                                                            ctx.max_depth_m))
        if ctx.sensor is not None:
            put(f"scenes/{name}/depth_gt/{stem}.png", encode_depth(maps["depth"], ctx.depth_scale, ctx.max_depth_m))
    if ctx.normals:
        rel = f"scenes/{name}/normals/{stem}.npy"
        digests[rel] = write_npy(tmp / rel, maps["normals"])
    if ctx.coverage:
        put(f"scenes/{name}/coverage/{stem}.png", np.rint(maps["coverage"] * 255).astype(np.uint8))
    if ctx.rgb and ctx.jpeg_quality:
        rel = f"scenes/{name}/rgb/{stem}.jpg"
        digests[rel] = write_jpeg(tmp / rel, maps["rgb"], ctx.jpeg_quality)
    elif ctx.rgb:
        put(f"scenes/{name}/rgb/{stem}.png", maps["rgb"])
    if "lidar" in maps:  # this frame's LiDAR scan (mine_o3d.lidar_scans)
        from .writers.lidar import write_scan_ply

        rel = f"scenes/{name}/lidar/{stem}.ply"
        digests[rel] = write_scan_ply(tmp / rel, maps["lidar"])
    return digests


def finish_frame(ctx: FrameContext, f: int, timestamp: float, maps: dict, timer) -> None:
    """Write frame ``f``'s files from its ``maps`` (instance, class_id, depth
    and, as configured, normals, coverage, rgb) and then its record, which
    commits the frame: COCO entries without ids (given in frame order at the
    merge) and the sha256 of every file. Stage times go to ``timer.add(stage, t0)``."""
    tmp, name, stem = Path(ctx.tmp), ctx.scene, f"{f:06d}"
    W, H = ctx.width, ctx.height
    t0 = time.perf_counter()
    instance = maps["instance"]
    digests = _write_maps(ctx, f, maps)  # file → sha256, in the order written
    t0 = timer.add("write_maps", t0)
    record = {"version": RECORD_VERSION, "scene": name, "variation": ctx.variation, "frame": f}
    if ctx.coco or ctx.panoptic:
        record["image"] = {
            "file_name": image_file(ctx, stem), "width": W, "height": H, "scene": name, "frame": f,
            "timestamp": round(float(timestamp), 6),
            "label_file": f"scenes/{name}/labels/{stem}.png" if ctx.labels else None,
            "depth_file": f"scenes/{name}/depth/{stem}.png" if ctx.depth else None,
        }
        image_map = upsample_nearest(instance, W, H)
        runs = Runs(image_map)
    if ctx.coco:
        record["annotations"] = [
            {"category_id": ctx.category_of[a.instance_id], "segmentation": a.segmentation, "area": a.area,
             "bbox": list(a.bbox_xywh), "iscrowd": 0, "instance_id": a.instance_id, "num_pieces": a.num_pieces}
            for a in annotate(instance, list(ctx.thing_ids), W, H, polygons=ctx.polygons, min_area=ctx.min_area_px,
                              runs=runs)
        ]
        t0 = timer.add("annotate", t0)
    if ctx.panoptic:
        seg, info = _panoptic(ctx, image_map, runs)
        pname = f"{name}_{stem}.png"
        digests[f"panoptic/{pname}"] = write_png(tmp / "panoptic" / pname, panoptic_rgb(seg), ctx.png_level)
        record["panoptic"] = {"file_name": pname, "segments_info": info}
        t0 = timer.add("panoptic", t0)
    record["sha256"] = digests
    record["config_hash"] = ctx.key
    path = record_path(tmp, name, f)  # its folder is made with the context
    part = path.with_suffix(".part")
    write_bytes(part, json.dumps(record, allow_nan=False, separators=(",", ":")).encode())
    os.replace(part, path)  # the record last: it commits the frame
    timer.add("commit", t0)

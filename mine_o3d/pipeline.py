"""run(config, out) → manifest: the library entry point.

Data flows one way: config → Scene → poses → Labels → annotations → files.
Only the outputs the config asks for are computed and written.
"""

from __future__ import annotations

import platform
import sys
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .annotate import Runs, annotate, panoptic_segments, upsample_nearest
from .classes import BY_NAME, CLASSES
from .config import Config, resolved_dict
from .errors import ConfigError
from .label import Labeller
from .scene.build import STREAM_LOOKS, STREAM_TRAJECTORY, build_scene, rng_for
from .trajectory import walk
from .types import Intrinsics, Scene
from .writers.coco import CocoBuilder
from .writers.files import StagedDir, write_json
from .writers.images import encode_depth, panoptic_rgb, write_png
from .writers.meshes import write_meshes
from .writers.tum import write_file_list, write_groundtruth


@dataclass
class Timer:
    seconds: dict = field(default_factory=lambda: defaultdict(float))

    def add(self, stage: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.seconds[stage] += t1 - t0
        return t1


class BackgroundWriter:
    """Encodes and writes PNGs on one thread while the next frame is cast
    (OpenCV releases the GIL). At most ``depth`` writes wait; the first error
    is raised in the caller's thread."""

    def __init__(self, depth: int = 16):
        from concurrent.futures import ThreadPoolExecutor

        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mine_o3d-writer")
        self._pending: list = []
        self._depth = depth

    def submit(self, fn, *args) -> None:
        self._pending.append(self._pool.submit(fn, *args))
        while len(self._pending) > self._depth:
            self._pending.pop(0).result()

    def drain(self) -> None:
        while self._pending:
            self._pending.pop(0).result()

    def __enter__(self) -> "BackgroundWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc_type is None:
                self.drain()
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)
        return False


@dataclass(frozen=True)
class RunSummary:
    out: Path
    frames: int
    annotations_per_class: dict
    instances_per_class: dict
    seconds: dict


def intrinsics_of(cfg: Config) -> Intrinsics:
    c = cfg.camera
    return Intrinsics.from_hfov(c.width, c.height, c.hfov_deg)


def camera_record(cfg: Config, intr: Intrinsics, scene: Scene) -> dict:
    cols, rows = cfg.grid
    g = intr.scaled(cols, rows)
    return {
        "convention": "pixel centres at (u + 0.5, v + 0.5), as Open3D's raycaster and renderer; "
        "'opencv' holds the same camera with integer pixel centres (cx - 0.5, cy - 0.5)",
        "width": intr.width,
        "height": intr.height,
        "fx": intr.fx,
        "fy": intr.fy,
        "cx": intr.cx,
        "cy": intr.cy,
        "K": intr.matrix.tolist(),
        "opencv": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx - 0.5, "cy": intr.cy - 0.5, "K": intr.opencv_matrix.tolist()},
        "hfov_deg": cfg.camera.hfov_deg,
        "grid": {"cols": cols, "rows": rows, "fx": g.fx, "fy": g.fy, "cx": g.cx, "cy": g.cy, "K": g.matrix.tolist(),
                 "supersample": cfg.camera.supersample},
        "depth_scale": cfg.camera.depth_scale,
        "depth_unit": "uint16 PNG value / depth_scale = z-depth in metres along the optical axis; 0 = no hit or beyond max_depth_m",
        "max_depth_m": cfg.camera.max_depth_m,
        "local_origin": scene.local_origin.tolist(),
        "pose_convention": "world_from_camera, OpenCV optical frame (x right, y down, z forward), metres",
    }


def run(cfg: Config, out: str | Path, *, overwrite: bool = False, progress: bool = False,
        config_path: str | None = None) -> RunSummary:
    """Generate the dataset described by ``cfg`` into ``out`` (atomically)."""
    from tqdm import tqdm

    out = Path(out)
    o = cfg.outputs
    intr = intrinsics_of(cfg)
    cols, rows = cfg.grid
    W, H = intr.width, intr.height
    timer = Timer()
    coco = CocoBuilder(__version__, cfg.seed)
    ann_counts: Counter = Counter()
    inst_counts: Counter = Counter()
    frames_total = 0
    renderer = None
    if o.rgb:  # started only when RGB is asked for; fails early with the fix in the message
        from .render import get_renderer

        renderer = get_renderer(W, H)
    with StagedDir(out, overwrite) as tmp, BackgroundWriter() as writer:
        bar = tqdm(total=cfg.variations * cfg.trajectory.frames, unit="frame", disable=not progress, dynamic_ncols=True)
        for v in range(cfg.variations):
            t0 = time.perf_counter()
            scene = build_scene(cfg, v)
            t0 = timer.add("scene", t0)
            try:
                traj = walk(cfg.trajectory, scene.samples, scene.profile, rng_for(cfg.seed, v, STREAM_TRAJECTORY))
            except ConfigError as err:  # name the file, as load-time errors do
                raise ConfigError(f"{config_path}: {err}" if config_path else str(err)) from None
            t0 = timer.add("trajectory", t0)
            labeller = Labeller(scene, intr, (cols, rows), normals=o.normals, supersample=cfg.camera.supersample)
            t0 = timer.add("raycast_setup", t0)
            if renderer is not None:
                from .render import plan_lighting
                from .scene.materials import scene_looks

                looks_rng = rng_for(cfg.seed, v, STREAM_LOOKS)
                renderer.load(scene, scene_looks(looks_rng, scene), plan_lighting(cfg.lighting, scene, looks_rng))
                t0 = timer.add("render_setup", t0)
            sdir = tmp / "scenes" / scene.name
            for sub, wanted in (("labels", o.labels), ("classes", o.labels), ("depth", o.depth), ("normals", o.normals),
                                ("rgb", o.rgb), ("coverage", o.coverage)):
                if wanted:
                    (sdir / sub).mkdir(parents=True)
            sdir.mkdir(parents=True, exist_ok=True)
            if o.panoptic:
                (tmp / "panoptic").mkdir(exist_ok=True)
            category_of = {obj.id: BY_NAME[obj.class_name].id for obj in scene.objects}
            thing_ids = [obj.id for obj in scene.objects if BY_NAME[obj.class_name].isthing]
            for obj in scene.objects:
                if BY_NAME[obj.class_name].isthing:
                    inst_counts[obj.class_name] += 1
            depth_files, rgb_files = [], []
            loop_start = time.perf_counter()
            for f, (ts, pose) in enumerate(zip(traj.times, traj.world_from_camera)):
                t0 = time.perf_counter()
                labels = labeller.cast(pose)
                t0 = timer.add("raycast", t0)
                stem = f"{f:06d}"
                if o.labels:
                    writer.submit(write_png, sdir / "labels" / f"{stem}.png", labels.instance, o.png_compression)
                    writer.submit(write_png, sdir / "classes" / f"{stem}.png", labels.class_id, o.png_compression)
                if o.depth:
                    depth_png = encode_depth(labels.depth, cfg.camera.depth_scale, cfg.camera.max_depth_m)
                    writer.submit(write_png, sdir / "depth" / f"{stem}.png", depth_png, o.png_compression, "depth")
                    depth_files.append(f"depth/{stem}.png")
                if o.normals:
                    np.save(sdir / "normals" / f"{stem}.npy", labels.normals)
                if o.coverage:
                    cover = np.rint(labels.coverage * 255).astype(np.uint8)
                    writer.submit(write_png, sdir / "coverage" / f"{stem}.png", cover, o.png_compression, "depth")
                t0 = timer.add("write_maps", t0)
                if renderer is not None:
                    rgb = renderer.render(intr, pose, far=2.0 * cfg.camera.max_depth_m + 100.0)
                    writer.submit(write_png, sdir / "rgb" / f"{stem}.png", rgb, o.png_compression, "depth")
                    rgb_files.append(f"rgb/{stem}.png")
                    t0 = timer.add("render", t0)
                if o.coco or o.panoptic:
                    image_id = coco.add_image(
                        file_name=f"scenes/{scene.name}/rgb/{stem}.png",
                        width=W, height=H, scene=scene.name, frame=f, timestamp=round(float(ts), 6),
                        label_file=f"scenes/{scene.name}/labels/{stem}.png" if o.labels else None,
                        depth_file=f"scenes/{scene.name}/depth/{stem}.png" if o.depth else None,
                    )
                if o.coco or o.panoptic:
                    image_map = upsample_nearest(labels.instance, W, H)
                    runs = Runs(image_map)
                if o.coco:
                    for ann in annotate(labels.instance, thing_ids, W, H, polygons=o.polygons, min_area=o.min_area_px, runs=runs):
                        cat = category_of[ann.instance_id]
                        coco.add_annotation(image_id, cat, ann)
                        ann_counts[CLASSES[cat - 1].name] += 1
                    t0 = timer.add("annotate", t0)
                if o.panoptic:
                    seg, info = panoptic_segments(image_map, category_of, o.min_area_px, runs)
                    name = f"{scene.name}_{stem}.png"
                    writer.submit(write_png, tmp / "panoptic" / name, panoptic_rgb(seg), o.png_compression)
                    coco.add_panoptic(image_id, name, info)
                    t0 = timer.add("panoptic", t0)
                frames_total += 1
                bar.update(1)
            writer.drain()
            timer.add("frame_loop", loop_start)
            t0 = time.perf_counter()
            write_json(sdir / "camera.json", camera_record(cfg, intr, scene), indent=2)
            write_groundtruth(sdir / "groundtruth.txt", traj.times, traj.world_from_camera)
            if o.depth:
                write_file_list(sdir / "depth.txt", "depth", traj.times, depth_files)
            if o.rgb:
                write_file_list(sdir / "rgb.txt", "color", traj.times, rgb_files)
            if o.meshes:
                index = write_meshes(sdir / "meshes", scene)
                write_json(sdir / "meshes" / "instances.json", {"local_origin": scene.local_origin.tolist(), "instances": index}, indent=2)
            timer.add("scene_files", t0)
        bar.close()
        t0 = time.perf_counter()
        if o.coco:
            write_json(tmp / "annotations" / "instances.json", coco.instances_json())
        if o.panoptic:
            write_json(tmp / "annotations" / "panoptic.json", coco.panoptic_json())
        timer.add("coco_files", t0)
        seconds = {k: round(v, 4) for k, v in timer.seconds.items()}
        import open3d

        manifest = {
            "mine_o3d": __version__,
            "config_file": config_path,
            "config": resolved_dict(cfg),
            "seed": cfg.seed,
            "classes": [{"id": c.id, "name": c.name, "isthing": c.isthing, "color": list(c.color)} for c in CLASSES],
            "counts": {
                "scenes": cfg.variations,
                "frames": frames_total,
                "instances_per_class": dict(sorted(inst_counts.items())),
                "annotations_per_class": dict(sorted(ann_counts.items())),
            },
            "seconds_per_stage": seconds,
            "versions": {
                "python": platform.python_version(),
                "numpy": np.__version__,
                "open3d": open3d.__version__,
                "platform": sys.platform,
            },
        }
        write_json(tmp / "dataset.json", manifest, indent=2)
    return RunSummary(out, frames_total, dict(ann_counts), dict(inst_counts), seconds)

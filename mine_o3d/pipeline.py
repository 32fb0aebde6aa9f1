"""run(config, out) → manifest: the library entry point.

Data flows one way: config → Scene → poses → Labels → annotations → files.
Only the outputs the config asks for are computed and written.
"""

from __future__ import annotations

import os
import platform
import shutil
import sys
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .classes import BY_NAME, CLASSES
from .config import Config, resolved_dict
from .errors import ConfigError, OutputError
from .finish import RECORD_VERSION, FrameContext, finish_frame, record_path
from .label import Labeller
from .types import Intrinsics, Scene
from .variation import build_variation, intrinsics_of
from .writers.coco import CocoStreamWriter
from .writers.files import StagedDir, write_json
from .writers.meshes import write_meshes
from .writers.o3d_trajectory import write_open3d_trajectory
from .writers.tum import write_file_list, write_groundtruth


@dataclass
class Timer:
    seconds: dict = field(default_factory=lambda: defaultdict(float))

    def add(self, stage: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.seconds[stage] += t1 - t0
        return t1


@dataclass(frozen=True)
class RunSummary:
    out: Path
    frames: int
    annotations_per_class: dict
    instances_per_class: dict
    seconds: dict
    processes: int = 1  # processes that made frames (workers > 1: this one and its helpers)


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


class SceneWork:
    """Everything one scene variation needs to make frames, built once per
    process (in a worker, once per variation it is given)."""

    def __init__(self, cfg: Config, v: int, config_path: str | None, *, render: bool):
        t0 = time.perf_counter()
        self.timer = Timer()
        self.cfg, self.v = cfg, v
        var = build_variation(cfg, v, config_path)
        self.intr, self.scene, self.traj = var.intrinsics, var.scene, var.walk
        t0 = self.timer.add("scene", t0)
        self.category_of = {obj.id: BY_NAME[obj.class_name].id for obj in self.scene.objects}
        self.thing_ids = [obj.id for obj in self.scene.objects if BY_NAME[obj.class_name].isthing]
        self._render = render
        self.labeller = None
        self.renderer = None

    def start(self) -> None:
        """Raycasting scene (and renderer) — only where frames are made."""
        if self.labeller is not None:
            return
        cfg, o = self.cfg, self.cfg.outputs
        t0 = time.perf_counter()
        self.labeller = Labeller(self.scene, self.intr, cfg.grid, normals=o.normals, supersample=cfg.camera.supersample,
                                 max_range=cfg.camera.max_depth_m, cull_segment=cfg.tunnel.cull_segment_m)
        t0 = self.timer.add("raycast_setup", t0)
        if self._render:
            from .render import renderer_for

            self.renderer = renderer_for(cfg, self.scene, self.v, plan=self.labeller.cull)
            self.timer.add("render_setup", t0)

    def prepare(self, f: int) -> None:
        """Raycasting scene (and renderer) ready for frame ``f``, ahead of it:
        set-up work, timed as raycast_setup and kept out of the frame."""
        self.start()
        t0 = time.perf_counter()
        self.labeller.prepare(self.traj.world_from_camera[f], float(self.traj.stations[f]))
        self.timer.add("raycast_setup", t0)

    def context(self, tmp: Path, key: str) -> FrameContext:
        cfg, o = self.cfg, self.cfg.outputs
        record_path(tmp, self.scene.name, 0).parent.mkdir(parents=True, exist_ok=True)
        return FrameContext(
            tmp=str(tmp), scene=self.scene.name, variation=self.v, width=self.intr.width, height=self.intr.height,
            key=key, labels=o.labels, depth=o.depth, normals=o.normals, coverage=o.coverage, rgb=o.rgb, coco=o.coco,
            panoptic=o.panoptic, polygons=o.polygons, min_area_px=o.min_area_px, png_level=o.png_compression,
            depth_scale=cfg.camera.depth_scale, max_depth_m=cfg.camera.max_depth_m,
            category_of=dict(self.category_of), thing_ids=tuple(self.thing_ids))

    def maps(self, f: int) -> dict:
        """Raycast (and render) frame ``f``: the maps :func:`finish_frame` turns into files."""
        cfg, timer = self.cfg, self.timer
        pose = self.traj.world_from_camera[f]
        t0 = time.perf_counter()
        labels = self.labeller.cast(pose, station=float(self.traj.stations[f]))
        t0 = timer.add("raycast", t0)
        maps = {"instance": labels.instance, "class_id": labels.class_id, "depth": labels.depth,
                "normals": labels.normals, "coverage": labels.coverage}
        if self.renderer is not None:
            if self.labeller.cull is not None:  # the stretches the raycast used for this pose
                self.renderer.show_window(*self.labeller.window)
            maps["rgb"] = self.renderer.render(self.intr, pose, far=2.0 * cfg.camera.max_depth_m + 100.0)
            timer.add("render", t0)
        return maps

    def write_scene_files(self, tmp: Path) -> None:
        cfg, o, traj, scene = self.cfg, self.cfg.outputs, self.traj, self.scene
        sdir = tmp / "scenes" / scene.name
        for sub, wanted in (("labels", o.labels), ("classes", o.labels), ("depth", o.depth), ("normals", o.normals),
                            ("rgb", o.rgb), ("coverage", o.coverage)):
            if wanted:
                (sdir / sub).mkdir(parents=True, exist_ok=True)
        sdir.mkdir(parents=True, exist_ok=True)
        if o.panoptic:
            (tmp / "panoptic").mkdir(exist_ok=True)
        stems = [f"{f:06d}.png" for f in range(len(traj.times))]
        write_json(sdir / "camera.json", camera_record(cfg, self.intr, scene), indent=2)
        write_groundtruth(sdir / "groundtruth.txt", traj.times, traj.world_from_camera)
        write_open3d_trajectory(sdir / "trajectory.json", self.intr, traj.world_from_camera)
        if o.depth:
            write_file_list(sdir / "depth.txt", "depth", traj.times, [f"depth/{s}" for s in stems])
        if o.rgb:
            write_file_list(sdir / "rgb.txt", "color", traj.times, [f"rgb/{s}" for s in stems])
        if o.meshes:
            index = write_meshes(sdir / "meshes", scene)
            write_json(sdir / "meshes" / "instances.json", {"local_origin": scene.local_origin.tolist(), "instances": index}, indent=2)


CHUNK_FRAMES = 25  # frames per Ray task (a worker builds its scene once per variation)
AUTO_MAX_PROCESSES = 8  # "auto" workers: at most this many processes (each holds its scene and BVH)
_WORK_CACHE: dict = {}


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def cached_work(cfg: Config, v: int, config_path: str | None, key: str) -> "SceneWork":
    """This process's SceneWork for variation ``v``: built once, one scene at a time."""
    work = _WORK_CACHE.get((key, v))
    if work is None:
        _WORK_CACHE.clear()
        work = _WORK_CACHE[(key, v)] = SceneWork(cfg, v, config_path, render=cfg.outputs.rgb)
    return work


def process_frames(cfg: Config, tmp: Path, v: int, frames: list[int], config_path: str | None, key: str,
                   on_frame=None, work: "SceneWork | None" = None) -> dict:
    """Make ``frames`` of variation ``v`` into ``tmp``, committing each frame
    with a record (written last, atomically) as soon as its files are on disk:
    the unit of work of every backend. ``on_frame()`` is called per commit;
    ``work`` is the variation's SceneWork when the caller has it already."""
    work = work or cached_work(cfg, v, config_path, key)
    if frames:
        work.prepare(frames[0])  # starts the raycaster (and renderer) on first use
    ctx, times = work.context(tmp, key), work.traj.times
    for f in frames:
        finish_frame(ctx, f, times[f], work.maps(f), work.timer)
        if on_frame is not None:
            on_frame()
    seconds = dict(work.timer.seconds)
    work.timer.seconds.clear()
    return {"frames": len(frames), "seconds": seconds, "pid": os.getpid()}


def resolve_workers(workers, backend: str = "local", rgb: bool = False) -> int:
    """``workers`` as a number of processes: an int ≥ 1, or ``"auto"`` = one
    per usable core (Ray: its CPUs), locally at most AUTO_MAX_PROCESSES and
    only for labels: with RGB a frame is mostly rendering, which already uses
    every core (on 2 cores a helper made the bundled walk's frame loop no
    faster: 14.4-14.8 s against 14.2-14.3 s), so "auto" is one process. (With
    "auto", :func:`mine_o3d.team.run_team` starts the helpers only once the
    frames left are worth their start-up.)"""
    from .team import usable_cores

    if workers == "auto":
        cores = usable_cores()
        if backend == "ray":
            return cores
        return 1 if rgb else min(cores, AUTO_MAX_PROCESSES)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise OutputError(f"workers must be an integer ≥ 1 or 'auto', got {workers!r}")
    return workers


def _worker(args) -> dict:
    cfg_data, tmp, v, frames, config_path, key, threads = args
    from . import label
    from .config import parse_config

    label.CAST_THREADS = threads
    return process_frames(parse_config(cfg_data, config_path or "<config>"), Path(tmp), v, frames, config_path, key)


def _frame_done(tmp: Path, scene: str, f: int, key: str) -> bool:
    """Whether the frame's record and every file it lists are intact."""
    import json

    path = record_path(tmp, scene, f)
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
        if rec.get("version") != RECORD_VERSION or rec.get("config_hash") != key:
            return False
        return all(_sha256(tmp / rel) == digest for rel, digest in rec["sha256"].items())
    except (OSError, ValueError, KeyError, TypeError):
        return False


def config_key(cfg: Config) -> str:
    import hashlib
    import json

    return hashlib.sha256(json.dumps(resolved_dict(cfg), sort_keys=True).encode()).hexdigest()[:16]


def run(cfg: Config, out: str | Path, *, overwrite: bool = False, progress: bool = False,
        config_path: str | None = None, workers: int | str = 1, resume: bool = False, backend: str = "local") -> RunSummary:
    """Generate the dataset described by ``cfg`` into ``out``.

    The dataset is made in ``<parent>/.<name>.partial`` and renamed to ``out``
    at the end. Frames are units of work committed one by one (a record under
    ``records/``), so ``resume=True`` after a crash or a kill continues where
    it stopped, skipping frames whose files verify. ``workers`` > 1 makes
    frames in this process and ``workers - 1`` spawned helpers (mine_o3d.team:
    one raycasts while another writes); ``"auto"`` = one per core for labels
    (one process with RGB), helpers started only when the frames left would take this process alone more than
    ``team.HELPER_PAYOFF_S`` (:func:`resolve_workers`); ids are given in frame order
    at the merge, so the output is byte-identical whatever the number.
    ``backend="ray"`` sends the same units of work to Ray tasks (a local
    cluster of ``workers`` CPUs unless one is already connected; on several
    machines OUT's parent must be a shared filesystem).
    """
    from tqdm import tqdm

    out = Path(out)
    o = cfg.outputs
    if backend not in ("local", "ray"):
        raise OutputError(f"backend must be 'local' or 'ray', got {backend!r}")
    adaptive = workers == "auto"  # helpers only when the frames left are worth their start-up
    workers = resolve_workers(workers, backend, rgb=o.rgb)
    timer = Timer()
    key = config_key(cfg)
    if o.rgb and backend == "local":  # started only when RGB is asked for; fails early with the fix in the message
        from .render import get_renderer

        get_renderer(cfg.camera.width, cfg.camera.height)
    in_process = backend == "local" and workers == 1
    with StagedDir(out, overwrite, resume=resume) as tmp:
        bar = tqdm(total=cfg.variations * cfg.trajectory.frames, unit="frame", disable=not progress, dynamic_ncols=True)
        names, inst_counts, todo_by_variation = [], Counter(), []
        loop_seconds = 0.0

        makers: set = set()

        def absorb(res: dict) -> None:
            for k, sec in res["seconds"].items():
                timer.seconds[k] += sec
            if res.get("frames"):
                makers.add(res["pid"])

        for v in range(cfg.variations):
            w = SceneWork(cfg, v, config_path, render=o.rgb)  # the renderer starts only if frames are made here
            absorb({"seconds": w.timer.seconds})
            w.timer.seconds.clear()
            t0 = time.perf_counter()
            w.write_scene_files(tmp)
            timer.add("scene_files", t0)
            names.append(w.scene.name)
            inst_counts.update(obj.class_name for obj in w.scene.objects if BY_NAME[obj.class_name].isthing)
            todo = [f for f in range(len(w.traj.times)) if not (resume and _frame_done(tmp, w.scene.name, f, key))]
            bar.update(len(w.traj.times) - len(todo))
            if in_process:  # make this variation's frames now, then let its scene go
                t0 = time.perf_counter()
                absorb(process_frames(cfg, tmp, v, todo, config_path, key, on_frame=lambda: bar.update(1), work=w))
                loop_seconds += time.perf_counter() - t0
            else:
                todo_by_variation.append((v, todo))
                if v == 0 and backend == "local":  # this process makes frames too, starting with this scene
                    _WORK_CACHE.clear()
                    _WORK_CACHE[(key, v)] = w
            del w
        t0 = time.perf_counter()
        units = []
        if backend == "ray":
            units = [(v, todo[i : i + CHUNK_FRAMES]) for v, todo in todo_by_variation for i in range(0, len(todo), CHUNK_FRAMES)]
            for res in _run_on_ray(units, resolved_dict(cfg), tmp, config_path, key, workers):
                absorb(res)
                bar.update(res["frames"])
        elif not in_process:
            from .team import run_team, split_units

            units = split_units(todo_by_variation)
            for res in run_team(units, cfg, resolved_dict(cfg), tmp, config_path, key, workers, on_frames=bar.update,
                                adaptive=adaptive):
                absorb(res)
            _WORK_CACHE.clear()
        timer.seconds["frame_loop"] += loop_seconds + (time.perf_counter() - t0 if units else 0.0)
        bar.close()

        t0 = time.perf_counter()
        coco = CocoStreamWriter(tmp / "annotations", __version__, cfg.seed, instances=o.coco, panoptic=o.panoptic)
        ann_counts: Counter = Counter()
        frames_total = 0
        for name in names:
            for f in range(cfg.trajectory.frames):  # every walk has exactly this many
                rec = _read_record(tmp, name, f)  # one at a time: memory stays flat
                frames_total += 1
                if "image" in rec:
                    for a in coco.add_frame(rec):
                        ann_counts[CLASSES[a["category_id"] - 1].name] += 1
        coco.close()
        shutil.rmtree(tmp / "records")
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
    return RunSummary(out, frames_total, dict(ann_counts), dict(inst_counts), seconds, max(1, len(makers)))


def _run_on_ray(units, data, tmp: Path, config_path, key, workers: int):
    """Yield unit results from Ray tasks, in submission order."""
    try:
        import ray
    except ImportError:
        raise OutputError("backend 'ray' needs Ray: pip install 'mine_o3d[ray]' (or ray), or use --backend local") from None
    if not ray.is_initialized():
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
    task = ray.remote(num_cpus=1, max_calls=200)(_worker)  # max_calls recycles workers (renderer long-run limits), as team.HELPER_FRAMES does locally
    refs = [task.remote((data, str(tmp), v, fs, config_path, key, 1)) for v, fs in units]  # one CPU per task
    for ref in refs:
        yield ray.get(ref)


def _read_record(tmp: Path, scene: str, f: int) -> dict:
    import json

    return json.loads(record_path(tmp, scene, f).read_text(encoding="utf-8"))

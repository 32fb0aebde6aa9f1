"""One mapping experiment on one scene: choose the poses (ground truth, a
seeded drift, or RGB-D odometry), pass the depth through a sensor model, fuse,
score. The library side of ``python -m mine_o3d.map``."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
import open3d as o3d

from ..core.errors import OutputError
from ..core.seeds import STREAM_MAP_ODOMETRY, run_rng
from ..sensors.depth import PRESETS, sense
from .dataset import SceneData
from .fusion import ODOMETRY_METHODS, Fusion, rgbd_odometry
from .metrics import observed_points, score
from .poses import Drift, ate_rmse, drifted, rpe, rpe_table

POSE_SOURCES = ("gt", "noisy", "odometry")
SENSORS = ("dataset", *PRESETS)  # dataset: depth/ as the walk wrote it


@dataclass(frozen=True)
class MapOptions:
    """``voxel``, ``tau`` (default 2 voxels) and ``max_range`` in metres; ``frames``: the first N (None = all)."""

    voxel: float = 0.05
    tau: float | None = None
    max_range: float = 10.0
    poses: str = "gt"
    drift: Drift = field(default_factory=Drift)
    sensor: str = "dataset"
    seed: int = 0
    frames: int | None = None
    stride: int = 1
    odometry: str = "point_to_plane"


@dataclass
class MapResult:
    mesh: o3d.geometry.TriangleMesh  # fused surface, local frame
    metrics: dict
    frames: list
    poses: np.ndarray  # (n, 4, 4) world_from_camera used for fusion, local frame
    errors: np.ndarray  # (n_vertices,) distance of each fused vertex to the GT surface, metres
    frames_per_s: float  # fusion throughput (integration only); kept out of the metrics, which are deterministic
    classes: np.ndarray | None = None  # (n_vertices,) voted category id of each fused vertex (0: none); None: no labels


def sensor_depth(data: SceneData, opts: MapOptions, f: int) -> np.ndarray:
    """Frame ``f``'s depth: the dataset's (``dataset``), the raycast depth (``ideal``) or what a preset
    sensor reports for the raycast depth (seeded per frame)."""
    if opts.sensor == "dataset":
        return data.depth(f)
    d = data.depth(f, ideal=True)
    if opts.sensor == "ideal":
        return d
    rng = run_rng(opts.seed, STREAM_MAP_ODOMETRY, f)
    return sense(PRESETS[opts.sensor], d, data.K, rng, data.rgb(f))


def fusion_poses(data: SceneData, opts: MapOptions, frames: list, bar) -> tuple[np.ndarray, dict]:
    """The poses fusion uses (local frame) and what to report about them."""
    gt = data.poses[frames]
    if opts.poses == "gt":
        return gt, {}
    if opts.poses == "noisy":
        return drifted(data.times[frames], gt, opts.drift), {"drift": asdict(opts.drift)}
    seq = ((sensor_depth(data, opts, f), data.rgb(f)) for f in frames)
    rel, failed = rgbd_odometry(data.K, seq, opts.max_range, opts.odometry, on_frame=bar.update)
    return gt[0] @ rel, {"odometry_failures": failed, "odometry_method": opts.odometry}


def map_scene(data: SceneData, opts: MapOptions, progress: bool = False) -> MapResult:
    """Fuse ``data``'s frames under ``opts`` and score the map against the GT meshes."""
    from tqdm import tqdm

    if opts.poses not in POSE_SOURCES or opts.sensor not in SENSORS or opts.odometry not in ODOMETRY_METHODS:
        raise OutputError(f"poses must be one of {POSE_SOURCES}, sensor one of {SENSORS} and odometry one "
                          f"of {ODOMETRY_METHODS}")
    if opts.poses == "odometry" and opts.odometry != "point_to_plane" and not data.has_rgb:
        raise OutputError(f"{data.root}: --odometry {opts.odometry} needs RGB (outputs.rgb: true in the walk's YAML); "
                          "use --odometry point_to_plane")
    frames = list(range(0, len(data.times), opts.stride))[: opts.frames]
    tau = 2 * opts.voxel if opts.tau is None else opts.tau
    passes = 2 if opts.poses == "odometry" else 1
    bar = tqdm(total=passes * len(frames), unit="frame", disable=not progress, dynamic_ncols=True)
    poses, extra = fusion_poses(data, opts, frames, bar)
    fusion, busy = Fusion(opts.voxel, opts.max_range, data.has_rgb), 0.0
    for i, f in enumerate(frames):
        depth, rgb = sensor_depth(data, opts, f), data.rgb(f)
        cls = data.classes(f) if data.has_classes else None
        t0 = time.perf_counter()
        fusion.integrate(data.K, poses[i], depth, rgb, cls)
        busy += time.perf_counter() - t0
        bar.update()
    bar.close()
    mesh = fusion.surface()
    if len(mesh.triangles) == 0:
        raise OutputError(f"{data.root}: the fused map is empty (no depth within {opts.max_range} m?); "
                          "raise --max-range or check the depth maps")
    observed = observed_points(data, frames, opts.max_range, opts.voxel)
    if len(observed) == 0:
        raise OutputError(f"{data.root}: no depth within {opts.max_range} m in the frames fused; raise --max-range")
    verts = np.asarray(mesh.vertices)
    voted = fusion.classes_at(verts) if data.has_classes else None
    m = score(mesh, data.meshes(), observed, tau, opts.seed, voted)
    m.update(extra, scene=data.name, frames=len(frames), voxel_m=opts.voxel, max_range_m=opts.max_range,
             poses=opts.poses, sensor=opts.sensor, seed=opts.seed)
    if opts.poses != "gt":
        gt = data.poses[frames]
        m.update(ate_rmse_m=ate_rmse(gt, poses), ate_aligned_rmse_m=ate_rmse(gt, poses, align=True),
                 rpe=rpe(gt, poses, 1), rpe_deltas=rpe_table(gt, poses))
    return MapResult(mesh, m, frames, poses, m.pop("_accuracy"), len(frames) / max(busy, 1e-9), voted)

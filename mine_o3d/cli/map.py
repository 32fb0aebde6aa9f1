"""CLI: ``python -m mine_o3d.map OUT --out DIR [--scene S] [--voxel 0.05] [--poses gt|noisy|odometry]``.

Fuses one scene of dataset OUT with Open3D's VoxelBlockGrid and scores the
map against the exported meshes (DIR/fused.ply; semantic.ply, the fused surface
with its voted classes, where the walk wrote class maps; metrics.json, report.md,
map.png); ``--source lidar`` maps its LiDAR scans instead (a point cloud,
``--icp`` to register them: mine_o3d/mapping/lidar_map.py); ``--formats
colmap,transforms`` writes the scene's poses for COLMAP and
nerfstudio/instant-ngp beside its groundtruth.txt. DIR is never the dataset
or inside it. Exit status 2 on bad input, with nothing written.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..core.errors import OutputError
from ..mapping.map_files import o3d_world, write_format, write_mesh_ply
from ..sensors.depth import PRESETS
from .common import OneLineParser, one_line_errors, positive_int, seed_int

MAP_FILES = frozenset({"fused.ply", "semantic.ply", "metrics.json", "report.md", "map.png", "poses_noisy.txt",
                       "poses_odometry.txt", "poses_icp.txt"})
DEPTH_MAX_RANGE_M = 10.0
FORMATS = ("colmap", "transforms")


def positive_float(text: str) -> float:
    """A finite number > 0 (metres, rates)."""
    try:
        x = float(text)
    except ValueError:
        x = -1.0
    if not (np.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return x


def rate(text: str) -> float:
    """A finite number >= 0 (drift rates)."""
    return 0.0 if text.strip() in ("0", "0.0") else positive_float(text)


def formats_arg(text: str) -> tuple[str, ...]:
    names = tuple(t for t in text.split(",") if t)
    bad = [n for n in names if n not in FORMATS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(FORMATS)}, got {text!r}")
    return names


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="python -m mine_o3d.map", description=__doc__.split("\n\n")[0])
    p.add_argument("dataset", metavar="OUT", help="a dataset written by python -m mine_o3d.walk")
    p.add_argument("--out", default=None, help="folder for the map, its metrics and report")
    p.add_argument("--scene", default=None, help="scene to map (default: the first, scene_000)")
    p.add_argument("--voxel", type=positive_float, default=0.05, help="TSDF voxel size, metres")
    p.add_argument("--tau", type=positive_float, default=None, help="precision/recall threshold, metres (2 voxels)")
    p.add_argument("--max-range", type=positive_float, default=None,
                   help=f"fuse depth up to this z, metres (default {DEPTH_MAX_RANGE_M:g}); LiDAR: returns up to this "
                        "range (default all)")
    p.add_argument("--source", choices=("depth", "lidar"), default="depth",
                   help="map the depth maps (TSDF mesh) or the LiDAR scans (point cloud; needs lidar: in the walk)")
    p.add_argument("--icp", action="store_true", help="lidar: register each scan to the map so far by "
                                                      "point-to-plane ICP, from the --poses prior")
    p.add_argument("--no-deskew", action="store_true", help="lidar: take a sweeping scan's points as they are (by "
                   "default each is moved into its scan's start frame under the --poses motion: mapping/deskew.py)")
    p.add_argument("--no-imu", action="store_true", help="lidar: deskew drifting poses' scans by the poses' rotation "
                   "alone (by default by the walk's measured gyroscope where it has an imu:)")
    p.add_argument("--poses", choices=("gt", "noisy", "odometry"), default="gt", help="poses to fuse with")
    p.add_argument("--drift-position", type=rate, default=0.02, help="noisy: position random walk, m/√s")
    p.add_argument("--drift-heading", type=rate, default=0.5, help="noisy: heading random walk, deg/√s")
    p.add_argument("--odometry", choices=("point_to_plane", "hybrid", "intensity"), default="point_to_plane",
                   help="odometry: Open3D's geometric, hybrid or photometric term (the last two need RGB)")
    p.add_argument("--sensor", choices=("dataset", *PRESETS), default="dataset",
                   help="depth to fuse: the dataset's depth/, the raycast depth (ideal), or a preset sensor's "
                        "(mine_o3d/sensors/depth.py) made from it")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the drift and sensor noise")
    p.add_argument("--frames", type=positive_int, default=None, help="fuse only the first N frames (after --stride)")
    p.add_argument("--stride", type=positive_int, default=1, help="fuse every N-th frame")
    p.add_argument("--formats", type=formats_arg, default=(), help="also write the scene's poses as colmap and/or "
                                                                   "transforms (comma-separated) into OUT/scenes/S/")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier map in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None, own_process: bool = False) -> int:
    """``own_process``: the process is this command alone (``python -m``), so the picture's renderer may start in
    it; otherwise the picture is rendered in a spawned process (Open3D allows one renderer, of one size, a process)."""
    args = build_parser().parse_args(argv)
    args.own_process = own_process
    return one_line_errors(lambda: run_map(args))


@contextlib.contextmanager
def _staged(out: Path):
    """A fresh folder beside ``out`` to write the map into; it replaces ``out`` when the block ends without
    an error, and is removed otherwise (nothing half-written at ``out``)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.map."))
    try:
        yield tmp
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _check_out(out: Path, overwrite: bool) -> None:
    """Refuse an --out that holds anything but an earlier map (that one only with --overwrite)."""
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise OutputError(f"{out}: exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()):
        foreign = sorted(p.name for p in out.iterdir() if p.name not in MAP_FILES or not p.is_file())
        if foreign or not (out / "metrics.json").is_file():
            raise OutputError(f"{out}: holds files that are not a map's ({', '.join(foreign[:3]) or 'no metrics.json'})"
                              "; choose an empty or new --out")
        if not overwrite:
            raise OutputError(f"{out}: holds an earlier map; pass --overwrite to replace it")


def _check_outside(root: Path, out: Path) -> None:
    """Refuse an --out that is the dataset or a folder inside it (links followed): the map is written beside
    a dataset, never into it (only ``--formats`` writes into its scenes, on purpose)."""
    data, target = root.resolve(), out.resolve()
    if target == data or data in target.parents:
        where = "is the dataset" if target == data else "is inside the dataset"
        raise OutputError(f"{out}: {where} ({root}), which the map never writes into; choose an --out outside "
                          f"it, such as {data.parent / (data.name + '_map')}")


def run_map(args: argparse.Namespace) -> int:
    """Load the scene, write the formats asked for, map and write the map (bad input raises a MineO3DError)."""
    from ..mapping.dataset import load_scene, scene_names

    root = Path(args.dataset)
    if not (root / "dataset.json").is_file():
        raise OutputError(f"{root}: not a mine_o3d dataset (no dataset.json); pass the --out of a walk")
    if args.out is None and not args.formats:
        raise OutputError("nothing to do: pass --out DIR to map, or --formats to write poses")
    if args.out is not None:
        _check_outside(root, Path(args.out))
    names = scene_names(root)
    name = args.scene or (names[0] if names else "scene_000")
    if args.source == "lidar":
        return _map_lidar(args, root, name)
    if args.icp:
        raise OutputError("--icp registers LiDAR scans: add --source lidar")
    data = load_scene(root, name)
    if args.out is not None:
        _check_out(Path(args.out), args.overwrite)
    for fmt in args.formats:
        write_format(data, fmt)
        print(f"wrote {fmt} poses of {data.name} into {data.root}")
    if args.out is None:
        return 0
    return _map(args, data)


def _map(args: argparse.Namespace, data) -> int:
    from ..mapping.picture import write_picture
    from ..mapping.poses import Drift, write_tum
    from ..mapping.report import write_report
    from ..mapping.run import MapOptions, map_scene
    from ..mapping.semantic import write_semantic_ply

    max_range = DEPTH_MAX_RANGE_M if args.max_range is None else args.max_range
    opts = MapOptions(args.voxel, args.tau, max_range, args.poses,
                      Drift(args.drift_position, args.drift_heading, args.seed), args.sensor, args.seed,
                      args.frames, args.stride, args.odometry)
    res = map_scene(data, opts, progress=not args.no_progress)
    out = Path(args.out)
    with _staged(out) as tmp:
        m = dict(res.metrics, dataset=str(Path(args.dataset).resolve().name))
        mesh = o3d_world(res.mesh, data.origin)
        write_mesh_ply(tmp / "fused.ply", mesh)
        if res.classes is not None:
            write_semantic_ply(tmp / "semantic.ply", np.asarray(mesh.vertices), np.asarray(mesh.triangles),
                               res.classes)
        (tmp / "metrics.json").write_text(json.dumps(m, indent=2, sort_keys=True, allow_nan=False) + "\n")
        est = res.poses.copy()
        est[:, :3, 3] += data.origin
        if args.poses != "gt":
            write_tum(tmp / f"poses_{args.poses}.txt", data.times[res.frames], est, f"{args.poses} poses")
        write_picture(tmp / "map.png", res.mesh, res.errors, m["tau_m"], data.poses[res.frames][:, :3, 3],
                      None if args.poses == "gt" else res.poses[:, :3, 3], m["coverage_per_class"],
                      getattr(args, "own_process", False))
        write_report(tmp / "report.md", m)
    print(f"mapped {m['frames']} frames of {data.name} into {out} at {res.frames_per_s:.1f} frames/s: "
          f"accuracy median {m['accuracy_m']['median']:.4f} m, completeness median {m['completeness_m']['median']:.4f}"
          f" m, F-score {m['fscore']:.3f} at {m['tau_m']:.3f} m" + (f", ATE {m['ate_rmse_m']:.3f} m"
                                                                    if "ate_rmse_m" in m else ""))
    return 0


def _map_lidar(args: argparse.Namespace, root: Path, name: str) -> int:
    """--source lidar: a point-cloud map of the scene's scans (mine_o3d.mapping.lidar_map)."""
    from ..mapping.lidar_map import LidarMapOptions, load_lidar_scene, map_lidar, write_lidar_map
    from ..mapping.poses import Drift

    if args.formats or args.sensor != "dataset" or args.poses == "odometry":
        bad = "--formats" if args.formats else "--sensor" if args.sensor != "dataset" else "--poses odometry"
        raise OutputError(f"{bad} applies to the depth maps, not to --source lidar; drop it (lidar takes --poses gt "
                          "or noisy, and --icp)")
    if args.out is None:
        raise OutputError("nothing to do: pass --out DIR to map the LiDAR scans")
    data = load_lidar_scene(root, name)
    out = Path(args.out)
    _check_out(out, args.overwrite)
    opts = LidarMapOptions(args.voxel, args.tau, args.max_range, args.poses,
                           Drift(args.drift_position, args.drift_heading, args.seed), args.icp, args.seed,
                           args.frames, args.stride, not args.no_deskew, not args.no_imu)
    res = map_lidar(data, opts)
    with _staged(out) as tmp:
        m = write_lidar_map(tmp, res, data.origin, str(root.resolve().name))
    print(f"mapped {m['frames']} LiDAR scans of {data.name} into {out}: accuracy median {m['accuracy_m']['median']:.4f}"
          f" m, completeness median {m['completeness_m']['median']:.4f} m, F-score {m['fscore']:.3f} at "
          f"{m['tau_m']:.3f} m" + (f", ATE {m['ate_rmse_m']:.3f} m" if "ate_rmse_m" in m else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main(own_process=True))

"""Label-pipeline throughput vs raw Open3D cast_rays on the same rays.

    python bench/labels.py [--trajectory trajectories/tunnel.yaml] [--frames N]

For each grid (256x256 and 640x480 by default) it builds the bundled scene,
walks the configured trajectory and prints:

* raw: frames/s of ``RaycastingScene.cast_rays`` alone on pre-built rays for
  the same poses (the ceiling; its BVH is built before the clock starts);
* pipeline: frames/s of the per-frame work of ``mine_o3d.pipeline.run``
  (rays -> id/class/depth maps -> COCO RLE + panoptic -> PNG files and the
  frame's record): wall time of its frame loop, less the one-time set-up of
  the raycasting scene;
* their ratio (target >= 0.7).

Raw and pipeline rounds alternate (5 each) and medians are printed.

Figures depend on the machine: run it where you quote it.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from mine_o3d.config import load_config
from mine_o3d.label import Labeller
from mine_o3d.pipeline import SceneWork, run

PER_FRAME = ("raycast", "write_maps", "annotate", "panoptic", "commit")


def measure(cfg, rounds: int = 5) -> tuple[float, float, dict]:
    """Median frames/s of raw cast_rays and of the pipeline, in interleaved
    rounds so that drift of a shared machine hits both alike."""
    work = SceneWork(cfg, 0, None, render=False)
    traj = work.traj
    lab = Labeller(work.scene, work.intr, cfg.grid)
    rays = [lab.rays(p) for p in traj.world_from_camera]  # Open3D tensors, as the pipeline casts them
    lab.cast_raw(rays[0])  # warm-up (the Labeller has built the BVH already)
    raw, pipe, stages = [], [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for r in rays:
            lab.cast_raw(r)
        raw.append(len(rays) / (time.perf_counter() - t0))
        with tempfile.TemporaryDirectory() as tmp:
            s = run(cfg, Path(tmp) / "out")
        # wall time of the frame loop less the one-time raycasting-scene set-up
        # (raw excludes its BVH build too); culling-window rebuilds stay in
        pipe.append(s.frames / (s.seconds["frame_loop"] - s.seconds.get("raycast_setup", 0.0)))
        stages.append({k: 1000 * s.seconds.get(k, 0.0) / s.frames for k in PER_FRAME})
    mid = int(np.argsort(pipe)[len(pipe) // 2])
    return float(np.median(raw)), float(np.median(pipe)), stages[mid]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    ap.add_argument("--frames", type=int, default=None, help="default: the trajectory's own")
    ap.add_argument("--grids", default="256x256,640x480")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"{'grid':>9} | {'raw cast_rays f/s':>17} | {'pipeline f/s':>12} | {'ratio':>5} | per-frame ms: " + ", ".join(PER_FRAME))
    for g in args.grids.split(","):
        cols, rows = (int(v) for v in g.split("x"))
        over = {} if args.frames is None else {"trajectory.frames": args.frames}
        cfg = load_config(args.trajectory, {**over, "camera.grid": [cols, rows], "outputs.rgb": False,
                                            "camera.width": cols, "camera.height": rows})
        raw, fps, ms = measure(cfg)
        print(f"{g:>9} | {raw:17.1f} | {fps:12.1f} | {fps / raw:5.2f} | " + ", ".join(f"{ms[k]:.1f}" for k in PER_FRAME))


if __name__ == "__main__":
    main()

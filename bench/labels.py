"""Label-pipeline throughput vs raw Open3D cast_rays on the same rays.

    python bench/labels.py [--trajectory trajectories/tunnel.yaml] [--frames 400] [--rounds 3] [--quick]

For each grid (256x256 and 640x480 by default) it builds the bundled scene,
walks the configured trajectory (its path, sampled at ``--frames`` poses: the
frame rate is scaled so the walk covers the same stretch of tunnel) and prints:

* raw: frames/s of ``RaycastingScene.cast_rays`` alone on pre-built rays for
  the same poses, on every core (the ceiling; its BVH is built before the
  clock starts), and on one thread (every 4th pose): what each of the N
  processes below casts with;
* pipeline, 1 process: frames/s of the per-frame work of
  ``mine_o3d.run.pipeline.run`` (rays -> id/class/depth maps -> COCO RLE +
  panoptic -> PNG files and the frame's record), raycasting on every core:
  wall time of its frame loop, less the one-time set-up of the raycasting scene;
* pipeline, N processes (N = cores, as ``--workers auto`` picks for a long
  walk): this process and N - 1 helpers, one raycast thread each, so that one
  writes while another casts; wall time of the frame loop less the one-time
  set-up of all of them (helpers start, build their scene and BVH: stage
  ``team_setup``, printed);
* their ratios to raw (target >= 0.7).

Raw and pipeline rounds alternate; medians are printed and written to the
``labels`` block of docs/performance.md. ``--quick`` (80 poses, one round)
checks that the bench runs end to end.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from report import publish, table

from mine_o3d import build_variation
from mine_o3d.config import load_config
from mine_o3d.run.backends import local
from mine_o3d.run.backends.base import usable_cores
from mine_o3d.run.pipeline import run
from mine_o3d.sensors.raycast import Labeller

PER_FRAME = ("raycast", "write_maps", "annotate", "panoptic", "commit")
BATCH = 50  # raw: rays are made BATCH poses at a time, outside the clock


def raw_fps(lab: Labeller, poses: np.ndarray, threads: int = 0) -> float:
    """Frames/s of cast_rays on ``threads`` threads (0: every core)."""
    spent = 0.0
    for i in range(0, len(poses), BATCH):
        rays = [lab.rays(p) for p in poses[i : i + BATCH]]  # Open3D tensors, as the pipeline casts them
        t0 = time.perf_counter()
        for r in rays:
            lab.cast_raw(r, threads)
        spent += time.perf_counter() - t0
    return len(poses) / spent


def pipeline_fps(cfg, workers: int) -> tuple[float, dict, float]:
    """Frames/s, ms per frame of each stage, and the one-time set-up left out (s)."""
    with tempfile.TemporaryDirectory() as tmp:
        # steady state: every process set up before the first frame
        s = run(cfg, Path(tmp) / "out", backend=local.create(workers, rgb=False, wait_for_helpers=True))
    if workers == 1:  # one-time set-up excluded, as raw excludes its BVH build; culling-window rebuilds stay in
        setup = s.seconds.get("raycast_setup", 0.0)
    else:
        setup = s.seconds["team_setup"]
        assert s.processes == workers, f"only {s.processes} of {workers} processes made frames"
    ms = {k: 1000 * s.seconds.get(k, 0.0) / s.frames for k in PER_FRAME}
    return s.frames / (s.seconds["frame_loop"] - setup), ms, setup


def measure(cfg, processes: int, rounds: int) -> dict:
    """Medians of raw cast_rays (every core, and one thread on every 4th pose),
    of the pipeline in one process and in ``processes``, in interleaved rounds
    so that drift of a shared machine hits all alike."""
    var = build_variation(cfg)
    lab = Labeller(var.scene, var.intrinsics, cfg.grid)
    poses = var.walk.world_from_camera
    lab.cast_raw(lab.rays(poses[0]))  # warm-up (the Labeller has built the BVH already)
    got: dict = {"raw": [], "raw1": [], "one": [], "many": [], "setup": [], "stages": []}
    for _ in range(rounds):
        got["raw"].append(raw_fps(lab, poses))
        got["raw1"].append(raw_fps(lab, poses[::4], threads=1))
        fps, ms, _ = pipeline_fps(cfg, 1)
        got["one"].append(fps)
        got["stages"].append(ms)
        if processes > 1:
            fps, _, setup = pipeline_fps(cfg, processes)
            got["many"].append(fps)
            got["setup"].append(setup)
    mid = int(np.argsort(got["one"])[len(got["one"]) // 2])
    out = {k: float(np.median(v)) if v else float("nan") for k, v in got.items() if k != "stages"}
    out["stages"] = got["stages"][mid]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    ap.add_argument("--frames", type=int, default=400, help="poses along the walk's path (default 400)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--grids", default="256x256,640x480")
    ap.add_argument("--quick", action="store_true", help="80 poses, one round: a check that it runs")
    args = ap.parse_args()
    if args.quick:
        args.frames, args.rounds = 80, 1
    n = usable_cores()
    print(f"{n} usable cores; {args.frames} poses, {args.rounds} rounds", flush=True)
    rows = []
    for g in args.grids.split(","):
        cols, rows_ = (int(v) for v in g.split("x"))
        base = load_config(args.trajectory)
        fps = base.trajectory.fps * args.frames / base.trajectory.frames  # same path, sampled at --frames poses
        cfg = load_config(args.trajectory, {"trajectory.frames": args.frames, "trajectory.fps": fps,
                                            "camera.grid": [cols, rows_],
                                            "outputs.rgb": False, "camera.width": cols, "camera.height": rows_})
        m = measure(cfg, n, args.rounds)
        raw = m["raw"]
        rows.append([g, f"{raw:.1f}", f"{m['raw1']:.1f}", f"{m['one']:.1f}", f"{m['one'] / raw:.2f}",
                     f"{m['many']:.1f}",
                     f"{m['many'] / raw:.2f}", f"{m['setup']:.1f}",
                     " / ".join(f"{m['stages'][k]:.1f}" for k in PER_FRAME)])
        print(" | ".join(rows[-1]), flush=True)
    header = ["grid", "raw `cast_rays` "
                      "f/s", "raw, 1 thread f/s", "1 process f/s", "ratio", f"{n} processes f/s", "ratio",
              "their set-up s", "1 process ms/frame: " + " / ".join(PER_FRAME)]
    rounds = "one round" if args.rounds == 1 else f"medians of {args.rounds} rounds"
    publish("labels", f"### Label pipeline against raw `cast_rays` ({args.frames} poses, {rounds})",
            table(header, rows))


if __name__ == "__main__":
    main()

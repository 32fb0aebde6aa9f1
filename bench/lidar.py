"""LiDAR scan throughput against raw ``cast_rays`` on the same rays → the
``lidar`` block of docs/performance.md.

    python bench/lidar.py [--scans 20] [--rounds 9] [--quick]

For each preset of mine_o3d/sensors/lidar.py: scans of the bundled mapping walk's
scene (whole scene, no culling) from the helmet mount at ``--scans`` times of
the walk, both ways a run casts them: a sweep (the default; each column from the
walk's pose at its own time, all columns in one cast) and a one-pose scan
(``motion_distortion: false``). Raw is ``RaycastingScene.cast_rays`` alone on
pre-built rays for the same poses, on the same threads; a sweep adds the walk's
poses at its column times, building its rays and the labelled, timed returns;
a one-pose scan its rays and returns. In each of ``--rounds`` rounds every scan
is cast raw and then ours, one after the other (both under the same moment's
load); a ratio is the median of the rounds' ratios (the sweep's also with the least and the greatest
round), and the block records the load average. Target ratio >= 0.8. The last column adds writing each sweep's
PLY (not part of the ratio).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import open3d as o3d
from report import ROOT, publish, table

from mine_o3d import build_variation
from mine_o3d.config import load_config
from mine_o3d.config.lidar import HELMET, PRESETS
from mine_o3d.core.seeds import STREAM_TRAJECTORY
from mine_o3d.dataset.writers.lidar import write_scan_ply
from mine_o3d.scene.trajectory import HeadNoise, WalkClock
from mine_o3d.sensors.lidar import column_times, directions, scan, sweep
from mine_o3d.sensors.raycast import Labeller


def raw_rays(lab: Labeller, world_from_lidar: np.ndarray, lidar) -> o3d.core.Tensor:
    """Rays of one pose (4, 4), or of one pose per column (azimuths, 4, 4), by plain numpy."""
    d, _ = directions(lidar)
    poses = np.broadcast_to(world_from_lidar, (lidar.azimuths, 4, 4))
    col = np.tile(np.arange(lidar.azimuths), lidar.channels)
    wd = np.einsum("nij,nj->ni", poses[col, :3, :3], d)
    o = poses[col, :3, 3] - lab.origin
    return o3d.core.Tensor(np.concatenate([o, wd], 1).astype(np.float32))


def timed(lab: Labeller, rays: o3d.core.Tensor, ours, *args) -> tuple[float, float]:
    """Seconds of the raw cast of ``rays``, then of ``ours(*args)``."""
    t0 = time.perf_counter()
    lab.cast_raw(rays)
    t1 = time.perf_counter()
    ours(*args)
    return t1 - t0, time.perf_counter() - t1


def rates(lab: Labeller, clock: WalkClock, starts: np.ndarray, lidar, rounds: int) -> list[float]:
    """[raw sweeps/s, sweeps/s, sweep ratio, one-pose ratio, sweeps/s with the PLY written], medians of rounds,
    then the least and the greatest sweep ratio of the rounds."""
    col = column_times(lidar)[0]

    def sweep_poses(t):
        return clock.world_from_camera(t + col, HELMET)

    def swept(t):  # what a run does for a scan starting at t: the poses of its columns, then the sweep
        return sweep(lab, sweep_poses(t), lidar)

    one = [clock.world_from_camera(t)[0] @ HELMET for t in starts]
    rays_sweep = [raw_rays(lab, sweep_poses(t), lidar) for t in starts]
    rays_one = [raw_rays(lab, p, lidar) for p in one]
    raw, ours, ratio, ratio_one, written = [], [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds):
            t = np.zeros(4)
            for k, t0 in enumerate(starts):  # scan by scan, raw then ours: both under the same moment's load
                t[:2] += timed(lab, rays_sweep[k], swept, t0)
                t[2:] += timed(lab, rays_one[k], scan, lab, one[k], lidar)
            raw.append(len(starts) / t[0])
            ours.append(len(starts) / t[1])
            ratio.append(t[0] / t[1])
            ratio_one.append(t[2] / t[3])
            t0 = time.perf_counter()
            for k, s in enumerate(starts):
                write_scan_ply(Path(tmp) / f"{k}.ply", swept(s))
            written.append(len(starts) / (time.perf_counter() - t0))
    return [float(np.median(x)) for x in (raw, ours, ratio, ratio_one, written)] + [min(ratio), max(ratio)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scans", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    n, rounds = (3, 3) if args.quick else (args.scans, args.rounds)
    cfg = load_config(ROOT / "trajectories" / "mapping.yaml")
    var = build_variation(cfg, 0)
    clock = WalkClock(cfg.trajectory, var.scene.samples, HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY))
    lab = Labeller(var.scene, var.intrinsics, (8, 8), cull_segment=None)
    rows, load = [], os.getloadavg()[0]
    for name, lidar in PRESETS.items():
        starts = np.linspace(0.0, var.walk.times[-1] - 1.0 / lidar.rate_hz, n)
        r_raw, r_ours, ratio, ratio_one, r_written, low, high = rates(lab, clock, starts, lidar, rounds)
        rows.append([name, str(lidar.channels * lidar.azimuths), f"{r_raw:.1f}", f"{r_ours:.1f}", f"{ratio:.2f}",
                     f"{low:.2f}–{high:.2f}", f"{ratio_one:.2f}", f"{r_written:.1f}"])
        print(" | ".join(rows[-1]), flush=True)
        load = max(load, os.getloadavg()[0])
    publish("lidar", f"### LiDAR scans against raw `cast_rays` ({n} scans of trajectories/mapping.yaml, whole scene, "
                     f"{rounds} alternating rounds; load average up to {load:.1f} on {os.cpu_count()} cores)",
            table(["preset", "rays per scan", "raw sweeps/s", "mine_o3d sweeps/s (poses, rays, returns)",
                   "sweep ratio (median of rounds)", "sweep ratio, rounds' range", "one-pose scan ratio",
                   "sweeps/s with PLY written"], rows))


if __name__ == "__main__":
    main()

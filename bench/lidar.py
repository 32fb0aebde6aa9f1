"""LiDAR scan throughput against raw ``cast_rays`` on the same rays → the
``lidar`` block of docs/performance.md.

    python bench/lidar.py [--scans 20] [--rounds 9] [--quick]

For each preset of mine_o3d/sensors/lidar.py: scans of the bundled mapping walk's
scene (whole scene, no culling) from the helmet mount at ``--scans`` poses of
the walk; raw is ``RaycastingScene.cast_rays`` alone on pre-built rays for the
same poses, on the same threads; a scan adds building its rays and the
labelled returns. In each of ``--rounds`` rounds every pose is cast raw and
then scanned, one after the other (both under the same moment's load); the
ratio is the median of the rounds' ratios, and the block records the load
average. Target ratio >= 0.8. The last column adds writing each scan's PLY
(not part of the ratio).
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
from mine_o3d.dataset.writers.lidar import write_scan_ply
from mine_o3d.sensors.lidar import directions, scan
from mine_o3d.sensors.raycast import Labeller


def raw_rays(lab: Labeller, world_from_lidar: np.ndarray, lidar) -> o3d.core.Tensor:
    d, _ = directions(lidar)
    wd = d @ world_from_lidar[:3, :3].T
    o = np.broadcast_to(world_from_lidar[:3, 3] - lab.origin, wd.shape)
    return o3d.core.Tensor(np.concatenate([o, wd], 1).astype(np.float32))


def rates(lab: Labeller, poses: list, lidar, rounds: int) -> tuple[float, float, float, float]:
    """(raw scans/s, scans/s, median ratio, scans/s with the PLY written), medians over ``rounds``."""
    rays = [raw_rays(lab, p, lidar) for p in poses]
    raw, ours, ratio, written = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds):
            t_raw = t_scan = 0.0
            for r, p in zip(rays, poses):  # pose by pose, raw then scan: both under the same moment's load
                t0 = time.perf_counter()
                lab.cast_raw(r)
                t1 = time.perf_counter()
                scan(lab, p, lidar)
                t_raw, t_scan = t_raw + t1 - t0, t_scan + time.perf_counter() - t1
            raw.append(len(rays) / t_raw)
            ours.append(len(poses) / t_scan)
            ratio.append(t_raw / t_scan)
            t0 = time.perf_counter()
            for i, p in enumerate(poses):
                write_scan_ply(Path(tmp) / f"{i}.ply", scan(lab, p, lidar))
            written.append(len(poses) / (time.perf_counter() - t0))
    return tuple(float(np.median(x)) for x in (raw, ours, ratio, written))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scans", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    n, rounds = (3, 3) if args.quick else (args.scans, args.rounds)
    var = build_variation(load_config(ROOT / "trajectories" / "mapping.yaml"), 0)
    lab = Labeller(var.scene, var.intrinsics, (8, 8), cull_segment=None)
    poses = [var.walk.world_from_camera[i] @ HELMET for i in np.linspace(0, len(var.walk.times) - 1, n).astype(int)]
    rows, load = [], os.getloadavg()[0]
    for name, lidar in PRESETS.items():
        r_raw, r_ours, ratio, r_written = rates(lab, poses, lidar, rounds)
        rows.append([name, str(lidar.channels * lidar.azimuths), f"{r_raw:.1f}", f"{r_ours:.1f}", f"{ratio:.2f}",
                     f"{r_written:.1f}"])
        print(" | ".join(rows[-1]), flush=True)
    load = max(load, os.getloadavg()[0])
    publish("lidar", f"### LiDAR scans against raw `cast_rays` ({n} poses of trajectories/mapping.yaml, whole scene, "
                     f"{rounds} alternating rounds; load average up to {load:.1f} on {os.cpu_count()} cores)",
            table(["preset", "rays per scan", "raw scans/s", "mine_o3d.sensors.lidar scans/s",
                   "ratio (median of rounds)", "scans/s with PLY written"], rows))


if __name__ == "__main__":
    main()

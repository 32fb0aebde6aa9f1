"""RGB rendering speed and memory on the bundled scene.

    python bench/rgb.py [--trajectory trajectories/tunnel.yaml] [--frames 1000]

Prints Open3D's version, RGB frames/s at the configured image size (renders
only, and renders + PNG encode), the ID-pass agreement with the raycaster on a
few poses (the alignment check), and peak RSS after 100 and after --frames
rendered frames (poses cycle through the walk).
"""

from __future__ import annotations

import argparse
import platform
import resource
import time

import numpy as np
import open3d as o3d

from mine_o3d.config import load_config
from mine_o3d.label import Labeller
from mine_o3d.pipeline import SceneWork
from mine_o3d.render import renderer_for
from mine_o3d.writers.png import encode_png


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    ap.add_argument("--frames", type=int, default=1000)
    args = ap.parse_args()
    cfg = load_config(args.trajectory)
    work = SceneWork(cfg, 0, args.trajectory, render=False)
    scene, traj, intr = work.scene, work.traj, work.intr
    r = renderer_for(cfg, scene)
    poses = traj.world_from_camera
    print(f"Open3D {o3d.__version__}, {platform.machine()}, image {intr.width}x{intr.height}, "
          f"{sum(len(o.mesh.triangles) for o in scene.objects)} triangles")

    lab = Labeller(scene, intr, cfg.grid)
    agree = [float((r.render_ids(intr, p) == lab.cast(p).instance).mean()) for p in poses[::25]]
    print(f"alignment: ID pass = raycast instance map on {100 * min(agree):.3f}% of pixels (worst of {len(agree)} poses)")

    times, rss100 = [], None
    for i in range(args.frames):
        t0 = time.perf_counter()
        img = r.render(intr, poses[i % len(poses)])
        times.append(time.perf_counter() - t0)
        if i == 99:
            rss100 = peak_rss_mb()
    t = np.array(times[5:])  # the first frames compile shaders
    t0 = time.perf_counter()
    for p in poses[:50]:
        encode_png(r.render(intr, p))  # the pipeline's encoder
    enc_fps = 50 / (time.perf_counter() - t0)
    print(f"render: {1 / np.median(t):.1f} frames/s median ({1000 * np.median(t):.0f} ms), "
          f"p95 {1000 * np.percentile(t, 95):.0f} ms, max {1000 * t.max():.0f} ms; render + PNG: {enc_fps:.1f} frames/s")
    print(f"peak RSS: {rss100:.0f} MB after 100 frames, {peak_rss_mb():.0f} MB after {args.frames} "
          f"(growth {peak_rss_mb() - rss100:.1f} MB)")
    assert img is not None


if __name__ == "__main__":
    main()

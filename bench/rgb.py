"""RGB rendering speed and memory on the bundled scene.

    python bench/rgb.py [--trajectory trajectories/tunnel.yaml] [--frames 1000] [--quick]

Prints and writes (the ``rgb-open3d-VERSION`` block of docs/performance.md) RGB frames/s at
the configured image size (renders only, and renders + PNG encode), the
ID-pass agreement with the raycaster on a few poses (the alignment check), and
peak RSS after 100 and after --frames rendered frames (poses cycle through the
walk). Run it under each Open3D version to compare them. ``--quick`` renders
200 frames.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import open3d as o3d
from report import publish, table

from mine_o3d import build_variation
from mine_o3d.config import load_config
from mine_o3d.dataset.writers.png import encode_png
from mine_o3d.sensors.raycast import Labeller
from mine_o3d.sensors.render import renderer_for


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--quick", action="store_true", help="200 frames: a check that it runs")
    args = ap.parse_args()
    if args.quick:
        args.frames = 200
    if args.frames < 100:
        ap.error("--frames must be at least 100 (RSS is read after the first 100)")
    cfg = load_config(args.trajectory)
    var = build_variation(cfg, 0, args.trajectory)
    scene, intr = var.scene, var.intrinsics
    r = renderer_for(cfg, scene)
    poses = var.walk.world_from_camera
    tris = sum(len(o.mesh.triangles) for o in scene.objects)

    lab = Labeller(scene, intr, cfg.grid)
    agree = [float((r.render_ids(intr, p) == lab.cast(p).instance).mean()) for p in poses[::25]]
    print(f"alignment: ID pass = raycast instance map on {100 * min(agree):.3f}% of pixels (worst of {len(agree)} "
          "poses)")

    times, rss100 = [], None
    for i in range(args.frames):
        t0 = time.perf_counter()
        r.render(intr, poses[i % len(poses)])
        times.append(time.perf_counter() - t0)
        if i == 99:
            rss100 = peak_rss_mb()
    t = np.array(times[5:])  # the first frames compile shaders
    t0 = time.perf_counter()
    for p in poses[:50]:
        encode_png(r.render(intr, p))  # the pipeline's encoder
    enc_fps = 50 / (time.perf_counter() - t0)
    rss = peak_rss_mb()
    header = ["image", "triangles", "RGB f/s (median ms)", "p95 / max ms", "render + PNG f/s",
              f"peak RSS after 100 → {args.frames} frames", "ID pass = raycast (worst pose)"]
    row = [f"{intr.width}×{intr.height}", f"{tris:,}", f"{1 / np.median(t):.1f} ({1000 * np.median(t):.0f})",
           f"{1000 * np.percentile(t, 95):.0f} / {1000 * t.max():.0f}", f"{enc_fps:.1f}",
           f"{rss100:.0f} → {rss:.0f} MB ({rss - rss100:+.0f} MB)", f"{100 * min(agree):.3f} % of pixels"]
    publish(f"rgb-open3d-{o3d.__version__}", f"### RGB rendering, Open3D {o3d.__version__} (bundled "
                                             "scene)", table(header, [row]))


if __name__ == "__main__":
    main()

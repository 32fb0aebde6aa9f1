"""Distorted against pinhole rays: what camera.distortion costs per frame.

    python bench/lens.py [--trajectory trajectories/tunnel.yaml] [--frames 60] [--rounds 5]
                         [--distortion K1 K2 P1 P2 K3] [--quick]

On the bundled scene and walk at the trajectory's image size, two Labellers
(the whole scene in one BVH, no culling) that differ only in the lens (none,
and ``--distortion``, by default a wide-angle barrel lens) label the same
poses, taking turns pose by pose; the medians of the calls are printed:

* rays: milliseconds per frame of ``Labeller.rays`` (the per-camera direction
  table times the pose: the part the lens could change);
* label: milliseconds per frame of ``Labeller.cast`` (rays, cast, id and depth
  maps); a distorted camera sees a different field of view, so this includes
  the scene's own difference;
* their ratios, distorted / pinhole (target: rays ≤ 1.05);
* once per camera: the undistortion table of the Labeller, the RGB source
  camera and remap maps; per RGB frame: ``cv2.remap`` of the source render
  (a random image of the source's size).

Written to the ``lens`` block of docs/performance.md; ``--quick`` (12 poses,
one round) checks that it runs.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from report import publish, table  # noqa: E402

from mine_o3d import build_variation  # noqa: E402
from mine_o3d.config import load_config  # noqa: E402
from mine_o3d.sensors.lens import Lens  # noqa: E402
from mine_o3d.sensors.raycast import Labeller  # noqa: E402

WIDE_ANGLE = [-0.25, 0.08, 0.001, -0.0015, -0.01]


def per_frame(fn, poses: np.ndarray) -> float:
    """Milliseconds per pose of ``fn(pose)``."""
    t0 = time.perf_counter()
    for p in poses:
        fn(p)
    return (time.perf_counter() - t0) / len(poses) * 1e3


def paired(fns: dict, poses: np.ndarray, rounds: int) -> dict:
    """Milliseconds of each ``fns[name](pose)`` call, the names taking turns pose by pose (the
    first name alternating), so that a change in the machine's load falls on both alike."""
    spent = {name: [] for name in fns}
    names = list(fns)
    for k in range(rounds):
        for i, p in enumerate(poses):
            for name in names if (i + k) % 2 == 0 else names[::-1]:
                t0 = time.perf_counter()
                fns[name](p)
                spent[name].append((time.perf_counter() - t0) * 1e3)
    return spent


def once(fn) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = fn()
    return (time.perf_counter() - t0) * 1e3, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default=str(ROOT / "trajectories" / "tunnel.yaml"))
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--distortion", type=float, nargs=5, default=WIDE_ANGLE)
    ap.add_argument("--quick", action="store_true", help="12 poses, one round: a check that it runs")
    args = ap.parse_args()
    if args.quick:
        args.frames, args.rounds = 12, 1
    cfg = load_config(args.trajectory, {"trajectory.frames": args.frames})
    var = build_variation(cfg, 0, args.trajectory)
    intr, cam = var.intrinsics, cfg.camera
    kw = {"max_range": cam.max_depth_m}  # the whole scene in one BVH: no culling rebuilds inside the clock
    poses = var.walk.world_from_camera
    table_ms, lens = once(lambda: Lens(intr, args.distortion))
    setup = {}
    labellers = {}
    for name, ln in (("pinhole", None), ("distorted", lens)):
        setup[name], labellers[name] = once(lambda ln=ln: Labeller(var.scene, intr, cfg.grid, lens=ln, **kw))
    rays = paired({n: lab.rays for n, lab in labellers.items()}, poses, args.rounds)
    label = paired({n: lab.cast for n, lab in labellers.items()}, poses, args.rounds)
    med = {k: {n: float(np.median(v[n])) for n in v} for k, v in (("rays", rays), ("label", label))}
    src_ms, src = once(lambda: lens.source)
    maps_ms, _ = once(lambda: lens.maps)
    image = np.random.default_rng(0).integers(0, 256, (src.height, src.width, 3), dtype=np.uint8)
    remap_ms = float(np.median([per_frame(lambda _: lens.remap(image), range(20)) for _ in range(args.rounds)]))
    rows = [[f"{intr.width}×{intr.height} {what}", f"{med[what]['pinhole']:.2f}", f"{med[what]['distorted']:.2f}",
             f"{med[what]['distorted'] / med[what]['pinhole']:.3f}"] for what in ("rays", "label")]
    body = table(["ms per frame", "pinhole", "distorted", "distorted / pinhole"], rows)
    body += (f"\n\nDistortion {args.distortion}, {args.frames} poses × {args.rounds} rounds taking turns pose by "
             "pose, medians of the calls; "
             f"load average {os.getloadavg()[0]:.1f} at the end. Once per camera: the undistortion table "
             f"{table_ms + setup['distorted'] - setup['pinhole']:.0f} ms more set-up than a pinhole Labeller's "
             f"({setup['pinhole']:.0f} ms); for RGB, the {src.width}×{src.height} source camera {src_ms:.0f} ms "
             f"and the remap maps {maps_ms:.0f} ms. Per RGB frame: cv2.remap {remap_ms:.2f} ms.")
    publish("lens", "### Distorted against pinhole rays (bundled walk, whole scene, medians per frame)", body)


if __name__ == "__main__":
    main()

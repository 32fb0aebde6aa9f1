"""How exact is the fidelity reference itself? Per-instance IoU of 1, 3 and 8
rays per pixel side against a 16×16 supersampled majority.

    python bench/reference_check.py [--trajectory trajectories/tunnel.yaml] [--poses 6]

bench/fidelity.py judges label variants against an 8×8 supersampled majority.
If the 8×8 reference is itself far from a finer one on small instances, a
per-instance mean IoU target near 1 measures the reference's own sampling
noise there, not the labels. 16×16 is 78.6 Mrays per 640×480 pose, so each
pose takes minutes on a few cores.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mine_o3d import build_variation  # noqa: E402
from mine_o3d.config import load_config  # noqa: E402
from mine_o3d.scene.build import FIRST_THING_ID  # noqa: E402
from mine_o3d.sensors.raycast import Labeller, majority  # noqa: E402

FINE = 16
PAIRS = [(1, FINE), (3, FINE), (8, FINE), (1, 8)]
MIN_AREA = 4


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default=str(ROOT / "trajectories" / "tunnel.yaml"))
    ap.add_argument("--poses", type=int, default=6)
    args = ap.parse_args()
    cfg = load_config(args.trajectory, {"outputs.rgb": False})
    var = build_variation(cfg, 0, args.trajectory)
    W, H = var.intrinsics.width, var.intrinsics.height
    idx = np.linspace(0, len(var.walk.times) - 1, args.poses).round().astype(int)
    labs = {s: Labeller(var.scene, var.intrinsics, (W * s, H * s)) for s in sorted({s for p in PAIRS for s in p})}
    iou = {p: [] for p in PAIRS}
    iou100 = {p: [] for p in PAIRS}
    for n, i in enumerate(idx):
        pose = var.walk.world_from_camera[i]
        maps = {s: majority(lab.cast(pose).instance, s)[0] for s, lab in labs.items()}
        for a, b in PAIRS:
            ref = maps[b]
            ids, areas = np.unique(ref, return_counts=True)
            for inst, area in zip(ids, areas):
                if inst < FIRST_THING_ID or area < MIN_AREA:
                    continue
                x, y = maps[a] == inst, ref == inst
                v = np.count_nonzero(x & y) / np.count_nonzero(x | y)
                iou[(a, b)].append(v)
                if area >= 100:
                    iou100[(a, b)].append(v)
        print(f"pose {n + 1}/{len(idx)}", flush=True)
    print(f"\n{args.poses} poses of {args.trajectory}, {W}×{H}; instances of ≥ {MIN_AREA} px in the finer map")
    print(f"{'variant':>12} | {'against':>8} | {'mean IoU':>8} | {'≥ 100 px':>8} | instances")
    for a, b in PAIRS:
        name = "1 ray/pixel" if a == 1 else f"{a}×{a} ss"
        print(f"{name:>12} | {b}×{b} ss | {np.mean(iou[(a, b)]):8.4f} | {np.mean(iou100[(a, b)]):8.4f} | "
              f"{len(iou[(a, b)])}")


if __name__ == "__main__":
    main()

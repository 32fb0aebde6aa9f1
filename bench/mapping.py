"""Mapping experiments on the bundled mapping walk → docs/mapping.md (+ the
README's picture) and the ``mapping`` block of docs/performance.md.

    python bench/mapping.py [--frames 200] [--quick]

Makes the first ``--frames`` frames of trajectories/mapping.yaml (labels and
depth, no RGB), then:

* fusion speed: frames/s of ``VoxelBlockGrid`` integration alone (depth already
  in memory, 640×480, 5 cm voxels), without and with colour and class votes;
* the same map under ground-truth poses, three drift rates, Open3D's RGB-D
  odometry (first 40 frames), and with ground-truth poses through each
  depth-sensor preset (made from the raycast depth, ``depth_gt/``), scored by
  ``mine_o3d.mapping.metrics`` (Tanks-and-Temples style, τ = 2 voxels), with
  the semantic map's accuracy and, for estimated poses, ATE and KITTI-style
  RPE over 1 m and 10 m of travel;
* the picture (docs/images/map.png) of the map under the smallest drift,
  rendered in this process (its only renderer).

``--quick`` (30 frames) checks that the bench runs end to end.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from report import ROOT, provenance, publish, table, update_section

from mine_o3d.config import parse_config
from mine_o3d.mapping.dataset import load_scene
from mine_o3d.mapping.fusion import Fusion
from mine_o3d.mapping.picture import write_picture
from mine_o3d.mapping.poses import Drift
from mine_o3d.mapping.run import MapOptions, map_scene
from mine_o3d.run.pipeline import run
from mine_o3d.sensors.depth import PRESETS


def fusion_speed(data, frames: list[int], load: list) -> list[list[str]]:
    """Integration frames/s (median of 3 rounds) without and with colour and votes; the load average after
    each round appended to ``load``."""
    depth = [data.depth(f) for f in frames]
    grey = np.full((data.height, data.width, 3), 128, np.uint8)
    cls = [data.classes(f) for f in frames]
    rows = []
    for label, colour, votes in (("depth only", False, False), ("depth + colour", True, False),
                                 ("depth + colour + class votes", True, True)):
        rates = []
        for _ in range(3):
            fu = Fusion(0.05, 10.0, colour)
            t0 = time.perf_counter()
            for i, f in enumerate(frames):
                fu.integrate(data.K, data.poses[f], depth[i], grey if colour else None, cls[i] if votes else None)
            rates.append(len(frames) / (time.perf_counter() - t0))
            load.append(os.getloadavg()[0])
        rows.append([label, f"{data.width}×{data.height}", "0.05", f"{np.median(rates):.1f}"])
    return rows


def rpe_cells(m: dict) -> list[str]:
    """'trans % / rot °/m' over 1 m and 10 m of travel ('–' with GT poses or a path too short)."""
    by_m = {r["delta_m"]: r for r in m.get("rpe_deltas", {}).get("metres", [])}
    return [f"{by_m[d]['trans_pct']:.2f} / {by_m[d]['rot_deg_per_m']:.3f}" if d in by_m else "–" for d in (1.0, 10.0)]


def experiments(data, quick: bool, load: list) -> tuple[list[list[str]], object]:
    runs = [("gt", "ideal", MapOptions(sensor="ideal"))]
    for k in (1, 3, 10):
        d = Drift(0.01 * k, 0.3 * k, seed=0)
        runs.append((f"noisy ({d.position_m_per_sqrt_s:g} m/√s, {d.heading_deg_per_sqrt_s:g}°/√s)", "ideal",
                     MapOptions(poses="noisy", drift=d, sensor="ideal")))
    runs.append(("odometry (first 40 frames)", "ideal", MapOptions(poses="odometry", frames=12 if quick else 40,
                                                                   sensor="ideal")))
    runs += [("gt", name, MapOptions(sensor=name)) for name in PRESETS if name != "ideal"]
    rows, shown = [], None
    for label, sensor, opts in runs:
        res = map_scene(data, opts)
        m = res.metrics
        if opts.poses == "noisy" and shown is None:
            shown = res
        ate = f"{m['ate_rmse_m']:.3f}" if "ate_rmse_m" in m else "–"
        rows.append([label, sensor, str(m["frames"]), f"{1000 * m['accuracy_m']['median']:.1f}",
                     f"{1000 * m['completeness_m']['median']:.1f}", f"{m['precision']:.3f}", f"{m['recall']:.3f}",
                     f"{m['fscore']:.3f}", f"{m.get('semantic_accuracy', 0):.3f}", ate, *rpe_cells(m),
                     f"{res.frames_per_s:.1f}"])
        print(rows[-1], flush=True)
        load.append(os.getloadavg()[0])
    return rows, shown


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    n = 30 if args.quick else args.frames
    cfg = yaml.safe_load((ROOT / "trajectories" / "mapping.yaml").read_text())
    cfg["trajectory"]["frames"] = n
    cfg["outputs"]["rgb"] = False
    tmp = Path(tempfile.mkdtemp(prefix="mine_o3d_bench_mapping_"))
    try:
        run(parse_config(cfg), tmp / "out")
        data = load_scene(tmp / "out", "scene_000")
        load = [os.getloadavg()[0]]
        speed = fusion_speed(data, list(range(min(n, 120))), load)
        publish("mapping", f"### TSDF fusion (`VoxelBlockGrid`, {min(n, 120)} frames of trajectories/mapping.yaml; "
                           f"load average {max(load):.1f} on {os.cpu_count()} cores)",
                table(["input", "image", "voxel, m", "frames/s"], speed))
        rows, noisy = experiments(data, args.quick, load)
        pic = ROOT / "docs" / "images" / "map.png"
        write_picture(pic, noisy.mesh, noisy.errors, noisy.metrics["tau_m"], data.poses[noisy.frames][:, :3, 3],
                      noisy.poses[:, :3, 3], noisy.metrics["coverage_per_class"], here=True)
        header = ["poses", "depth sensor", "frames", "accuracy median, mm", "completeness median, mm", "precision",
                  "recall", "F-score", "semantic accuracy", "ATE, m", "RPE 1 m, % / °/m", "RPE 10 m, % / °/m",
                  "fusion frames/s"]
        body = (f"{provenance()}, load average up to {max(load):.1f} during the runs\n\n{n} frames of "
                f"trajectories/mapping.yaml (20 fps, 640×480), 5 cm voxels, τ = 10 cm, fused up to 10 m. Fusion "
                "frames/s are the figures that depend on the machine and its load. The picture: the first noisy "
                "row's map.\n\n" + table(header, rows) + "\n\n![map](images/map.png)")
        update_section("mapping-experiments", body, ROOT / "docs" / "mapping.md")
        print(body)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

"""LiDAR mapping experiments on the bundled mapping walk → the ``lidar-mapping``
block of docs/mapping.md.

    python bench/lidar_map.py [--frames 80] [--quick]

Makes the first ``--frames`` frames of trajectories/mapping.yaml (its
32-channel LiDAR's sweeping scans, and the meshes), then maps the deskewed
scans (mine_o3d.mapping.lidar_map, 5 cm voxels, τ = 10 cm) under ground-truth
poses, under three drift rates with and without scan-to-map ICP and deskewing, and with ICP
from ground-truth poses; scored by mine_o3d.mapping.metrics. ``--quick`` (16
frames) checks that the bench runs end to end.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import yaml
from report import ROOT, provenance, table, update_section

from mine_o3d.config import parse_config
from mine_o3d.mapping.lidar_map import LidarMapOptions, load_lidar_scene, map_lidar
from mine_o3d.mapping.poses import Drift
from mine_o3d.run.pipeline import run


def experiments(data) -> list[list[str]]:
    runs = [("gt", LidarMapOptions()), ("gt", LidarMapOptions(deskew=False)), ("gt", LidarMapOptions(icp=True))]
    for k in (1, 3, 10):
        d = Drift(0.01 * k, 0.3 * k, seed=0)
        label = f"noisy ({d.position_m_per_sqrt_s:g} m/√s, {d.heading_deg_per_sqrt_s:g}°/√s)"
        runs += [(label, LidarMapOptions(poses="noisy", drift=d, icp=icp, deskew=deskew))
                 for icp in (False, True) for deskew in (True, False)]
    rows = []
    for label, opts in runs:
        t0 = time.perf_counter()
        m = map_lidar(data, opts).metrics
        seconds = time.perf_counter() - t0
        ate = f"{m['ate_rmse_m']:.3f}" if "ate_rmse_m" in m else "–"
        rows.append([label, "yes" if opts.icp else "no", "yes" if m.get("deskew") else "no", str(m["frames"]),
                     f"{1000 * m['accuracy_m']['median']:.1f}", f"{1000 * m['completeness_m']['median']:.1f}",
                     f"{m['precision']:.3f}", f"{m['recall']:.3f}", f"{m['fscore']:.3f}",
                     f"{m['semantic_accuracy']:.3f}", ate, f"{seconds:.1f}"])
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=80)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    n = 16 if args.quick else args.frames
    cfg = yaml.safe_load((ROOT / "trajectories" / "mapping.yaml").read_text())
    cfg["trajectory"]["frames"] = n
    cfg["outputs"] = {"rgb": False, "labels": False, "depth": False, "coco": False, "panoptic": False, "meshes": True}
    tmp = Path(tempfile.mkdtemp(prefix="mine_o3d_bench_lidar_map_"))
    try:
        run(parse_config(cfg), tmp / "out")
        data = load_lidar_scene(tmp / "out", "scene_000")
        rows = experiments(data)
        header = ["poses", "ICP", "deskew", "scans", "accuracy median, mm", "completeness median, mm", "precision",
                  "recall", "F-score", "semantic accuracy", "ATE, m", "seconds"]
        lidar = cfg["lidar"]
        body = (f"{provenance()}\n\n{n} frames of trajectories/mapping.yaml: {len(data.times)} scans of its "
                f"{lidar['preset']}-channel LiDAR (sweeping at {lidar.get('rate_hz', 10)} Hz; deskewed under the "
                "truth's motion, or the gyroscope's rotation and the prior's translation, where the deskew column says "
                "so), 5 cm "
                "voxels, τ = 10 cm; seconds: reading, registering, averaging and scoring, on a shared machine.\n\n"
                + table(header, rows))
        update_section("lidar-mapping", body, ROOT / "docs" / "mapping.md")
        print(body)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

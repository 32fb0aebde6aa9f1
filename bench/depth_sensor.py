"""Depth-sensor model speed on the bundled mapping walk → the ``depth-sensor``
block of docs/performance.md.

    python bench/depth_sensor.py [--frames 60] [--rounds 5] [--quick]

Two measures, in one run:

- ``sense`` alone (mine_o3d/sensors/depth.py) on ``--frames``/10 raycast
  640×480 depth maps of trajectories/mapping.yaml, each preset, median over
  ``--rounds`` rounds (ms per frame);
- the walk itself: the first ``--frames`` frames of mapping.yaml with labels
  and depth only (no RGB, no LiDAR, no meshes), once with its
  ``camera.depth_sensor`` (structured light) and once with the ideal sensor;
  the ``write_maps`` stage (every per-frame file: label and depth PNGs, and
  the sensor) per frame for both, and their difference: what the sensor costs
  a frame (its model and the extra ``depth_gt/`` PNG). ``--rounds`` // 2
  rounds alternate the two walks; medians.

The block records the load average (both runs under the same moment's load).
Target: at most 15 ms a 640×480 frame.
"""

from __future__ import annotations

import argparse
import copy
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from report import ROOT, publish, table

from mine_o3d import build_variation
from mine_o3d.config import parse_config
from mine_o3d.run.pipeline import run
from mine_o3d.sensors.depth import PRESETS, sense
from mine_o3d.sensors.raycast import Labeller


def walk_config(frames: int, sensor: bool) -> dict:
    data = yaml.safe_load((ROOT / "trajectories" / "mapping.yaml").read_text(encoding="utf-8"))
    data = copy.deepcopy(data)
    data["trajectory"]["frames"] = frames
    data["lidar"] = None
    data["outputs"] = {"rgb": False, "labels": True, "depth": True, "coco": False, "panoptic": False,
                       "meshes": False}
    if not sensor:
        data["camera"]["depth_sensor"] = {"model": "ideal"}
    return data


def sense_ms(frames: int, rounds: int) -> list[list[str]]:
    """ms per frame of ``sense`` for each preset on raycast depth maps of the walk."""
    cfg = parse_config(walk_config(max(frames, 2), True))
    var = build_variation(cfg, 0)
    lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m)
    k = var.intrinsics.scaled(*cfg.grid).matrix
    picks = np.linspace(0, len(var.walk.times) - 1, max(frames // 10, 2)).astype(int)
    depths = []
    for f in picks:
        d = lab.cast(var.walk.world_from_camera[f]).depth
        depths.append(np.where(np.isfinite(d) & (d <= cfg.camera.max_depth_m), d, 0.0).astype(np.float32))
    rows = []
    for name, model in PRESETS.items():
        if name == "ideal":
            continue
        times = []
        for r in range(rounds):
            t0 = time.perf_counter()
            for i, d in enumerate(depths):
                sense(model, d, k, np.random.default_rng((r, i)))
            times.append((time.perf_counter() - t0) / len(depths))
        rows.append([f"`sense`, {name}", f"{d.shape[1]}×{d.shape[0]}", f"{1e3 * float(np.median(times)):.1f}"])
        print(" | ".join(rows[-1]), flush=True)
    return rows


def walk_ms(frames: int, rounds: int) -> list[list[str]]:
    """write_maps ms per frame of the walk with and without its depth sensor, medians of ``rounds`` rounds that
    alternate the two (both under the same moment's load)."""
    out: dict[bool, list[float]] = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            for sensor in (True, False):
                s = run(parse_config(walk_config(frames, sensor)), Path(tmp) / f"r{r}s{int(sensor)}")
                out[sensor].append(1e3 * s.seconds["write_maps"] / frames)
    on, off = (float(np.median(out[k])) for k in (True, False))
    share = float(np.median(np.subtract(out[True], out[False])))
    rows = [[f"walk, write_maps stage, {frames} frames, structured light", "640×480", f"{on:.1f}"],
            [f"walk, write_maps stage, {frames} frames, ideal (no sensor)", "640×480", f"{off:.1f}"],
            ["walk: the sensor's share (median of the rounds' differences)", "640×480", f"{share:.1f}"]]
    for row in rows:
        print(" | ".join(row), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    frames, rounds = (10, 2) if args.quick else (args.frames, args.rounds)
    load = os.getloadavg()[0]
    rows = sense_ms(frames, rounds) + walk_ms(frames, max(rounds // 2, 1))
    load = max(load, os.getloadavg()[0])
    publish("depth-sensor", f"### Depth-sensor model (trajectories/mapping.yaml, labels and depth only; load average "
                            f"up to {load:.1f} on {os.cpu_count()} cores)",
            table(["measure", "depth map", "ms per frame"], rows))


if __name__ == "__main__":
    main()

"""Per-frame cost of rock with shape and of the domain randomisation on the bundled scene.

    python bench/rock.py [--trajectory trajectories/tunnel.yaml] [--frames 20] [--rounds 3]

Four versions of the trajectory, made in one process and timed in interleaved
rounds (each round loads each version into the one renderer and makes
--frames frames of the walk, culled as a run culls them): the smooth design
profile with today's looks (``tunnel.rock`` and ``randomise`` at their
defaults); the same rock mesh density with a flat surface (amplitude 1 µm:
the triangles without the shape); the trajectory's rock without
randomisation; and the trajectory as it is. Prints and writes (the ``rock``
block of docs/performance.md) triangles per metre of tunnel, the scene
build, and the median raycast and render milliseconds per frame.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from report import publish, table

from mine_o3d import build_variation
from mine_o3d.config import load_config
from mine_o3d.scene.randomise import cap_lamp_scale
from mine_o3d.sensors.raycast import Labeller
from mine_o3d.sensors.render import renderer_for


def versions(cfg) -> dict:
    """name → config: the four versions of ``cfg`` this bench compares."""
    tunnel = cfg.tunnel
    plain = cfg.model_copy(update={"tunnel": tunnel.model_copy(update={"rock": type(tunnel.rock)()}),
                                   "randomise": type(cfg.randomise)()})
    flat_rock = tunnel.rock.model_copy(update={"amplitude_m": 1e-6, "overbreak_m": 0.0,
                                               "floor": type(tunnel.rock.floor)()})
    flat = cfg.model_copy(update={"tunnel": tunnel.model_copy(update={"rock": flat_rock}),
                                  "randomise": type(cfg.randomise)()})
    rock = cfg.model_copy(update={"randomise": type(cfg.randomise)()})
    return {"smooth, today's looks": plain, "flat, rock's mesh": flat, "rock": rock, "rock + randomise": cfg}


def frames(cfg, var, lab, r, n: int) -> tuple[list[float], list[float]]:
    """Raycast and render seconds of the first n frames of the walk."""
    cast, draw = [], []
    far = 2.0 * cfg.camera.max_depth_m + 100.0
    for f in range(n):
        pose, station = var.walk.world_from_camera[f], float(var.walk.stations[f])
        t0 = time.perf_counter()
        lab.cast(pose, station=station)
        t1 = time.perf_counter()
        r.show_window(*lab.window)
        if cfg.randomise.per_frame:
            r.set_cap_lamp(cap_lamp_scale(cfg, 0, f))
        r.render(var.intrinsics, pose, far=far)
        t2 = time.perf_counter()
        cast.append(t1 - t0)
        draw.append(t2 - t1)
    return cast, draw


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    cfgs = versions(load_config(args.trajectory))
    built, times = {}, {name: ([], []) for name in cfgs}
    for name, cfg in cfgs.items():
        t0 = time.perf_counter()
        var = build_variation(cfg, 0, args.trajectory)
        built[name] = (var, time.perf_counter() - t0)
    for _ in range(args.rounds):
        for name, cfg in cfgs.items():
            var = built[name][0]
            lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m,
                           cull_segment=cfg.tunnel.cull_segment_m)
            r = renderer_for(cfg, var.scene, 0, plan=lab.cull)
            frames(cfg, var, lab, r, 2)  # shaders and the first window
            cast, draw = frames(cfg, var, lab, r, args.frames)
            times[name][0].extend(cast[1:])
            times[name][1].extend(draw[1:])
    rows = []
    for name, (var, build_s) in built.items():
        stuff = sum(len(o.mesh.triangles) for o in var.scene.objects if o.id <= 3)
        cast, draw = (1000 * np.median(t) for t in times[name])
        rows.append([name, f"{stuff / var.scene.samples.length:,.0f}", f"{stuff:,}", f"{build_s:.2f}",
                     f"{cast:.0f}", f"{draw:.0f}"])
        print(" | ".join(rows[-1]))
    load = os.getloadavg()[0]
    header = ["version", "tunnel triangles per metre", "tunnel triangles", "scene build s", "raycast ms/frame",
              "render ms/frame"]
    note = (f"Medians of {args.rounds} interleaved rounds of {args.frames} frames at "
            f"{var.intrinsics.width}×{var.intrinsics.height}, culled as a run culls; load average {load:.1f} at the "
            "end.")
    publish("rock", "### Rock with shape and randomisation (bundled scene)", table(header, rows) + "\n\n" + note)


if __name__ == "__main__":
    main()

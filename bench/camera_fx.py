"""RGB camera model speed on the bundled walk's rendered frames.

    python bench/camera_fx.py [--trajectory trajectories/tunnel.yaml] [--frames 8] [--rounds 5]

Renders ``--frames`` frames spread along the walk (with their raycast depth and
the walk's velocities), then times, in interleaved rounds, each effect of the
trajectory's ``camera.sensor`` / ``camera.haze`` alone (its keys only, the
others off) and all of them together, per 640×480 frame: wall time with
OpenCV's threads (the frame's time on this machine, as the walk runs it: the
target's measure), and CPU time with OpenCV on one thread
(``cv2.setNumThreads(1)``; the process's CPU seconds, the camera model's
second thread included: what the frame costs the cores when every core is
busy, e.g. with ``--workers``). The JPEG row is the file encoding at
``outputs.jpeg_quality`` beside the PNG encoding it replaces. Prints and writes
the ``camera-fx`` block of docs/performance.md.
"""

from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np
from report import publish, table

from mine_o3d import build_variation
from mine_o3d.config import load_config
from mine_o3d.config.models import HazeConfig, SensorConfig
from mine_o3d.core.seeds import STREAM_CAMERA, frame_rng
from mine_o3d.dataset.writers.png import encode_png
from mine_o3d.sensors.camera import CameraFx, Motion, blur_streaks
from mine_o3d.sensors.raycast import Labeller
from mine_o3d.sensors.render import renderer_for

# each effect alone: the sensor keys it reads (haze: the haze config)
EFFECTS = {
    "motion blur": ("exposure_s",),
    "dust haze": (),
    "exposure + vignetting": ("ev", "vignetting"),
    "gain + white balance": ("gain_db", "white_balance"),
    "shot + read noise": ("full_well_e", "read_noise_e"),
    "gamma": ("gamma",),
}


def cameras(cfg, intr) -> dict[str, CameraFx]:
    s, h = cfg.camera.sensor, cfg.camera.haze
    out = {}
    for name, keys in EFFECTS.items():
        sensor = SensorConfig(**{k: getattr(s, k) for k in keys})
        out[name] = CameraFx(sensor, h if name == "dust haze" else HazeConfig(), intr)
    out["all together"] = CameraFx(s, h, intr)
    return {k: v for k, v in out.items() if v.on}


def frames(cfg, var, n: int) -> list[tuple]:
    """(rendered rgb, depth, motion) of ``n`` frames spread along the walk."""
    scene, intr, traj = var.scene, var.intrinsics, var.walk
    r = renderer_for(cfg, scene)
    lab = Labeller(scene, intr, cfg.grid, max_range=cfg.camera.max_depth_m)
    out = []
    for f in np.linspace(0, len(traj.times) - 1, n).astype(int):
        pose = traj.world_from_camera[f]
        motion = None if traj.velocity is None else Motion.from_world(pose, traj.velocity[f],
                                                                      traj.angular_velocity[f])
        out.append((int(f), r.render(intr, pose), lab.cast(pose).depth, motion))
    return out


def time_all(cams: dict, shots: list, rounds: int, quality: int) -> tuple[dict, dict]:
    """Median ms per frame: {name: wall} with OpenCV's threads, {name: CPU} with OpenCV on one thread."""
    wall: dict[str, list] = {k: [] for k in [*cams, "JPEG file", "PNG file"]}
    cpu: dict[str, list] = {k: [] for k in wall}
    threads = cv2.getNumThreads()
    for _ in range(rounds):
        for one, store in ((False, wall), (True, cpu)):
            cv2.setNumThreads(1 if one else threads)
            clock = time.process_time if one else time.perf_counter
            for name, fx in cams.items():
                for f, rgb, depth, motion in shots:
                    t0 = clock()
                    fx.apply(rgb, depth, motion, frame_rng(0, 0, STREAM_CAMERA, f))
                    store[name].append(clock() - t0)
            out = [cams["all together"].apply(rgb, d, m, frame_rng(0, 0, STREAM_CAMERA, f)) for f, rgb, d, m in shots]
            for img in out:
                t0 = clock()
                cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
                store["JPEG file"].append(clock() - t0)
                t0 = clock()
                encode_png(img, 1)
                store["PNG file"].append(clock() - t0)
    cv2.setNumThreads(threads)
    return ({k: 1000 * float(np.median(v)) for k, v in wall.items()},
            {k: 1000 * float(np.median(v)) for k, v in cpu.items()})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=10)
    args = ap.parse_args()
    cfg = load_config(args.trajectory)
    var = build_variation(cfg, 0, args.trajectory)
    intr = var.intrinsics
    cams = cameras(cfg, intr)
    if "all together" not in cams:
        ap.error(f"{args.trajectory}: camera.sensor and camera.haze turn no effect on")
    shots = frames(cfg, var, args.frames)
    load0 = os.getloadavg()[0]
    wall, cpu = time_all(cams, shots, args.rounds, cfg.outputs.jpeg_quality or 90)
    load1 = os.getloadavg()[0]
    streaks = [float(np.max(np.hypot(*blur_streaks(d, intr, m, cfg.camera.sensor.exposure_s))))
               for _, _, d, m in shots if m is not None and cfg.camera.sensor.exposure_s > 0]
    s, h = cfg.camera.sensor, cfg.camera.haze
    rows = [[name, f"{cpu[name]:.1f}", f"{wall[name]:.1f}"] for name in wall]
    body = "\n".join([
        f"{intr.width}×{intr.height}, {len(shots)} rendered frames of the walk × {args.rounds} interleaved rounds, "
        f"median per frame; load average {load0:.1f} → {load1:.1f} on {os.cpu_count()} cores (wall times "
        "include other processes' share of the cores). Settings: "
        f"exposure {s.exposure_s * 1000:g} ms (longest streak {max(streaks, default=0):.1f} px), ev {s.ev:g}, "
        f"vignetting {s.vignetting:g}, white balance {s.white_balance}, gain {s.gain_db:g} dB, full well "
        f"{s.full_well_e:g} e⁻, read noise {s.read_noise_e:g} e⁻, gamma {s.gamma:g}, haze {h.density_per_m:g}/m "
        f"(airlight {h.airlight:g}), JPEG quality {cfg.outputs.jpeg_quality}. Target: all together ≤ 15 ms "
        "wall per frame.",
        "",
        table(["effect (alone: decode + it + encode)", "CPU ms, OpenCV on 1 thread", "wall ms, OpenCV threads"],
              rows),
    ])
    publish("camera-fx", "### RGB camera model (bundled walk)", body)


if __name__ == "__main__":
    main()

"""Throughput and scale: frames/s against tunnel length (with culling), speed-up
with 1 and 2 workers and RSS over a long run (labels only), and many scene
variations of a few frames each (labels only and RGB).

    python bench/scale.py lengths [--lengths 100,1000,10000] [--frames 150] [--quick]
    python bench/scale.py workers [--frames 400] [--quick]
    python bench/scale.py rss [--frames 10000] [--quick]
    python bench/scale.py variations [--variations 6] [--frames 10] [--rounds 2] [--quick]

Tunnels are generated: a gently winding, climbing centreline with control
points every 50 m and the bundled trajectory's equipment mix per 100 m. Each
subcommand prints its table and writes it to its own block of
docs/performance.md (``scale-lengths``, ``scale-workers``, ``scale-rss``,
``scale-variations``), so the long ones (the 10 km tunnel, the 10,000-frame
walk) can be run alone. ``variations`` runs the bundled trajectory itself with
``variations`` and ``trajectory.frames`` set (labels only with ``--workers 1``
and ``auto``, RGB with one process; with the staging builds kept for the
frames and, against it, built again), each run a fresh process, where each
variation's set-up (its scene, raycasting scene, looks and lights) is a large
share of the run. ``--quick``
runs a small version of each: 100 m and 1 km, 60 frames; 60 frames; 300
frames; 2 variations of 4 frames.
"""

from __future__ import annotations

import argparse
import copy
import os
import resource
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from report import fresh_json, publish, table  # noqa: E402

from mine_o3d.config import parse_config  # noqa: E402
from mine_o3d.run.pipeline import run  # noqa: E402
from mine_o3d.scene.build import build_scene  # noqa: E402


def tunnel_config(length_m: float, frames: int, fps: float = 1.5) -> dict:
    base = yaml.safe_load((ROOT / "trajectories" / "tunnel.yaml").read_text())
    cfg = copy.deepcopy(base)
    n = max(2, int(length_m // 50) + 1)
    x = np.linspace(0, length_m, n)
    pts = np.stack([x, 8.0 * np.sin(x / 90.0), 0.02 * x + 1.5 * np.sin(x / 140.0)], axis=1)
    cfg["tunnel"]["centreline"] = pts.round(3).tolist()
    per100 = length_m / 100.0
    for o in cfg["objects"]:
        o["count"] = max(1, int(round(o.get("count", 1) * per100)))
    cfg["outputs"] = {"rgb": False, "meshes": False}
    cfg["trajectory"]["frames"] = frames
    cfg["trajectory"]["fps"] = fps
    return cfg


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def frames_per_s(cfg_dict: dict, workers: int = 1) -> tuple[float, dict]:
    """Frames/s of the frame loop, less the one-off raycast set-up (scene cut
    into stretches) that it contains; BVH rebuilds as the walk advances count."""
    cfg = parse_config(cfg_dict)
    with tempfile.TemporaryDirectory() as tmp:
        s = run(cfg, Path(tmp) / "o", workers=workers)
    steady = s.seconds["frame_loop"] - (s.seconds.get("raycast_setup", 0.0) if workers == 1 else 0.0)
    return s.frames / steady, s.seconds


def cmd_lengths(args) -> None:
    rows = []
    for length in (float(v) for v in args.lengths.split(",")):
        c = tunnel_config(length, args.frames, fps=3.0)
        tris = sum(len(o.mesh.triangles) for o in build_scene(parse_config(c)).objects)
        fps, sec = frames_per_s(c)
        rows.append([f"{length:,.0f}", f"{tris:,}", f"{sec['scene']:.1f}", f"{sec.get('raycast_setup', 0):.1f}",
                     f"{fps:.1f}"])
        print(" | ".join(rows[-1]), flush=True)
    publish("scale-lengths", f"### Frames/s against tunnel length (labels only, culling on, {args.frames} frames)",
            table(["tunnel m", "triangles", "scene s", "raycast set-up s", "frames/s"], rows))


def cmd_workers(args) -> None:
    c = tunnel_config(args.frames * 0.4 + 20, args.frames, fps=3.0)
    one, _ = frames_per_s(c, 1)
    two, _ = frames_per_s(c, 2)
    row = [f"{one:.1f}", f"{two:.1f}", f"{two / one:.2f}×"]
    publish("scale-workers", f"### Speed-up with a second worker ({args.frames} frames, helper start-up included)",
            table(["1 worker f/s", "2 workers f/s", "speed-up"], [row]))


def cmd_rss(args) -> None:
    length = args.frames * 1.2 / 1.5 + 20  # 0.8 m per frame
    c = tunnel_config(length, args.frames)
    samples, stop = [], threading.Event()

    def sample():
        while not stop.is_set():
            samples.append((time.perf_counter(), rss_mb()))
            time.sleep(1.0)

    th = threading.Thread(target=sample, daemon=True)
    t0 = time.perf_counter()
    th.start()
    with tempfile.TemporaryDirectory() as tmp:
        s = run(parse_config(c), Path(tmp) / "o")
    stop.set()
    th.join()
    total = time.perf_counter() - t0
    rss = np.array([r for _, r in samples])
    q = [float(np.max(rss[: max(1, int(len(rss) * f))])) for f in (0.1, 0.5, 0.9, 1.0)]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    row = [f"{s.frames:,}", f"{length:,.0f}", f"{total:.0f}", f"{s.frames / s.seconds['frame_loop']:.1f}",
           " / ".join(f"{v:.0f}" for v in q), f"{peak:.0f}"]
    publish("scale-rss", "### Memory over a long walk (one process, COCO merge included)",
            table(["frames", "tunnel m", "run s", "frames/s in the loop", "RSS max by 10 % / 50 % / 90 % / 100 % of "
                                                                          "the run, MB",
                   "peak RSS MB"], [row]))


VARIATIONS_CHILD = """
import json, resource, sys, tempfile, time
from pathlib import Path
import yaml
from mine_o3d.config import parse_config
from mine_o3d.run import pipeline
cfg, workers, budget = yaml.safe_load(sys.argv[1]), sys.argv[2], sys.argv[3]
if budget != "default":
    pipeline.KEEP_BUILDS_BYTES = int(budget)
t0 = time.perf_counter()
with tempfile.TemporaryDirectory() as tmp:
    s = pipeline.run(parse_config(cfg), Path(tmp) / "o", workers=workers if workers == "auto" else int(workers))
print(json.dumps({"run_s": time.perf_counter() - t0, "seconds": s.seconds, "processes": s.processes,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _variations_once(cfg: dict, workers, budget) -> dict:
    """One run in a fresh interpreter (its own peak memory); its summary."""
    return fresh_json(VARIATIONS_CHILD, yaml.safe_dump(cfg), str(workers), str(budget))


def cmd_variations(args) -> None:
    base = yaml.safe_load((ROOT / "trajectories" / "tunnel.yaml").read_text())
    base["variations"], base["trajectory"]["frames"] = args.variations, args.frames
    rgb = "RGB (render.engine: raycast)"
    runs = [("labels only", False, 1, "default"), ("labels only", False, 1, 0),
            ("labels only", False, "auto", "default"), (rgb, True, 1, "default"), (rgb, True, 1, 0)]
    best: dict = {}
    for r in range(args.rounds):  # interleaved, each round in another order; the fastest of each kept
        for k in range(len(runs)):
            name, with_rgb, workers, budget = runs[(k + r) % len(runs)]
            c = copy.deepcopy(base)
            c["outputs"]["rgb"] = with_rgb
            got = _variations_once(c, workers, budget)
            key = (name, workers, budget)
            if key not in best or got["run_s"] < best[key]["run_s"]:
                best[key] = got
    rows, frames = [], args.variations * args.frames
    for name, _, workers, budget in runs:
        got = best[(name, workers, budget)]
        took, sec, processes = got["run_s"], got["seconds"], got["processes"]
        setup = sum(sec.get(k, 0.0) for k in ("scene", "raycast_setup", "render_setup"))
        kept = "none (built again)" if budget == 0 else "within the budget"
        rows.append([name, str(workers), kept, str(processes), f"{took:.1f}", f"{sec['scene']:.1f}",
                     f"{setup / args.variations:.2f}", f"{frames / (took - setup):.1f}" if processes == 1 else "–",
                     f"{frames / took:.2f}", f"{got['rss_mb']:.0f}"])
        print(" | ".join(rows[-1]), flush=True)
    publish("scale-variations",
            f"### Many variations of a few frames ({args.variations} × {args.frames} frames of "
            "trajectories/tunnel.yaml)",
            f"Each run a fresh process, the fastest of {args.rounds} interleaved round(s). Staging builds kept for "
            "the frames: within the budget (pipeline.KEEP_BUILDS_BYTES), or none beyond variation 0's (a budget of "
            "0: each variation built again for its frames). Set-up: a variation's scene build, raycasting scene "
            "(culling stretches, BVH) and, with RGB, looks, lights and the renderer's tables, summed over the "
            "processes; frames/s without it (one process): the frames over the run's seconds less those; peak RSS: "
            "the run's process (not its helpers).\n\n"
            + table(["outputs", "--workers", "builds kept", "processes", "run s", "scene builds s",
                     "set-up s per variation", "frames/s without set-up", "frames/s, whole run", "peak RSS MB"], rows))


QUICK = {"lengths": {"lengths": "100,1000", "frames": 60}, "workers": {"frames": 60}, "rss": {"frames": 300},
         "variations": {"variations": 2, "frames": 4, "rounds": 1}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("lengths")
    a.add_argument("--lengths", default="100,1000,10000", help="tunnel lengths in metres, comma-separated")
    a.add_argument("--frames", type=int, default=150)
    b = sub.add_parser("workers")
    b.add_argument("--frames", type=int, default=400)
    c = sub.add_parser("rss")
    c.add_argument("--frames", type=int, default=10000)
    d = sub.add_parser("variations")
    d.add_argument("--variations", type=int, default=6)
    d.add_argument("--frames", type=int, default=10)
    d.add_argument("--rounds", type=int, default=2)
    for s in (a, b, c, d):
        s.add_argument("--quick", action="store_true", help="a small version: a check that it runs")
    args = ap.parse_args()
    if args.quick:
        for k, v in QUICK[args.cmd].items():
            setattr(args, k, v)
    {"lengths": cmd_lengths, "workers": cmd_workers, "rss": cmd_rss, "variations": cmd_variations}[args.cmd](args)


if __name__ == "__main__":
    main()

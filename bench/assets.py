"""Asset files and placement at scale → the ``assets`` block of docs/performance.md.

    python bench/assets.py [--sizes 50000,500000,5000000] [--lengths 1000,2500,5000,10000] [--frames 20] [--quick]

* **Asset size**: one centrifugal pump made from a PLY sphere of N triangles
  (binary, written here): seconds to read and check it (``load_config``), to
  build the scene, and CPU milliseconds per frame of labels (raycast + maps,
  320×240, one thread) — the per-frame cost should stay flat beyond the BVH's log factor.
* **Placement**: a straight drive of L metres with one floor object, one
  ladder and one pipe per 10 m; seconds to place them all and seconds per
  object (flat = O(N): the spatial hash, not all pairs).
* **Bundled walk**: labels (no RGB) of ``trajectories/tunnel.yaml`` against the
  same walk without its asset files and clutter, ms per frame as the walk casts them
  (its view range and culling, one thread), the two alternating frame by frame: CPU
  time of this process, which a shared machine disturbs far less than the wall clock,
  and wall time (medians of rounds).
* **Whole walk**: the same two configs made into datasets of a short stretch with RGB,
  one process each (Open3D allows one renderer per process), interleaved: seconds for
  the run (scene, raycaster and renderer set-up, frames, files), wall and CPU of every
  thread, and ms per frame in the frame loop (set-up excluded) with its raycast (every
  core) and render shares.

``--quick`` runs 50 k / 500 k triangles, 1 and 2.5 km and a 5-frame whole walk: a check that it runs.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from report import publish, table  # noqa: E402

from mine_o3d import build_variation  # noqa: E402
from mine_o3d.config import load_config  # noqa: E402
from mine_o3d.sensors.raycast import Labeller  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GRID = (320, 240)


def sphere_ply(path: Path, triangles: int) -> int:
    import open3d as o3d

    res = max(4, int(round(np.sqrt(triangles / 4))))  # create_sphere makes about 4·res² triangles
    m = o3d.geometry.TriangleMesh.create_sphere(radius=0.5, resolution=res)
    o3d.io.write_triangle_mesh(str(path), m, write_ascii=False, write_vertex_normals=False)
    return len(m.triangles)


def label_ms(var, frames: int) -> float:
    """CPU ms per frame of ``Labeller.cast`` (one thread) on the walk's first ``frames`` poses."""
    lab = Labeller(var.scene, var.intrinsics, GRID, threads=1)
    poses = var.walk.world_from_camera[:frames]
    lab.cast(poses[0])  # the BVH is built on the first cast
    c0 = time.process_time()
    for p in poses:
        lab.cast(p)
    return 1000 * (time.process_time() - c0) / len(poses)


def base_dict(length: float) -> dict:
    return {"version": 1, "seed": 1, "camera": {"width": GRID[0], "height": GRID[1]},
            "tunnel": {"centreline": [[0, 0, 0], [length, 0, 0]], "cull_segment_m": None},
            "trajectory": {"frames": 30, "fps": 1.0}, "outputs": {"rgb": False}}


def asset_rows(sizes: list[int], tmp: Path) -> list[list[str]]:
    rows = []
    for n in sizes:
        got = sphere_ply(tmp / f"sphere_{n}.ply", n)
        cat = {"version": 1, "assets": [{"name": "big", "file": f"sphere_{n}.ply", "class": "centrifugal_pump",
                                         "size": [1.0, 1.0], "max_triangles": 50_000_000}]}
        (tmp / "cat.yaml").write_text(yaml.safe_dump(cat))
        d = base_dict(40.0)
        d["catalogues"] = ["cat.yaml"]
        d["objects"] = [{"class": "centrifugal_pump", "count": 1, "assets": {"big": 1},
                         "placement": {"station": [4, 6]}}]
        (tmp / "t.yaml").write_text(yaml.safe_dump(d))
        t0 = time.perf_counter()
        cfg = load_config(tmp / "t.yaml")
        t1 = time.perf_counter()
        var = build_variation(cfg)
        t2 = time.perf_counter()
        rows.append([f"{got:,}", f"{t1 - t0:.2f}", f"{t2 - t1:.2f}", f"{label_ms(var, 30):.1f}"])
        print(" | ".join(rows[-1]), flush=True)
    return rows


def placement_rows(lengths: list[float]) -> list[list[str]]:
    from mine_o3d.config import parse_config
    from mine_o3d.scene.build import build_scene

    rows = []
    for length in lengths:
        d = base_dict(length)
        per = int(length // 10)
        d["objects"] = [{"class": "pipe", "count": per // 4, "size": {"length": [15, 30]}},
                        {"class": "induction_motor", "count": per}, {"class": "ladder", "count": per}]
        cfg = parse_config(d)
        t0 = time.perf_counter()
        scene = build_scene(cfg)
        dt = time.perf_counter() - t0
        n = len(scene.objects) - 3
        rows.append([f"{length / 1000:g} km", f"{n}", f"{dt:.2f}", f"{1000 * dt / n:.2f}"])
        print(" | ".join(rows[-1]), flush=True)
    return rows


def walk_configs() -> dict[str, dict]:
    """The bundled walk and the same walk without its asset files, its added class and its clutter."""
    data = yaml.safe_load((ROOT / "trajectories" / "tunnel.yaml").read_text())
    plain = copy.deepcopy(data)
    plain.pop("clutter")
    plain.pop("classes")
    plain["objects"] = [{k: v for k, v in o.items() if k != "assets"} for o in plain["objects"]
                        if o["class"] != "transformer"]
    return {"without asset files and clutter": plain, "trajectories/tunnel.yaml": data}


def walk_rows(frames: int, rounds: int = 5) -> list[list[str]]:
    """Labels of the bundled walk with and without its asset files and clutter, as the walk casts them (view
    range, culling window; one thread). The two alternate frame by frame, so that on a shared machine both are
    measured under the same load; CPU and wall ms per frame, medians of ``rounds`` passes over the frames."""
    from mine_o3d.config import parse_config

    built = []
    for name, d in walk_configs().items():
        d = copy.deepcopy(d)
        d["outputs"]["rgb"] = False
        t0 = time.perf_counter()
        cfg = parse_config(d)
        var = build_variation(cfg)
        build = time.perf_counter() - t0
        lab = Labeller(var.scene, var.intrinsics, GRID, max_range=cfg.camera.max_depth_m,
                       cull_segment=cfg.tunnel.cull_segment_m, threads=1)
        built.append((name, var, lab, build, np.zeros((rounds, 2))))
    n = min(frames, *(len(b[1].walk.stations) for b in built))
    for _name, var, lab, _build, _ms in built:
        lab.cast(var.walk.world_from_camera[0], float(var.walk.stations[0]))  # the BVH is built on the first cast
    for r in range(rounds):
        for f in range(n):
            for _name, var, lab, _build, ms in built:
                c0, t0 = time.process_time(), time.perf_counter()
                lab.cast(var.walk.world_from_camera[f], float(var.walk.stations[f]))
                t1, c1 = time.perf_counter(), time.process_time()
                ms[r] += (1000 * (c1 - c0) / n, 1000 * (t1 - t0) / n)
    rows = []
    for name, var, _lab, build, ms in built:
        tris = sum(len(o.mesh.triangles) for o in var.scene.objects)
        cpu, wall = np.median(ms, axis=0)
        rows.append([name, f"{len(var.scene.objects)}", f"{tris:,}", f"{build:.2f}", f"{cpu:.1f}", f"{wall:.1f}"])
        print(" | ".join(rows[-1]), flush=True)
    ratio = np.median(built[1][4], axis=0) / np.median(built[0][4], axis=0)
    rows.append(["ratio", "", "", "", f"{ratio[0]:.2f}", f"{ratio[1]:.2f}"])
    print(" | ".join(rows[-1]), flush=True)
    return rows


def one_walk(name: str, frames: int) -> dict:
    """A dataset of the first ``frames`` frames of one of :func:`walk_configs`, with RGB, one process:
    the run's wall seconds and its stage timings."""
    from mine_o3d.config import parse_config
    from mine_o3d.run.pipeline import run

    d = copy.deepcopy(walk_configs()[name])
    d["trajectory"]["frames"], d["outputs"]["rgb"] = frames, True
    cfg = parse_config(d)
    with tempfile.TemporaryDirectory() as tmp:
        c0, t0 = time.process_time(), time.perf_counter()
        summary = run(cfg, Path(tmp) / "out", workers=1)  # with RGB: frames made in this process
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return dict(summary.seconds, run=wall, run_cpu=cpu)


def whole_walk_rows(frames: int, rounds: int) -> list[list[str]]:
    """:func:`one_walk` of both configs in fresh processes, rounds interleaved (medians)."""
    got: dict[str, list[dict]] = {name: [] for name in walk_configs()}
    for _ in range(rounds):
        for name in got:
            out = subprocess.run([sys.executable, __file__, "--one-walk", name, "--frames", str(frames)],
                                 check=True, capture_output=True, text=True).stdout
            got[name].append(json.loads(out.strip().splitlines()[-1]))
    rows, per, keys = [], [], ("frame", "raycast", "render")
    for name, runs in got.items():
        for r in runs:  # the frame loop without the raycaster's and renderer's set-up
            r["frame"] = r["frame_loop"] - r.get("raycast_setup", 0.0) - r.get("render_setup", 0.0)
        med = {k: float(np.median([r.get(k, 0.0) for r in runs])) for k in ("run", "run_cpu", *keys)}
        per.append(med)
        rows.append([name, f"{med['run']:.1f}", f"{med['run_cpu']:.1f}"] + [f"{1000 * med[k] / frames:.0f}"
                                                                           for k in keys])
        print(" | ".join(rows[-1]), flush=True)
    rows.append(["ratio", f"{per[1]['run'] / per[0]['run']:.2f}", f"{per[1]['run_cpu'] / per[0]['run_cpu']:.2f}"]
                + [f"{per[1][k] / per[0][k]:.2f}" for k in keys])
    print(" | ".join(rows[-1]), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="50000,500000,5000000")
    ap.add_argument("--lengths", default="1000,2500,5000,10000")
    ap.add_argument("--quick", action="store_true", help="small sizes and lengths: a check that it runs")
    ap.add_argument("--one-walk", help=argparse.SUPPRESS)  # a child process of the whole-walk rows
    ap.add_argument("--frames", type=int, default=20, help="frames of the whole walk (with RGB)")
    args = ap.parse_args()
    if args.one_walk:
        print(json.dumps(one_walk(args.one_walk, args.frames)))
        return
    load0 = os.getloadavg()[0]
    sizes = [50_000, 500_000] if args.quick else [int(s) for s in args.sizes.split(",")]
    lengths = [1000.0, 2500.0] if args.quick else [float(s) for s in args.lengths.split(",")]
    rounds = 2 if args.quick else 5
    with tempfile.TemporaryDirectory() as tmp:
        a = asset_rows(sizes, Path(tmp))
    p = placement_rows(lengths)
    w = walk_rows(30 if args.quick else 100, rounds)
    frames = 5 if args.quick else args.frames
    ww = whole_walk_rows(frames, 1 if args.quick else 3)
    how = "1 run" if args.quick else "median of 3 interleaved runs"
    load = f"Load average (1 min) {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end."
    body = "\n\n".join([
        load,
        table(["asset triangles", "read + check s", "scene build s",
               f"labels CPU ms/frame ({GRID[0]}×{GRID[1]}, 1 thread)"], a),
        table(["drive", "objects", "placement s", "ms per object"], p),
        table(["bundled walk, labels only", "objects", "triangles", "scene build s",
               f"labels CPU ms/frame ({GRID[0]}×{GRID[1]}, 1 thread, median of {rounds} rounds)",
               "labels wall ms/frame"], w),
        table([f"whole walk, {frames} frames with RGB ({how})",
               "run s", "run CPU s (every thread)", "ms/frame (set-up excluded)", "of which raycast",
               "of which render"], ww),
    ])
    publish("assets", "### Asset files and placement at scale", body)


if __name__ == "__main__":
    main()

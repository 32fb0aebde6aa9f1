"""Asset files and placement at scale → the ``assets`` block of docs/performance.md.

    python bench/assets.py [--sizes 50000,500000,5000000] [--lengths 1000,2500,5000,10000] [--quick]

* **Asset size**: one centrifugal pump made from a PLY sphere of N triangles
  (binary, written here): seconds to read and check it (``load_config``), to
  build the scene, and milliseconds per frame of labels (raycast + maps, 320×240,
  one thread) — the per-frame cost should stay flat beyond the BVH's log factor.
* **Placement**: a straight drive of L metres with one floor object, one
  ladder and one pipe per 10 m; seconds to place them all and seconds per
  object (flat = O(N): the spatial hash, not all pairs).
* **Bundled walk**: labels (no RGB) of ``trajectories/tunnel.yaml`` against the
  same walk without its asset files and clutter, ms per frame (rounds interleaved,
  medians: the RGB render, the larger share of ``make walk``, is not measured here).

``--quick`` runs 50 k / 500 k triangles, 1 and 2.5 km: a check that it runs.
"""

from __future__ import annotations

import argparse
import copy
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
from mine_o3d.label import Labeller  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GRID = (320, 240)


def sphere_ply(path: Path, triangles: int) -> int:
    import open3d as o3d

    res = max(4, int(round(np.sqrt(triangles / 4))))  # create_sphere makes about 4·res² triangles
    m = o3d.geometry.TriangleMesh.create_sphere(radius=0.5, resolution=res)
    o3d.io.write_triangle_mesh(str(path), m, write_ascii=False, write_vertex_normals=False)
    return len(m.triangles)


def label_ms(var, cfg, frames: int) -> float:
    lab = Labeller(var.scene, var.intrinsics, GRID, threads=1)
    poses = var.walk.world_from_camera[:frames]
    lab.cast(poses[0])  # the BVH is built on the first cast
    t0 = time.perf_counter()
    for p in poses:
        lab.cast(p)
    return 1000 * (time.perf_counter() - t0) / len(poses)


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
        rows.append([f"{got:,}", f"{t1 - t0:.2f}", f"{t2 - t1:.2f}", f"{label_ms(var, cfg, 30):.1f}"])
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


def walk_rows(frames: int, rounds: int = 5) -> list[list[str]]:
    """Labels of the bundled walk with and without its asset files and clutter, rounds interleaved (medians):
    on a shared machine the two are measured under the same load."""
    from mine_o3d.config import parse_config

    data = yaml.safe_load((ROOT / "trajectories" / "tunnel.yaml").read_text())
    plain = copy.deepcopy(data)
    plain.pop("clutter")
    plain.pop("classes")
    plain["objects"] = [{k: v for k, v in o.items() if k != "assets"} for o in plain["objects"]
                        if o["class"] != "transformer"]
    built = []
    for name, d in (("without asset files and clutter", plain), ("trajectories/tunnel.yaml", data)):
        d = copy.deepcopy(d)
        d["outputs"]["rgb"] = False
        t0 = time.perf_counter()
        cfg = parse_config(d)
        var = build_variation(cfg)
        built.append((name, cfg, var, time.perf_counter() - t0, []))
    for _ in range(rounds):
        for _name, cfg, var, _build, ms in built:
            ms.append(label_ms(var, cfg, frames))
    rows = []
    for name, _cfg, var, build, ms in built:
        tris = sum(len(o.mesh.triangles) for o in var.scene.objects)
        rows.append([name, f"{len(var.scene.objects)}", f"{tris:,}", f"{build:.2f}", f"{np.median(ms):.1f}"])
        print(" | ".join(rows[-1]), flush=True)
    ratio = np.median(built[1][4]) / np.median(built[0][4])
    rows.append(["ratio", "", "", "", f"{ratio:.2f}"])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="50000,500000,5000000")
    ap.add_argument("--lengths", default="1000,2500,5000,10000")
    ap.add_argument("--quick", action="store_true", help="small sizes and lengths: a check that it runs")
    args = ap.parse_args()
    sizes = [50_000, 500_000] if args.quick else [int(s) for s in args.sizes.split(",")]
    lengths = [1000.0, 2500.0] if args.quick else [float(s) for s in args.lengths.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        a = asset_rows(sizes, Path(tmp))
    p = placement_rows(lengths)
    w = walk_rows(30, 2) if args.quick else walk_rows(100)
    body = "\n\n".join([
        table(["asset triangles", "read + check s", "scene build s",
               f"labels ms/frame ({GRID[0]}×{GRID[1]}, 1 thread)"], a),
        table(["drive", "objects", "placement s", "ms per object"], p),
        table(["bundled walk", "objects", "triangles", "scene build s",
               f"labels ms/frame (median of {5 if not args.quick else 2} interleaved rounds)"], w),
    ])
    publish("assets", "### Asset files and placement at scale", body)


if __name__ == "__main__":
    main()

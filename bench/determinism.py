"""Byte-identity stress: the same poses cast again and again, on other thread
counts, in other orders and with other raycasting windows, compared bit for bit.

    python bench/determinism.py [--frames 24] [--rounds 2] [--out docs/determinism.md]

Cases (each row counts what differs from a reference, so 0 is the goal):
- walk: a k-frame walk against the first k frames of a longer one (poses);
- threads: one raycasting scene per round, built and cast on 1, 2 and every
  thread, rays in order and shuffled (geometry id, triangle id, t_hit);
- order: the culled raycaster making the walk forwards, backwards, interleaved
  and shuffled on 1 and 2 threads, against each frame cast alone (instance ids,
  depth, normals), and, for contrast, with the window rule of before (kept
  while it held the view);
- window: the same frames culled by other stretch lengths and not culled
  (instance ids): where surfaces coincide, the label is the BVH's pick.
Scenes: TINY with a piece of every clutter kind, and the same with a twin floor
(tests/helpers.py: every floor pixel an exact tie). 64×48, 3 m view range.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import open3d as o3d

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from report import publish, table  # noqa: E402

from mine_o3d import build_variation  # noqa: E402
from mine_o3d.config import load_config, parse_config  # noqa: E402
from mine_o3d.core.seeds import STREAM_TRAJECTORY  # noqa: E402
from mine_o3d.scene.trajectory import HeadNoise, walk  # noqa: E402
from mine_o3d.sensors.raycast import Labeller  # noqa: E402
from tests.helpers import twin_floor_walk, with_twin_floor  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CLUTTER = ("rails", "cables", "duct", "rock_bolts", "grate")


def walk_case(path: Path, short: int) -> str:
    """Largest |Δ| between the first ``short`` poses of the config's walk and a ``short``-frame walk."""
    cfg = load_config(path)
    scene = build_variation(cfg).scene
    poses = [walk(cfg.trajectory, scene.samples, scene.profile, HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY), frames=n)
             .world_from_camera for n in (short, cfg.trajectory.frames)]
    return f"{float(np.abs(poses[0] - poses[1][:short]).max()):.1e}"


def raw_cast(lab: Labeller, rays: np.ndarray, build_threads: int, threads: int) -> np.ndarray:
    """(n, 3) uint32 geometry id, triangle id and t_hit bits of ``rays`` on a fresh scene of all objects."""
    rs = o3d.t.geometry.RaycastingScene(nthreads=build_threads)
    for verts, tris in zip(lab._verts, lab._tris):
        rs.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris))
    ans = rs.cast_rays(o3d.core.Tensor(rays), nthreads=threads)
    return np.stack([ans["geometry_ids"].numpy(), ans["primitive_ids"].numpy(),
                     ans["t_hit"].numpy().view(np.uint32)], axis=1)


def threads_case(cfg, var, scene, rounds: int) -> str:
    lab = Labeller(scene, var.intrinsics, cfg.grid)
    rays = np.concatenate([lab.rays(p).numpy() for p in var.walk.world_from_camera])
    ref = raw_cast(lab, rays, 1, 1)
    perm = np.random.default_rng(0).permutation(len(rays))
    inverse = np.argsort(perm)
    differ, casts = 0, 0
    for _ in range(rounds):
        for build in (1, 2, 0):
            for threads in (1, 2, 0):
                differ += int((raw_cast(lab, rays, build, threads) != ref).any(axis=1).sum())
                differ += int((raw_cast(lab, rays[perm], build, threads)[inverse] != ref).any(axis=1).sum())
                casts += 2
    return f"{differ} of {casts} × {len(rays):,} rays"


class KeptWindow(Labeller):
    """The raycaster with the window rule mine_o3d had before windows were a function of the pose: keep the
    last window while it holds what the camera sees, else build the needed one with a stretch of slack each
    way. Here only to show what that rule did."""

    def _ensure_window(self, world_from_camera, station):
        lo, hi = self.cull.window(world_from_camera[:3, 3], station)
        if self.window is None or not (self.window[0] <= lo and hi <= self.window[1]):
            self.window = (max(lo - 1, 0), min(hi + 1, self.cull.n - 1))
            self._build(*self.cull.select(*self.window))
            self.rebuilds += 1


def culled(cfg, var, scene, threads: int = 1, length: float | None = None, kind=Labeller) -> Labeller:
    cull = cfg.tunnel.cull_segment_m if length is None else length
    return kind(scene, var.intrinsics, cfg.grid, normals=True, max_range=cfg.camera.max_depth_m,
                    cull_segment=cull if cull > 0 else None, threads=threads)


def frame_bytes(lab: Labeller, var, f: int) -> tuple[bytes, bytes, bytes]:
    out = lab.cast(var.walk.world_from_camera[f], station=float(var.walk.stations[f]))
    return out.instance.tobytes(), out.depth.tobytes(), out.normals.tobytes()


def order_case(cfg, var, scene, rounds: int, kind=Labeller) -> str:
    n = len(var.walk.times)
    alone = [frame_bytes(culled(cfg, var, scene, kind=kind), var, f) for f in range(n)]
    orders = [range(n), range(n - 1, -1, -1), [*range(1, n, 2), *range(0, n, 2)]]
    orders += [np.random.default_rng(r).permutation(n) for r in range(rounds)]
    differ, made, rebuilds = 0, 0, 0
    for threads in (1, 2):
        for order in orders:
            lab = culled(cfg, var, scene, threads, kind=kind)
            differ += sum(frame_bytes(lab, var, int(f)) != alone[int(f)] for f in order)
            made, rebuilds = made + n, rebuilds + lab.rebuilds
    return f"{differ} of {made} frames ({rebuilds / (2 * len(orders)):.1f} scene builds per walk)"


def window_case(cfg, var, scene) -> str:
    n, c = len(var.walk.times), cfg.tunnel.cull_segment_m
    maps = {length: [np.frombuffer(frame_bytes(culled(cfg, var, scene, length=length), var, f)[0], np.uint16)
                     for f in range(n)] for length in (c, 2 * c, 0.0)}
    ref = maps[c]
    parts = []
    for length in (2 * c, 0.0):
        px = sum(int((a != b).sum()) for a, b in zip(maps[length], ref))
        parts.append(f"{'no culling' if length == 0 else f'{length:g} m'}: {px} px")
    return f"against {c:g} m stretches: " + "; ".join(parts) + f" (of {n * ref[0].size:,})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "docs" / "determinism.md"))
    args = ap.parse_args()
    rows = []

    def row(case: str, checked: str, fn) -> None:
        t0 = time.perf_counter()
        got = fn()
        rows.append([case, checked, got, f"{time.perf_counter() - t0:.1f}"])
        print(" | ".join(rows[-1]), flush=True)

    row("walk: bundled tunnel, 2 frames against its full walk", "largest pose difference",
        lambda: walk_case(ROOT / "trajectories" / "tunnel.yaml", 2))
    c = twin_floor_walk(args.frames)
    c["clutter"] = [{"kind": k, "count": 1} for k in CLUTTER]
    cfg = parse_config(c)
    var = build_variation(cfg)
    for name, scene in (("TINY + clutter", var.scene), ("TINY + clutter + twin floor", with_twin_floor(var.scene))):
        row(f"threads: {name}", "rays differing (build and cast on 1, 2, all threads; shuffled)",
            lambda scene=scene: threads_case(cfg, var, scene, args.rounds))
        row(f"order: {name}", "frames differing from the frame cast alone",
            lambda scene=scene: order_case(cfg, var, scene, args.rounds))
        row(f"window: {name}", "instance pixels differing",
            lambda scene=scene: window_case(cfg, var, scene))
    row("order: TINY + clutter + twin floor, the window kept while it holds the view (the earlier rule)",
        "frames differing from the frame cast alone",
        lambda: order_case(cfg, var, with_twin_floor(var.scene), args.rounds, kind=KeptWindow))
    body = table(["case", "checked", "measured", "seconds"], rows)
    body += f"\n\nLoad average while measuring: {os.getloadavg()[0]:.1f}."
    publish("determinism", "### Bit-for-bit repeatability", body, Path(args.out))


if __name__ == "__main__":
    main()

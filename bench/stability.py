"""Numerical stability report: regenerate docs/stability.md.

    python bench/stability.py [--out docs/stability.md]

Every row is measured by this script: the case, the quantity checked, the
worst error found and the run time. The same cases (the scenes, poses and
centrelines of tests/helpers.py) are asserted with thresholds in
tests/test_stability.py.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mine_o3d.core.errors import GeometryError  # noqa: E402
from mine_o3d.core.geometry import Centreline  # noqa: E402
from mine_o3d.core.types import Intrinsics  # noqa: E402
from mine_o3d.dataset.writers.images import encode_depth  # noqa: E402
from mine_o3d.scene.trajectory import HeadNoise, head_angles, oscillator_transition  # noqa: E402
from mine_o3d.scene.tunnel import Profile, check_bends  # noqa: E402
from mine_o3d.sensors.raycast import Labeller  # noqa: E402
from tests.helpers import (  # noqa: E402
    CENTRELINES,
    HAIRPIN,
    box_scene,
    frame_orthonormality_error,
    looking_along_x,
    wall_scene,
)

rows: list[tuple[str, str, str, float]] = []


def timed(case: str, quantity: str, fn) -> None:
    t0 = time.perf_counter()
    worst = fn()
    rows.append((case, quantity, worst, time.perf_counter() - t0))
    print(f"{case}: {quantity} = {worst}")


def head_cases() -> None:
    def sweep():
        worst_rho, worst_amp, worst_var = 0.0, 0.0, 0.0
        for omega_dt in (1e-3, 1e-1, 1.0, 10.0, 1e3):
            for zeta in (0.05, 0.7, 20.0):
                for fps in (0.1, 30.0, 240.0):
                    dt = 1 / fps
                    phi, _ = oscillator_transition(omega_dt / dt, zeta, dt, 0.05)
                    worst_rho = max(worst_rho, float(np.max(np.abs(np.linalg.eigvals(phi)))))
                    x = head_angles(HeadNoise(1), 20000, dt, np.array([0.05]), omega_dt / dt, zeta)[:, 0]
                    worst_amp = max(worst_amp, float(np.abs(x).max() / 0.05))
                    if omega_dt >= 0.5:
                        worst_var = max(worst_var, abs(float(np.var(x)) / 0.05**2 - 1))
        return (f"spectral radius ≤ {worst_rho:.6f}; max |θ|/σ {worst_amp:.2f}; "
                f"variance error {100 * worst_var:.1f} % (ωΔt ≥ 0.5)")

    timed("head motion: ωΔt 1e-3…1e3, ζ 0.05…20, 0.1…240 fps (45 settings × 20k steps)",
          "stability, amplitude, stationary variance", sweep)


def centreline_cases() -> None:
    for name, pts in CENTRELINES.items():
        def measure(pts=pts, name=name):
            c = Centreline(np.array(pts, dtype=np.float64))
            s = c.sample(1.0 if name == "ten_km" else 0.25)
            ortho = frame_orthonormality_error(s)
            unit = float(np.abs(np.linalg.norm(s.tangent, axis=1) - 1).max())
            flip = float(np.min(np.sum(s.normal[1:] * s.normal[:-1], axis=1)))
            nan = int(np.isnan(s.position).sum() + np.isnan(s.normal).sum())
            return (f"frame error {ortho:.1e}; tangent norm error {unit:.1e}; min neighbour N·N {flip:.4f}; "
                    f"NaN {nan}; {len(s.s)} samples, {c.length:.1f} m")
        timed(f"centreline: {name.replace('_', ' ')}", "orthonormal frames, no flips, no NaN", measure)

    def hairpin():
        c = Centreline(np.array(HAIRPIN, dtype=float))
        try:
            check_bends(c.sample(0.25), Profile("arched", 5.0, 4.5, 3.0, 16), c)
        except GeometryError as err:
            return f"refused: “{str(err)[:110]}…”"
        return "NOT refused"

    timed("centreline: 180° hairpin, radius ≈ half-width", "clear error naming the control point", hairpin)


def far_cases() -> None:
    intr = Intrinsics.from_hfov(320, 240, 90.0)
    ref = Labeller(box_scene(), intr, (320, 240)).cast(looking_along_x())
    for mag in (1e3, 1e5, 1e6, 7e6):
        shift = np.array([0.4312345 * mag, mag, 1.7e-4 * mag]) + np.array([0.123456, 0.654321, 0.111111])
        for local in (True, False):
            def measure(shift=shift, local=local):
                lab = Labeller(box_scene(shift, local_frame=local), intr, (320, 240)).cast(looking_along_x(shift))
                hit = np.isfinite(ref.depth) & np.isfinite(lab.depth)
                error = np.abs(lab.depth[hit] - ref.depth[hit]).max()
                return f"{int((lab.instance != ref.instance).sum())} id pixels differ; max depth error {error:.1e} m"
            frame = "local frame (ours)" if local else "world frame (naïve)"
            timed(f"far from origin: |shift| {np.linalg.norm(shift):.1e} m, {frame}",
                  "instance map and depth vs. at the origin", measure)


def camera_cases() -> None:
    wall = wall_scene()

    for hfov in (5.0, 170.0):
        def fov(hfov=hfov):
            lab = Labeller(wall, Intrinsics.from_hfov(640, 480, hfov), (640, 480)).cast(looking_along_x())
            return f"max |z − 5 m| {np.abs(lab.depth - 5).max():.1e} m; misses {int((lab.instance == 0).sum())}"
        timed(f"camera: hfov {hfov:g}° at 640×480", "z-depth of a fronto-parallel wall", fov)
    for grid in ((1, 1), (4096, 4096)):
        def big(grid=grid):
            lab = Labeller(wall, Intrinsics.from_hfov(640, 480, 90.0), grid)
            out = lab.cast(looking_along_x())
            bands = -(-grid[1] // lab.band_rows)
            return (f"{bands} band(s) of ≤ {lab.band_rows * grid[0]} rays; "
                    f"max |z − 5 m| {np.abs(out.depth - 5).max():.1e} m; NaN {int(np.isnan(out.depth).sum())}")
        timed(f"camera: grid {grid[0]}×{grid[1]}", "bounded memory, exact depth", big)

    def near():
        d = Labeller(wall, Intrinsics.from_hfov(64, 48, 90.0), (64, 48)).cast(looking_along_x((4.99, 0, 0))).depth
        png = int(encode_depth(d, 1000, 60).max())
        return f"max |z − 0.01 m| {np.abs(d - 0.01).max():.1e} m; PNG value {png} (= 10 mm)"

    timed("camera: 1 cm from a wall", "depth seen (the raycaster has no near plane; the renderer's is 1 mm)", near)

    def graze():
        lab = Labeller(wall, Intrinsics.from_hfov(64, 48, 120.0), (64, 48)).cast(looking_along_x((0, 200, 0)))
        hits, misses = int((lab.instance > 0).sum()), int((lab.instance == 0).sum())
        return f"NaN {int(np.isnan(lab.depth).sum())}; hits {hits}, misses {misses} (inf)"

    timed("camera: grazing rays along a wall face", "no NaN, hit or clean miss", graze)

    def beyond():
        q = encode_depth(np.array([[59.9995, 60.0005, 1e6, np.inf]], np.float32), 1000, 60.0)
        return f"values {q.tolist()[0]} (beyond max_depth_m → 0; max_depth_m × scale > 65535 is refused at load)"

    timed("depth: beyond the 16-bit range", "no wrap-around", beyond)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "stability.md"))
    args = ap.parse_args()
    head_cases()
    centreline_cases()
    far_cases()
    camera_cases()
    lines = [
        "# Numerical stability",
        "",
        "Generated by `python bench/stability.py`; every figure below comes from that run. The same",
        "cases are asserted with thresholds in `tests/test_stability.py` (hypothesis covers the",
        "spline and head-motion parameter spaces in `tests/test_geometry.py` and there).",
        "",
        "| case | checked | worst measured | seconds |",
        "|---|---|---|---|",
    ]
    lines += [f"| {c} | {q} | {w} | {t:.2f} |" for c, q, w, t in rows]
    lines += [
        "",
        "Behaviour by design: head motion uses the exact discretisation of the damped oscillator, so no",
        "setting can blow up; control points closer than 1 mm are merged; an exact reversal or a bend",
        "tighter than the profile is refused with the control point named; geometry goes to Open3D",
        "(float32) relative to a float64 local origin; grids over 1 Mray are cast in row bands;",
        "depth beyond `max_depth_m` is written as 0, never wrapped.",
        "",
    ]
    Path(args.out).write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

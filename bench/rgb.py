"""RGB: the two engines side by side in the whole walk, and the Filament path's renders alone.

    python bench/rgb.py walk [--trajectory trajectories/tunnel.yaml] [--frames 100] [--rounds 1]
    python bench/rgb.py filament [--trajectory trajectories/tunnel.yaml] [--frames 1000] [--quick]
    python bench/rgb.py calibrate

``walk`` runs the trajectory's whole walk (every output it asks for, every camera effect) once per
engine and process count, each run a fresh process (Open3D allows one offscreen renderer per process):
``render.engine: filament`` in one process, ``raycast`` in one, in two (``--workers 2``) and with
``--workers auto`` (the walk's default). It writes
the ``rgb-engines`` block of docs/performance.md (run seconds, frames/s, speed-up, per-stage ms/frame,
shadow rays) and the strip docs/images/rgb-engines.jpg: five frames of the walk, the Filament path's
above the ray-shaded ones, as each dataset holds them. ``--rounds`` repeats the runs interleaved (each
round in another order, so that no run always follows the same one) and
keeps each configuration's fastest (a shared machine's other load only ever slows a run down).

``filament`` renders the bundled scene at the configured image size with Open3D's offscreen renderer
(Mesa's software rasteriser where there is no GPU) and writes the ``rgb-open3d-VERSION`` block: frames/s,
the slow tail (p95 and maximum), render + PNG, peak memory over a long run, and the alignment check (the
unlit ID pass against the raycast instance map). ``--quick`` renders 200 frames.

``calibrate`` measures, with Open3D's renderer in the dataset's view, the constants the ray-shaded engine
takes Filament's units from (mine_o3d/sensors/raytrace.py): the linear pixel of a white Lambertian wall
5 m from a point light of 2·10⁷ (``FILAMENT_EXPOSURE``) and of six walls facing ±x, ±y, ±z under the
indirect light alone (``AMBIENT_PER_UNIT``, their mean), and writes the ``rgb-calibration`` block. It
then lights white metal walls (metallic 1) of several roughnesses, seen head-on and at 50°, by a point
light at the camera, and writes the ``rgb-metals`` block: Filament's pixel against the ray-shaded
engine's (its own ``shading.shade`` on the same point, normal and light), the specular lobe alone.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np
from report import fresh_json, publish, table

ROOT = Path(__file__).resolve().parents[1]
STRIP = ROOT / "docs/images/rgb-engines.jpg"
RUNS = (("filament", 1), ("raycast", 1), ("raycast", 2), ("raycast", "auto"))
STAGES = ("raycast", "render", "camera", "write_maps", "annotate", "panoptic")
CHILD = """
import json, sys, time
from mine_o3d.config import load_config
from mine_o3d.run.pipeline import run
path, out, engine, workers, frames = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5])
workers = workers if workers == "auto" else int(workers)
cfg = load_config(path, {"render.engine": engine, "trajectory.frames": frames})
t0 = time.perf_counter()
s = run(cfg, out, overwrite=True, config_path=path, workers=workers)
print(json.dumps({"run_s": time.perf_counter() - t0, "frames": s.frames, "seconds": s.seconds,
                  "processes": s.processes}))
"""


def walk_once(traj: str, out: Path, engine: str, workers, frames: int) -> dict:
    """One whole walk in a fresh interpreter; its summary."""
    return fresh_json(CHILD, traj, str(out), engine, str(workers), str(frames))


def render_alone(traj: str, frames: int) -> dict:
    """The ray-shaded engine alone on every 10th pose, as the walk sets it up and with render.antialias 2:
    median render ms, shadow rays and anti-aliased pixels per frame."""
    import time

    from mine_o3d import build_variation
    from mine_o3d.config import load_config
    from mine_o3d.sensors.lens import lens_of
    from mine_o3d.sensors.raycast import Labeller
    from mine_o3d.sensors.raytrace import RayRenderer

    got = {}
    for aa in (1, 2):
        cfg = load_config(traj, {"trajectory.frames": frames, "render.antialias": aa})
        var = build_variation(cfg, 0, traj)
        lens = lens_of(cfg, var.intrinsics)
        lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m,
                       cull_segment=cfg.tunnel.cull_segment_m, keep_hits=True, lens=lens)
        rr = RayRenderer(cfg, var.scene, 0, lab, var.intrinsics, lens)
        poses, ms = range(0, frames, 10), []
        for f in poses:
            lab.cast(var.walk.world_from_camera[f], station=float(var.walk.stations[f]))
            t0 = time.perf_counter()
            rr.render(var.walk.world_from_camera[f])
            ms.append(1000 * (time.perf_counter() - t0))
        got[aa] = {"ms": float(np.median(ms[1:] or ms)), "rays": rr.shadow_rays / len(poses),
                   "edges": rr.edge_count / len(poses)}
    return got


def strip(outs: dict, frames: int, path: Path) -> None:
    """Five frames of each engine's dataset, Filament above, rays below, scaled to half size."""
    picks = np.linspace(0, frames - 1, 5).round().astype(int)
    rows = []
    for engine in ("filament", "raycast"):
        files = sorted(outs[engine].rglob("rgb/*.*"))
        tiles = [cv2.imread(str(files[i])) for i in picks]
        tiles = [cv2.resize(t, (t.shape[1] // 2, t.shape[0] // 2), interpolation=cv2.INTER_AREA) for t in tiles]
        rows.append(np.concatenate(tiles, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.concatenate(rows, 0), [cv2.IMWRITE_JPEG_QUALITY, 88])
    print(f"wrote {path.relative_to(ROOT)} (frames {', '.join(map(str, picks))})")


def walk(args) -> None:
    best: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        outs = {}
        for k in range(args.rounds):  # each round in another order: no run always follows the same one
            for engine, workers in RUNS[k % len(RUNS):] + RUNS[:k % len(RUNS)]:
                out = Path(tmp) / f"{engine}-{workers}"
                got = walk_once(args.trajectory, out, engine, workers, args.frames)
                outs.setdefault(engine, out)
                if (engine, workers) not in best or got["run_s"] < best[engine, workers]["run_s"]:
                    best[engine, workers] = got
        strip(outs, args.frames, STRIP)
    alone = render_alone(args.trajectory, args.frames)
    base = best["filament", 1]["run_s"]
    header = ["engine", "--workers", "processes", "run s", "frames/s", "× Filament", "frame loop ms/frame",
              *[f"{s} ms/frame" for s in STAGES]]
    rows = []
    for (engine, workers), got in best.items():
        n, sec = got["frames"], got["seconds"]
        rows.append([engine, str(workers), str(got["processes"]), f"{got['run_s']:.1f}", f"{n / got['run_s']:.2f}",
                     f"{base / got['run_s']:.2f}", f"{1000 * sec.get('frame_loop', 0) / n:.0f}",
                     *[f"{1000 * sec.get(s, 0.0) / n:.1f}" for s in STAGES]])
    note = (f"{args.frames} frames of `{args.trajectory}` with every output and camera effect it asks for, each run "
            f"a fresh process, the fastest of {args.rounds} interleaved round(s), each in another order. Stage times "
            "are summed over the processes (with two, each stage's share of both). The ray-shaded engine alone on "
            "every 10th pose: "
            f"{alone[1]['ms']:.0f} ms a frame (median), {alone[1]['rays']:,.0f} shadow rays; with "
            f"`render.antialias: 2` {alone[2]['ms']:.0f} ms, {alone[2]['edges']:,.0f} pixels anti-aliased "
            f"({alone[2]['rays']:,.0f} shadow rays). Strip: `docs/images/rgb-engines.jpg`.")
    publish("rgb-engines", "### RGB engines in the whole walk", note + "\n\n" + table(header, rows) + "\n\n"
            + target_note(best, base, args.frames))


def target_note(best: dict, base: float, frames: int, target: float = 2.5) -> str:
    """What ``target`` × Filament's frames/s leaves for the ray-shaded render stage: the whole run may take
    Filament's run / target; the one-process ray-shaded runs take what they take less their render stage."""
    rest, render = [], []
    for (engine, _workers), got in best.items():
        if engine == "raycast" and got["processes"] == 1:
            r = got["seconds"].get("render", 0.0)
            rest.append(got["run_s"] - r)
            render.append(1000 * r / got["frames"])
    if not rest:
        return ""
    budget = base / target
    left = [1000 * max(budget - x, 0.0) / frames for x in rest]
    return (f"{target}× Filament's frames/s asks for the whole run in {budget:.1f} s; the one-process ray-shaded runs "
            f"take {min(rest):.1f}–{max(rest):.1f} s without their render stage, which leaves {min(left):.0f}–"
            f"{max(left):.0f} ms a frame for it, against {min(render):.0f}–{max(render):.0f} ms measured. With no "
            f"render stage at all they would be {base / max(rest):.2f}–{base / min(rest):.2f}× Filament's frames/s.")


def filament(args) -> None:
    import resource
    import time

    import open3d as o3d

    from mine_o3d import build_variation
    from mine_o3d.config import load_config
    from mine_o3d.dataset.writers.png import encode_png
    from mine_o3d.sensors.raycast import Labeller
    from mine_o3d.sensors.render import renderer_for

    def peak_rss_mb() -> float:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB

    frames = 200 if args.quick else args.frames
    if frames < 100:
        raise SystemExit("--frames must be at least 100 (RSS is read after the first 100)")
    cfg = load_config(args.trajectory)
    var = build_variation(cfg, 0, args.trajectory)
    scene, intr, poses = var.scene, var.intrinsics, var.walk.world_from_camera
    r = renderer_for(cfg, scene)
    tris = sum(len(o.mesh.triangles) for o in scene.objects)
    lab = Labeller(scene, intr, cfg.grid)
    agree = [float((r.render_ids(intr, p) == lab.cast(p).instance).mean()) for p in poses[::25]]
    times, rss100 = [], None
    for i in range(frames):
        t0 = time.perf_counter()
        r.render(intr, poses[i % len(poses)])
        times.append(time.perf_counter() - t0)
        if i == 99:
            rss100 = peak_rss_mb()
    t = np.array(times[5:])  # the first frames compile shaders
    t0 = time.perf_counter()
    for p in poses[:50]:
        encode_png(r.render(intr, p))  # the pipeline's encoder
    enc_fps = 50 / (time.perf_counter() - t0)
    rss = peak_rss_mb()
    header = ["image", "triangles", "RGB f/s (median ms)", "p95 / max ms", "render + PNG f/s",
              f"peak RSS after 100 → {frames} frames", "ID pass = raycast (worst pose)"]
    row = [f"{intr.width}×{intr.height}", f"{tris:,}", f"{1 / np.median(t):.1f} ({1000 * np.median(t):.0f})",
           f"{1000 * np.percentile(t, 95):.0f} / {1000 * t.max():.0f}", f"{enc_fps:.1f}",
           f"{rss100:.0f} → {rss:.0f} MB ({rss - rss100:+.0f} MB)", f"{100 * min(agree):.3f} % of pixels"]
    publish(f"rgb-open3d-{o3d.__version__}", f"### RGB rendering, Open3D {o3d.__version__} (bundled scene)",
            table(header, [row]))


def _frame(z):
    """A rotation whose third column is the unit vector ``z``."""
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], 1)


def _wall_pixel(r, rendering, normal, *, ambient=0.0, point=0.0) -> np.ndarray:
    """Linear RGB (0–1) at the image centre of a white rough wall 5 m in front of the camera, facing it
    along world ``normal``, under ``ambient`` indirect light and a point light of ``point`` at the camera."""
    import open3d as o3d

    n = np.asarray(normal, np.float64)
    frame = _frame

    wall = o3d.geometry.TriangleMesh.create_box(20, 20, 0.01)
    wall.translate([-10, -10, 0])
    wall.rotate(frame(n), center=[0, 0, 0])
    wall.translate(-5.01 * n)
    wall.compute_vertex_normals()
    wall.triangle_uvs = o3d.utility.Vector2dVector(np.zeros((36, 2)))
    mat = rendering.MaterialRecord()
    mat.shader, mat.base_roughness = "defaultLit", 1.0
    mat.albedo_img = o3d.geometry.Image(np.full((4, 4, 3), 255, np.uint8))
    rs = r.scene
    rs.clear_geometry()
    rs.add_geometry("wall", wall, mat)
    rs.scene.enable_indirect_light(ambient > 0)
    rs.scene.set_indirect_light_intensity(ambient)
    if point:
        rs.scene.add_point_light("p", [1.0, 1.0, 1.0], [0.0, 0.0, 0.0], point, 25.0, False)
    pose = np.eye(4)
    pose[:3, :3] = frame(-n)
    k = np.array([[16.0, 0, 16], [0, 16, 16], [0, 0, 1]])
    r.setup_camera(k, np.linalg.inv(pose), 32, 32)
    r.scene.camera.set_projection(k, 0.001, 1000.0, 32.0, 32.0)
    img = np.asarray(r.render_to_image()).astype(np.float64)
    if point:
        rs.scene.remove_light("p")
    return img[16, 16] / 255.0


METAL_ROUGHNESS = (0.25, 0.4, 0.6, 0.8, 1.0)
METAL_TILT_DEG = (0.0, 50.0)


def _metal_pixels(r, rendering, roughness: float, tilt_deg: float) -> tuple[float, float, float]:
    """(Filament's pixel, the ray-shaded engine's pixel, n·v), 0–255, at the image centre of a white metal
    wall (metallic 1) 5 m ahead, its normal ``tilt_deg`` from the view axis, lit by a point light at the camera
    only (no indirect light): intensities chosen so that the ray-shaded pixel is about 80/255."""
    import open3d as o3d

    from mine_o3d.sensors import raytrace, shading
    from mine_o3d.sensors.textures import dfg_table

    th = np.radians(tilt_deg)
    n = np.array([0.0, np.sin(th), -np.cos(th)])  # facing the camera, which looks along +z
    c = np.array([0.0, 0.0, 5.0])
    k = np.array([[16.0, 0, 16], [0, 16, 16], [0, 0, 1]])
    d = np.array([0.5 / 16, 0.5 / 16, 1.0])  # pixel (16, 16)'s centre ray
    p = d * (n @ c) / (n @ d)

    def ours(intensity: float) -> float:
        one = lambda *v: np.asarray([v], np.float32)  # noqa: E731
        out = np.zeros((1, 3), np.uint8)
        shading.shade(one(*p), one(*n), one(1, 1, 1), np.float32([roughness]), np.float32([1.0]), np.array([True]),
                      np.zeros(3, np.float32), np.float32([0, 0, 1]), np.zeros(3, np.float32),
                      np.float32([[0.0, 1.0, 0.0]]), np.float32(1600.0), np.zeros((1, 3), np.float32),
                      np.full((1, 3), intensity * raytrace.FILAMENT_EXPOSURE / (4 * np.pi), np.float32),
                      np.float32(raytrace.LAMP_RADIUS_M**2), np.full((1, 1), shading.LIT, np.uint8),
                      np.zeros(3, np.float32), dfg_table(), False, out)
        return float(out[0].mean())

    intensity = 1.0e7
    for _ in range(8):  # about 80/255: Filament brighter by up to 2.5× still below saturation
        got = ours(intensity)
        if 70.0 <= got <= 90.0:
            break
        intensity *= 80.0 / got if 0.0 < got < 255.0 else (0.05 if got >= 255.0 else 20.0)
    a, b = _frame(n) @ np.diag([20.0, 20.0, 1.0]), c
    corners = [b + a @ np.array([sx, sy, 0.0]) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    wall = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(corners)),
                                     o3d.utility.Vector3iVector(np.array([[0, 1, 2], [0, 2, 3]])))
    if np.cross(corners[1] - corners[0], corners[2] - corners[0]) @ n < 0:  # wound to face the camera
        wall.triangles = o3d.utility.Vector3iVector(np.array([[0, 2, 1], [0, 3, 2]]))
    wall.compute_vertex_normals()
    wall.triangle_uvs = o3d.utility.Vector2dVector(np.zeros((6, 2)))
    mat = rendering.MaterialRecord()
    mat.shader, mat.base_roughness, mat.base_metallic = "defaultLit", roughness, 1.0
    mat.albedo_img = o3d.geometry.Image(np.full((4, 4, 3), 255, np.uint8))
    rs = r.scene
    rs.clear_geometry()
    rs.add_geometry("wall", wall, mat)
    rs.scene.enable_indirect_light(False)
    rs.scene.add_point_light("p", [1.0, 1.0, 1.0], [0.0, 0.0, 0.0], intensity, raytrace.LAMP_RADIUS_M, False)
    r.setup_camera(k, np.eye(4), 32, 32)
    r.scene.camera.set_projection(k, 0.001, 1000.0, 32.0, 32.0)
    img = np.asarray(r.render_to_image()).astype(np.float64)
    rs.scene.remove_light("p")
    return float(img[16, 16].mean()), ours(intensity), float(-(n @ p) / np.linalg.norm(p))


def metals(r, rendering) -> None:
    from mine_o3d.sensors.sampling import table2
    from mine_o3d.sensors.textures import dfg_table

    rows = []
    for rough in METAL_ROUGHNESS:
        for tilt in METAL_TILT_DEG:
            fil, ours, nov = _metal_pixels(r, rendering, rough, tilt)
            e = sum(table2(dfg_table(), rough, np.sqrt(nov)))
            rows.append([f"{rough:.2f}", f"{nov:.2f}", f"{fil:.0f}", f"{ours:.0f}", f"{fil / ours:.2f}",
                         f"{1 / e:.2f}"])
    note = ("A white metal wall (metallic 1, albedo 1) 5 m ahead, lit only by a point light at the camera, Open3D's "
            "renderer in the dataset's view against the ray-shaded engine's shading.shade on the same point, normal "
            "and light; 8-bit pixels (±1 code). The ray-shaded engine's specular lobe is Filament's single-scattering "
            "one; Filament adds its multiple-scattering energy compensation, 1 + F0 (1/E − 1) with E the lobe's "
            "directional albedo, which its paper gives and the last column evaluates from the ray-shaded engine's "
            "own table. Filament's measured gain lies between 1 and that: rough metals come out darker in the "
            "ray-shaded engine, by Filament's ratio (the bundled equipment's metallic is at most 0.5, its F0 and "
            "so the gain far smaller).")
    publish("rgb-metals", "### Rough metals: Filament against the ray-shaded engine", note + "\n\n" + table(
        ["roughness", "n·v", "Filament", "ray-shaded", "ratio", "1/E (paper's gain at F0 = 1)"], rows))


def calibrate(args) -> None:
    from mine_o3d.sensors import raytrace
    from mine_o3d.sensors.render import get_renderer

    r = get_renderer(32, 32)
    rendering = r._rendering
    ambient = 4.0e4
    walls = [_wall_pixel(r._r, rendering, n, ambient=ambient) / ambient
             for n in ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1])]
    lit = float(_wall_pixel(r._r, rendering, [0, 0, -1], point=2.0e7).mean())
    # a white Lambertian wall at d = 5 m from a point light of I: pixel = (1/π) · (I / 4π) / d² · exposure
    exposure = lit / ((1 / np.pi) * (2.0e7 / (4 * np.pi)) / 25.0)
    mean = np.mean(walls, axis=0)
    rows = [["FILAMENT_EXPOSURE", f"{exposure:.4g}", f"{raytrace.FILAMENT_EXPOSURE:.4g}"],
            ["AMBIENT_PER_UNIT (r, g, b)", ", ".join(f"{v:.3g}" for v in mean),
             ", ".join(f"{v:.3g}" for v in raytrace.AMBIENT_PER_UNIT)],
            ["ambient, least / most lit wall (g)", f"{min(w[1] for w in walls):.3g} / {max(w[1] for w in walls):.3g}",
             "uniform"]]
    note = ("Open3D's renderer, the dataset's view (no post-processing, one sample), 8-bit output: the figures carry "
            "its rounding (a pixel of 68/255 is ±0.7 %).")
    publish("rgb-calibration", "### Filament's units, as the ray-shaded engine takes them",
            note + "\n\n" + table(["constant", "measured", "in raytrace.py"], rows))
    metals(r._r, rendering)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    w = sub.add_parser("walk", help="both engines in the whole walk, and the strip")
    w.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    w.add_argument("--frames", type=int, default=100)
    w.add_argument("--rounds", type=int, default=1)
    f = sub.add_parser("filament", help="the Filament path's renders alone")
    f.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    f.add_argument("--frames", type=int, default=1000)
    f.add_argument("--quick", action="store_true", help="200 frames: a check that it runs")
    sub.add_parser("calibrate", help="the Filament constants of the ray-shaded engine")
    args = ap.parse_args()
    {"walk": walk, "filament": filament, "calibrate": calibrate}[args.what](args)


if __name__ == "__main__":
    main()

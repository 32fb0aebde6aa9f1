"""The ray-shaded RGB (render.engine: raycast, mine_o3d/sensors/raytrace.py): each pixel is shaded from the
triangle its own ray hit, the same triangle as its label, with and without a lens, checked against rays
made apart from the package (Open3D's create_rays_pinhole, OpenCV's undistortPoints); the lamps' shadow
rays; the same bytes in any process; and a walk that never starts Open3D's renderer."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest
import yaml

from mine_o3d import build_variation
from mine_o3d.config import parse_config
from mine_o3d.sensors import shading
from mine_o3d.sensors.lens import lens_of
from mine_o3d.sensors.raycast import Labeller
from mine_o3d.sensors.raytrace import RayRenderer

from .helpers import TINY, run, tree_bytes

ROOT = Path(__file__).resolve().parents[1]
LENS = [-0.28, 0.09, 0.001, -0.0005, -0.01]


def _cfg(grid=None, distortion=None, size=(128, 96), **render):
    data = copy.deepcopy(TINY)
    data["camera"].update(grid=grid, distortion=distortion, width=size[0], height=size[1])
    data["outputs"] = {"rgb": True, "coco": False, "panoptic": False, "meshes": False}
    data["render"] = render
    return parse_config(data, "<test>")


def _independent_rays(var, lens) -> np.ndarray:
    """(H·W, 6) float32 local-frame rays through the pixel centres, made without the package's ray code:
    Open3D's pinhole rays, or (a lens) OpenCV's undistortion of the pixel centres; z = 1 directions."""
    intr, pose = var.intrinsics, var.walk.world_from_camera[1]
    w, h = intr.width, intr.height
    local = pose.copy()
    local[:3, 3] -= var.scene.local_origin
    if lens is None:  # K with pixel centres at +0.5, as create_rays_pinhole takes it (docs/conventions.md)
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            o3d.core.Tensor(intr.matrix), o3d.core.Tensor(np.linalg.inv(local)), w, h)
        return rays.numpy().reshape(-1, 6).astype(np.float32)  # directions R·K⁻¹[u+½, v+½, 1]: z = 1
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([u, v], -1).reshape(-1, 1, 2)  # pixel centres in OpenCV's convention (integers)
    xy = cv2.undistortPoints(pts, intr.opencv_matrix, np.asarray(lens.coeffs), criteria=(
        cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)).reshape(-1, 2)
    d = np.concatenate([xy, np.ones((len(xy), 1))], 1) @ pose[:3, :3].T
    o = np.broadcast_to(local[:3, 3], d.shape)
    return np.concatenate([o, d], 1).astype(np.float32)


def _triangle_map(rr: RayRenderer, hits: dict) -> np.ndarray:
    """The scene triangle (global index) each pixel was shaded from; -1 where its ray hit nothing."""
    rr._prim_tables()
    g = hits["gid"].astype(np.int64)
    miss = (g == np.int64(shading.MISS)) | ~(hits["t"] <= rr.lab.max_range)
    tri = rr.prim_map[rr.prim_base[np.where(miss, 0, g)] + np.where(miss, 0, hits["prim"].astype(np.int64))]
    return np.where(miss, -1, tri)


@pytest.mark.parametrize("distortion", [None, LENS], ids=["pinhole", "lens"])
def test_every_pixel_is_shaded_from_the_triangle_of_its_label(distortion):
    """At 1 spp the image's pixel rays are the label rays: the triangle each pixel is shaded from is the one
    an independent cast of that pixel's centre ray hits (a triangle of the object its label names), and the
    RGB is black exactly where the label is background."""
    cfg = _cfg(distortion=distortion)
    var = build_variation(cfg)
    lens = lens_of(cfg, var.intrinsics)
    lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m, keep_hits=True, lens=lens)
    rr = RayRenderer(cfg, var.scene, 0, lab, var.intrinsics, lens)
    pose = var.walk.world_from_camera[1]
    labels = lab.cast(pose)
    rgb = rr.render(pose)
    ours = _triangle_map(rr, lab.hits)
    ans = lab._rs.cast_rays(o3d.core.Tensor(_independent_rays(var, lens)))
    theirs = _triangle_map(rr, {"gid": ans["geometry_ids"].numpy(), "prim": ans["primitive_ids"].numpy(),
                                "t": ans["t_hit"].numpy()})
    same = ours == theirs
    assert same.mean() > 0.999, same.mean()  # float32 rays: a ray on a shared edge may pick either triangle
    owner = np.repeat([o.id for o in var.scene.objects], [len(o.mesh.triangles) for o in var.scene.objects])
    inst = labels.instance.reshape(-1)
    assert np.array_equal(np.where(ours >= 0, owner[np.maximum(ours, 0)], 0), inst)  # exactly, every pixel
    lit = rgb.reshape(-1, 3).max(1) > 0
    assert not (lit & (inst == 0)).any()  # nothing drawn where the label is background
    assert lit[inst > 0].mean() > 0.95


def test_own_rays_when_the_label_grid_is_not_the_image():
    """With a coarser label grid the renderer casts one ray per image pixel centre of its own: the triangles
    are those of an independent pinhole cast at image size."""
    cfg = _cfg(grid=[64, 48])
    var = build_variation(cfg)
    lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m, keep_hits=True)
    rr = RayRenderer(cfg, var.scene, 0, lab, var.intrinsics)
    pose = var.walk.world_from_camera[1]
    lab.cast(pose)
    assert not rr.shared
    assert rr.render(pose).shape == (var.intrinsics.height, var.intrinsics.width, 3)
    ours = _triangle_map(rr, rr.hits(pose))
    ans = lab._rs.cast_rays(o3d.core.Tensor(_independent_rays(var, None)))
    theirs = _triangle_map(rr, {"gid": ans["geometry_ids"].numpy(), "prim": ans["primitive_ids"].numpy(),
                                "t": ans["t_hit"].numpy()})
    assert (ours == theirs).mean() > 0.999


def test_the_same_bytes_on_any_number_of_threads():
    import numba

    cfg = _cfg()
    var = build_variation(cfg)
    pose = var.walk.world_from_camera[2]
    images = []
    for threads in (1, 2):
        lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m, keep_hits=True,
                       threads=threads)
        rr = RayRenderer(cfg, var.scene, 0, lab, var.intrinsics)
        lab.cast(pose)
        images.append(rr.render(pose))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert np.array_equal(images[0], images[1])
    assert images[0].mean() > 2  # a lit picture, not a black one


def test_the_compiled_kernels_take_the_processs_raycast_threads():
    """A helper process of a local run gets a share of the cores: its Numba kernels (flow, LiDAR, depth sensor,
    renderer) take the same share as its raycasts, and 0 gives them every core again."""
    import numba

    from mine_o3d.run.work import SceneWork

    work = SceneWork.build(_cfg(), 0, threads=1)
    try:
        assert numba.get_num_threads() == 1
        work.threads = 0
        assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
        work.threads = 1
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def test_shadow_rays_at_every_other_pixel_agree_with_a_ray_at_every_pixel():
    """The shadows: coarse rays (every other row and column) decide the pixels between them where they
    agree; against a ray for every ask, at most a few pixels in a thousand differ, and shadows there are."""
    cfg = _cfg(size=(320, 240))
    var = build_variation(cfg)
    lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m, keep_hits=True)
    rr = RayRenderer(cfg, var.scene, 0, lab, var.intrinsics)
    pose = var.walk.world_from_camera[5]
    lab.cast(pose)
    seen = {}
    orig = rr._occlude

    def both(need, pos, geo, lp, width):
        full = need.copy()
        rr._cast_asks(shading.all_asks(full), full, pos, geo, lp)
        orig(need, pos, geo, lp, width)
        seen["full"], seen["fast"] = full, need.copy()

    rr._occlude = both
    rr.render(pose)
    full, fast = seen["full"], seen["fast"]
    asked = (full == shading.SEEN) | (full == shading.HIDDEN)
    assert asked.sum() > 2000 and (full == shading.HIDDEN).sum() > 100  # a lamp in reach, and shadows
    assert np.array_equal(asked, (fast == shading.SEEN) | (fast == shading.HIDDEN))
    assert (full[asked] != fast[asked]).mean() < 0.005


def test_flat_light_shows_the_albedo():
    """Under FLAT_LIGHT a pixel is its texel in linear light (what the Filament path's texture check
    expects): a textured floor's pixels are 255 · linear(sRGB texel) of its look, on average."""
    from mine_o3d.scene.lighting import FLAT_LIGHT, scene_appearance
    from mine_o3d.scene.materials import Look
    from mine_o3d.sensors.textures import srgb_table

    cfg = _cfg(relief=0.0)
    var = build_variation(cfg)
    looks, _ = scene_appearance(cfg, var.scene, 0)
    floor = next(o for o in var.scene.objects if o.class_name == "floor")
    looks = dict(looks)
    looks[floor.id] = Look(np.full((8, 8, 3), (200, 70, 40), np.uint8), 0.9, 0.0)
    lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m, keep_hits=True)
    rr = RayRenderer(cfg, var.scene, 0, lab, var.intrinsics, lighting=FLAT_LIGHT, looks=looks)
    pose = var.walk.world_from_camera[1]
    mask = lab.cast(pose).instance == floor.id
    got = rr.render(pose)[mask].astype(float).mean(0)
    want = 255 * srgb_table()[[200, 70, 40]]
    assert mask.sum() > 500 and np.abs(got - want).max() <= 1.0, (got, want)


def _walk(tmp_path: Path, frames: int = 4, **outputs) -> Path:
    data = copy.deepcopy(TINY)
    data["trajectory"]["frames"] = frames
    data["outputs"] = {"rgb": True, "jpeg_quality": 0, "meshes": False, **outputs}
    data["randomise"] = {"cap_lamp_flicker": [0.8, 1.0]}
    traj = tmp_path / "walk.yaml"
    traj.write_text(yaml.safe_dump(data), encoding="utf-8")
    return traj


@pytest.mark.slow  # three walks: one process, a helper, two Ray actors
@pytest.mark.xdist_group("ray")
def test_a_walk_makes_the_same_rgb_in_one_process_two_or_on_ray(tmp_path):
    """The ray-shaded RGB runs in helper processes and Ray actors (one raycast and shading thread each) and
    gives every file the bytes of a one-process run, the BOP scene (poses, masks, models) included."""
    import os

    from mine_o3d.config import load_config
    from mine_o3d.run.backends import local

    ray = pytest.importorskip("ray") if not os.environ.get("CI") else __import__("ray")
    traj = _walk(tmp_path, 8, coco=True, amodal=True, bop=True)
    cfg = load_config(traj)
    one = run(cfg, tmp_path / "one", config_path=str(traj), workers=1)
    helper = local.create(2, rgb=False, wait_for_helpers=True)
    two = run(cfg, tmp_path / "two", config_path=str(traj), backend=helper)
    try:
        on_ray = run(cfg, tmp_path / "ray", config_path=str(traj), workers=2, backend="ray")
    finally:
        ray.shutdown()
    ref = tree_bytes(tmp_path / "one")
    assert len([k for k in ref if "/rgb/" in k and not k.startswith("bop/")]) == 8
    assert len([k for k in ref if "/mask_visib/" in k]) > 8 and any(k.endswith("scene_gt.json") for k in ref)
    assert two.processes == 2 and on_ray.frames == one.frames == 8
    assert tree_bytes(tmp_path / "two") == ref and tree_bytes(tmp_path / "ray") == ref


def test_a_raycast_walk_never_starts_opengl(tmp_path):
    """A walk with RGB from the rays never imports the Filament path (mine_o3d.sensors.render) and never
    loads EGL or Vulkan (so it needs neither, nor Mesa's drivers): checked in a fresh interpreter, in the
    libraries mapped into it at the end."""
    traj = _walk(tmp_path)
    code = ("import sys; from mine_o3d.config import load_config; from mine_o3d.run.pipeline import run; "
            f"run(load_config({str(traj)!r}), {str(tmp_path / 'out')!r}, config_path={str(traj)!r}); "
            "maps = open('/proc/self/maps').read(); "
            "print([m for m in ('mine_o3d.sensors.render', 'mine_o3d.sensors.gl_process') if m in sys.modules], "
            "[lib for lib in ('libEGL', 'libvulkan', 'libfilament') if lib in maps])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[] []", out.stdout
    manifest = json.loads((tmp_path / "out" / "dataset.json").read_text())
    assert manifest["config"]["render"]["engine"] == "raycast"
    assert len(list((tmp_path / "out").rglob("rgb/*.png"))) == 4


def test_make_walk_installs_the_system_packages_of_the_configured_engine(tmp_path):
    """`make walk` installs OpenGL's and Mesa's packages only for a trajectory drawn by Filament."""
    filament = tmp_path / "filament.yaml"
    filament.write_text("version: 1\nrender:\n  engine: filament   # Open3D's renderer\n", encoding="utf-8")

    def packages(traj) -> set[str]:
        out = subprocess.run(["make", "-s", "--no-print-directory", "system-packages", f"TRAJECTORY={traj}"],
                             capture_output=True, text=True, cwd=ROOT, timeout=60, check=True)
        return set(out.stdout.split())

    ours, theirs = packages("trajectories/tunnel.yaml"), packages(filament)
    assert ours == {"libgomp1", "libgl1"}
    assert ours < theirs and {"libegl1", "mesa-vulkan-drivers", "libgl1-mesa-dri"} <= theirs


def test_antialiasing_averages_sub_pixel_rays_at_outlines_only():
    """render.antialias 2: a pixel on an outline or depth step is the mean of its 2×2 sub-pixel rays, the
    pixels of an image of twice the size (its pixel centres are those rays); every other pixel is the
    one-ray image's, byte for byte."""
    one, two = _cfg(relief=0.0), _cfg(relief=0.0, antialias=2)
    big = _cfg(relief=0.0, size=(256, 192))
    images = {}
    for name, cfg in (("one", one), ("two", two), ("big", big)):
        var = build_variation(cfg)
        lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m, keep_hits=True)
        rr = RayRenderer(cfg, var.scene, 0, lab, var.intrinsics)
        pose = var.walk.world_from_camera[2]
        lab.cast(pose)
        images[name] = rr.render(pose).astype(np.int16)
        if name == "two":
            edges = rr.edge_count
    differ = np.abs(images["two"] - images["one"]).max(axis=2) > 0
    assert 0.01 < differ.mean() < 0.3 and edges >= differ.sum()
    mean = images["big"].reshape(96, 2, 128, 2, 3).mean(axis=(1, 3))
    err = np.abs(images["two"][differ] - mean[differ])
    assert np.median(err) <= 1.0 and np.percentile(err, 99) <= 6, (np.median(err), np.percentile(err, 99))

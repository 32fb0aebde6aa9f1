"""RGB lines up with the labels: an exact ID pass and the renderer's depth
against the raycaster, on the CPU (Mesa)."""

import copy
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from mine_o3d import build_variation
from mine_o3d.config import parse_config
from mine_o3d.core.seeds import STREAM_LOOKS, rng_for
from mine_o3d.scene.lighting import plan_lighting
from mine_o3d.scene.materials import scene_looks
from mine_o3d.sensors.raycast import Labeller, SegmentPlan
from mine_o3d.sensors.render import RenderUnavailable, get_renderer, renderer_for

from .helpers import TINY, run, tiny_config


@pytest.fixture(scope="module")
def rendered_scene():
    cfg = parse_config(copy.deepcopy(TINY))
    var = build_variation(cfg)
    return cfg, var.scene, var.walk, var.intrinsics, renderer_for(cfg, var.scene)


def test_id_pass_matches_raycast_instances(rendered_scene):
    cfg, scene, traj, intr, r = rendered_scene
    lab = Labeller(scene, intr, cfg.grid)
    checked = 0
    for pose in traj.world_from_camera:
        ray = lab.cast(pose).instance
        ids = r.render_ids(intr, pose)
        for i in np.unique(ray):
            a = ray == i
            if i == 0 or a.sum() <= 200:
                continue
            b = ids == i
            assert (a & b).sum() / (a | b).sum() >= 0.99, (i, (a & b).sum() / (a | b).sum())
            checked += 1
    assert checked >= 10


def test_rendered_depth_matches_raycast_depth(rendered_scene):
    cfg, scene, traj, intr, r = rendered_scene
    lab = Labeller(scene, intr, cfg.grid)
    for pose in traj.world_from_camera[::2]:
        ray = lab.cast(pose).depth
        dep = r.render_depth(intr, pose)
        hit = np.isfinite(ray) & np.isfinite(dep)
        assert hit.mean() > 0.95
        assert np.median(np.abs(dep[hit] - ray[hit])) < 0.01


def test_rgb_is_a_lit_image_not_black(rendered_scene):
    cfg, scene, traj, intr, r = rendered_scene
    img = r.render(intr, traj.world_from_camera[0])
    assert img.shape == (intr.height, intr.width, 3) and img.dtype == np.uint8
    assert 3 < img.mean() < 200 and img.std() > 3


def test_one_renderer_per_process_size_is_fixed(rendered_scene):
    with pytest.raises(RenderUnavailable, match="one offscreen renderer per process"):
        get_renderer(640, 480)


def test_pipeline_writes_rgb_and_tum_list(rendered_scene, tmp_path):
    cfg = tiny_config(3)
    cfg["outputs"] = {"rgb": True, "panoptic": False, "meshes": False}
    run(parse_config(cfg), tmp_path / "o")
    s = tmp_path / "o" / "scenes" / "scene_000"
    rgb = cv2.imread(str(s / "rgb" / "000002.png"))
    assert rgb.shape == (96, 128, 3)
    lines = [line for line in (s / "rgb.txt").read_text().splitlines() if not line.startswith("#")]
    assert [line.split()[1] for line in lines] == ["rgb/000000.png", "rgb/000001.png", "rgb/000002.png"]


def test_labels_only_never_starts_the_renderer(tmp_path, write_cfg):
    cfg = tiny_config(1)
    p = write_cfg(cfg)
    code = (
        f"import sys; from mine_o3d.config import load_config; from {run.__module__} import {run.__name__} as run; "
        f"run(load_config({str(p)!r}), {str(tmp_path / 'o')!r}); "
        "print('mine_o3d.sensors.render' in sys.modules)"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "False"


def test_culled_renderer_draws_the_same_image(rendered_scene):
    cfg, scene, traj, intr, r = rendered_scene
    rng = rng_for(cfg.seed, 0, STREAM_LOOKS)
    looks, lighting = scene_looks(rng, scene), plan_lighting(cfg.lighting, scene, rng)
    pose = traj.world_from_camera[2]
    whole = r.render(intr, pose).astype(int)
    plan = SegmentPlan(scene, 4.0, 200.0)
    try:
        r.load(scene, looks, lighting, plan=plan)
        r.show_window(0, plan.n - 1)
        pieces = r.render(intr, pose).astype(int)
        assert np.abs(pieces - whole).mean() < 0.5
        r.show_window(0, 0)  # only the first 4 m: most of the view is gone
        assert r.render(intr, pose).mean() < whole.mean()
    finally:
        r.load(scene, looks, lighting)

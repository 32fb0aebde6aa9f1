"""Domain randomisation (randomise) and the rock's looks: off changes
nothing, on is seeded and within its ranges, and K variations look unlike
each other (rendered at TINY's size, the one renderer of the test process)."""

import copy
import shutil

import cv2
import numpy as np
import pytest

from mine_o3d import build_variation
from mine_o3d.analysis.preview import contact_sheet
from mine_o3d.config import ConfigError, parse_config
from mine_o3d.core.seeds import STREAM_LOOKS, rng_for
from mine_o3d.scene.build import build_scene
from mine_o3d.scene.lighting import plan_lighting, scene_appearance
from mine_o3d.scene.materials import scene_looks
from mine_o3d.scene.randomise import cap_lamp_scale, shift_hsv
from mine_o3d.sensors.raycast import Labeller, SegmentPlan
from mine_o3d.sensors.render import renderer_for

from .helpers import TINY, Interrupted, run, tiny_config
from .test_rock import ROCK

RANDOMISE = {"paint_hue_deg": 40, "paint_saturation": [0.5, 1.2], "paint_value": [0.6, 1.2], "rust": [0.1, 0.4],
             "dirt": [0.1, 0.5], "wetness": [0.3, 0.9], "rock_hue_deg": 20, "rock_value": [0.7, 1.3],
             "floor_value": [0.7, 1.3], "lamp_height_m": [-0.5, 0.5], "cap_lamp_kelvin": [3500, 7000],
             "cap_lamp_flicker": [0.7, 1.0]}


def config(randomise=None, rock=None, **top):
    d = copy.deepcopy(TINY)
    if randomise is not None:
        d["randomise"] = copy.deepcopy(randomise)
    if rock is not None:
        d["tunnel"]["rock"] = copy.deepcopy(rock)
    d.update(top)
    return parse_config(d)


def test_shift_hsv_by_hand():
    red = np.array([[[255, 0, 0], [128, 128, 128]]], np.uint8)
    out = shift_hsv(red, 120.0, 1.0, 1.0)
    assert out[0, 0].tolist() == [0, 255, 0] and out[0, 1].tolist() == [128, 128, 128]  # grey has no hue
    assert shift_hsv(red, 0.0, 0.0, 0.5)[0, 0].tolist() == [128, 128, 128]  # no saturation, half value


def test_off_draws_todays_looks_and_lights():
    cfg = config({"paint_hue_deg": 0, "rust": [0, 0], "cap_lamp_flicker": [1, 1]})  # the defaults, written out
    scene = build_scene(cfg)
    looks, lighting = scene_appearance(cfg, scene)
    rng = rng_for(cfg.seed, 0, STREAM_LOOKS)  # what a config without randomise drew before it existed
    today, today_lights = scene_looks(rng, scene), plan_lighting(cfg.lighting, scene, rng)
    for i, look in today.items():
        assert looks[i].albedo.tobytes() == look.albedo.tobytes()
        assert (looks[i].roughness, looks[i].metallic, looks[i].alternate) == (look.roughness, look.metallic, None)
    for a, b in zip(lighting.lamps, today_lights.lamps, strict=True):
        assert a.position.tobytes() == b.position.tobytes() and (a.color, a.intensity) == (b.color, b.intensity)
    assert (lighting.cap_lamp_color, lighting.cap_lamp_intensity, lighting.ambient) == (
        today_lights.cap_lamp_color, today_lights.cap_lamp_intensity, today_lights.ambient)
    assert all(cap_lamp_scale(cfg, 0, f) == 1.0 for f in range(5))


def test_on_is_seeded_and_within_its_ranges():
    cfg = config(RANDOMISE, ROCK)
    scene = build_scene(cfg)
    plain = config(rock=ROCK)
    base_looks, base_lights = scene_appearance(plain, scene)
    looks, lights = scene_appearance(cfg, scene)
    again, _ = scene_appearance(cfg, scene)
    for o in scene.objects:
        assert looks[o.id].albedo.tobytes() == again[o.id].albedo.tobytes()  # seeded
        assert looks[o.id].albedo.tobytes() != base_looks[o.id].albedo.tobytes()  # every object changes
        assert looks[o.id].roughness < base_looks[o.id].roughness  # wet: smoother
    # the shotcrete sections keep their own look through the randomisation
    for o in scene.objects[1:3]:
        assert looks[o.id].alternate is not None and looks[o.id].alternate_triangles.shape == o.attributes[
            "shotcrete"].shape
    # lamps move up or down their wall by at most the range, and stay inside the opening
    assert len(lights.lamps) == len(base_lights.lamps) > 0
    local = scene.samples.to_local(np.array([lamp.position for lamp in lights.lamps]))
    before = scene.samples.to_local(np.array([lamp.position for lamp in base_lights.lamps]))
    assert np.all(np.abs(local[:, 2] - before[:, 2]) <= 0.5 + 1e-9)
    assert scene.profile.contains(local[:, 1], local[:, 2], margin=0.1).all()
    assert lights.cap_lamp_color != base_lights.cap_lamp_color
    scales = [cap_lamp_scale(cfg, 0, f) for f in range(20)]
    assert all(0.7 <= s <= 1.0 for s in scales) and len(set(scales)) == 20
    assert scales == [cap_lamp_scale(cfg, 0, f) for f in range(20)]  # per frame index, in any order


def test_bad_ranges_name_their_key():
    for key, value in (("paint_value", [1.2, 0.8]), ("rust", [0, 1.5]), ("paint_hue_deg", -1)):
        with pytest.raises(ConfigError, match=f"randomise.{key}"):
            config({key: value})


def test_rock_renders_aligned_with_its_labels_and_sections_split_by_look():
    """With rock, shotcrete sections and randomisation on, the ID pass still matches the raycast (the renderer
    draws the displaced surface the labels see) and the culled, material-split pieces draw the whole image."""
    cfg = config(RANDOMISE, ROCK)
    var = build_variation(cfg)
    scene, intr = var.scene, var.intrinsics
    lab = Labeller(scene, intr, cfg.grid)
    r = renderer_for(cfg, scene)
    try:
        for pose in var.walk.world_from_camera[::2]:
            ray, ids = lab.cast(pose).instance, r.render_ids(intr, pose)
            for i in (1, 2, 3):
                a, b = ray == i, ids == i
                if a.sum() > 200:
                    assert (a & b).sum() / (a | b).sum() >= 0.99, i
        pose = var.walk.world_from_camera[2]
        whole = r.render(intr, pose).astype(int)
        plan = SegmentPlan(scene, 4.0, 200.0)
        r.load(scene, *scene_appearance(cfg, scene), plan=plan)
        r.show_window(0, plan.n - 1)
        assert np.abs(r.render(intr, pose).astype(int) - whole).mean() < 0.5
        r.set_cap_lamp(0.0)  # the cap lamp off: the frame darkens
        assert r.render(intr, pose).mean() < whole.mean()
    finally:
        r.load(scene, *scene_appearance(cfg, scene))


def _colour_stats(rgb: np.ndarray) -> np.ndarray:
    """Log of each channel's mean and standard deviation (relative brightness and contrast), and 10 × the mean
    chromaticity r, g, b (so that 0.1 in any is a 10 % change or a chromaticity shift of 0.01), of a uint8 RGB
    image."""
    f = rgb.reshape(-1, 3).astype(np.float64)
    chroma = f / np.maximum(f.sum(axis=1, keepdims=True), 1.0)
    return np.concatenate([np.log(f.mean(0) + 1), np.log(f.std(0) + 1), 10 * chroma.mean(0)])


@pytest.mark.slow
def test_variations_look_different_and_resume_gives_identical_bytes(tmp_path):
    """Three variations with every effect on: the contact sheet shows each, their first frames differ in colour
    statistics, and a run interrupted after two frames and resumed writes the same bytes."""
    d = tiny_config(3)
    d.update(variations=3, randomise=copy.deepcopy(RANDOMISE))
    d["tunnel"]["rock"] = copy.deepcopy(ROCK)
    d["outputs"] = {"rgb": True}
    cfg = parse_config(d)
    out = tmp_path / "full"
    run(cfg, out)
    again = tmp_path / "again"
    with pytest.raises(KeyboardInterrupt):
        run(cfg, again, backend=Interrupted(2, rgb=True))
    run(cfg, again, resume=True)
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file() and p.name != "dataset.json")
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file() and p.name != "dataset.json")
    assert [f for f in files if (out / f).read_bytes() != (again / f).read_bytes()] == []
    shutil.rmtree(again)
    sheet = cv2.imread(str(contact_sheet(out, frames=6, columns=3, tile_width=128)))
    assert sheet.shape == (2 * 96, 3 * 128, 3)  # two frames of each of the three variations
    firsts = [cv2.cvtColor(cv2.imread(str(out / f"scenes/scene_{v:03d}/rgb/000000.png")), cv2.COLOR_BGR2RGB)
              for v in range(3)]
    stats = [_colour_stats(img) for img in firsts]
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.abs(stats[i] - stats[j]).max() > 0.1, (i, j)  # 10 % in brightness or contrast, or 0.01 in hue



def test_exposure_varies_per_frame_and_scales_the_light():
    """randomise.exposure_ev: a seeded per-frame offset in stops, applied by the camera model to light and airlight
    alike (2^ev); off at its default."""
    from mine_o3d.config.models import HazeConfig, SensorConfig
    from mine_o3d.core.types import Intrinsics
    from mine_o3d.scene.randomise import exposure_offset
    from mine_o3d.sensors.camera import CameraFx

    assert [exposure_offset(config(), 0, f) for f in range(3)] == [0.0, 0.0, 0.0]
    cfg = config({"exposure_ev": [-1.0, 1.0]})
    offs = [exposure_offset(cfg, 0, f) for f in range(20)]
    assert all(-1.0 <= o <= 1.0 for o in offs) and len(set(offs)) == 20
    assert offs == [exposure_offset(cfg, 0, f) for f in range(20)]  # the frame's own stream: any order, the same
    assert offs[:5] != [exposure_offset(cfg, 1, f) for f in range(5)]  # another variation, other offsets
    intr = Intrinsics.from_hfov(8, 6, 90.0)
    fx = CameraFx(SensorConfig(), HazeConfig(), intr, vary_exposure=True)  # linear, noiseless: only the exposure
    grey = np.full((6, 8, 3), 60, np.uint8)
    rng = np.random.default_rng(0)
    assert (fx.apply(grey, np.ones((6, 8)), None, rng) == 60).all()
    assert (fx.apply(grey, np.ones((6, 8)), None, rng, ev_offset=1.0) == 120).all()
    assert (fx.apply(grey, np.ones((6, 8)), None, rng, ev_offset=-1.0) == 30).all()


@pytest.mark.skipif(__import__("numba").config.NUMBA_NUM_THREADS < 2, reason="one Numba thread: nothing to compare")
def test_looks_and_the_ray_renderer_tables_are_the_same_on_one_thread_and_on_two():
    """The looks' randomisation, the ray-shaded renderer's per-object tables (relief tiles and their shifts) and
    texture pyramids are made in threads (core.jit.thread_map, as many as the process's kernels take): one
    thread and two give the same arrays."""
    from mine_o3d.core.jit import thread_map, use_threads
    from mine_o3d.sensors.raycast import Labeller
    from mine_o3d.sensors.raytrace import RayRenderer

    d = copy.deepcopy(TINY)
    d["randomise"] = copy.deepcopy(RANDOMISE)
    d["tunnel"]["rock"] = copy.deepcopy(ROCK)
    cfg = parse_config(d)
    var = build_variation(cfg, 0)
    got = []
    try:
        for n in (1, 2):
            use_threads(n)
            looks, _ = scene_appearance(cfg, var.scene, 0)
            lab = Labeller(var.scene, var.intrinsics, cfg.grid, keep_hits=True)
            rr = RayRenderer(cfg, var.scene, 0, lab, var.intrinsics)
            got.append(([looks[k].albedo for k in sorted(looks)], list(rr.tex) + list(rr.relief) + [rr.mat["shift"]]))
    finally:
        use_threads(0)
    (a_looks, a_tab), (b_looks, b_tab) = got
    assert len(a_looks) == len(b_looks) and all(np.array_equal(x, y) for x, y in zip(a_looks, b_looks))
    assert all(np.array_equal(x, y) for x, y in zip(a_tab, b_tab)) and a_tab[0].size > 0
    assert thread_map(lambda x: 2 * x, range(5)) == [0, 2, 4, 6, 8]
    with pytest.raises(ZeroDivisionError):
        thread_map(lambda x: 1 // x, [1, 0, 2])

"""Depth-sensor models (mine_o3d/sensors/depth.py) on raycast walls: the noise they
add matches their stated formula, and the returns they drop are the ones a
real sensor misses."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from mine_o3d.core.types import Intrinsics
from mine_o3d.sensors.depth import PRESETS, sense, sensor

INTR = Intrinsics.from_hfov(320, 240, 70.0)


def wall_depth(z: float, tilt_deg: float = 0.0) -> np.ndarray:
    """Raycast z-depth of a large wall ``z`` metres ahead, turned ``tilt_deg`` about the camera's y axis."""
    wall = o3d.geometry.TriangleMesh.create_box(200.0, 200.0, 0.01).translate((-100.0, -100.0, 0.0))
    a = np.radians(tilt_deg)
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    wall.rotate(rot, center=(0, 0, 0)).translate((0, 0, z))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(wall))
    rays = scene.create_rays_pinhole(INTR.matrix, np.eye(4), INTR.width, INTR.height)
    t = scene.cast_rays(rays)["t_hit"].numpy()
    return np.where(np.isfinite(t), t, 0.0).astype(np.float32)


@pytest.mark.parametrize("name", [n for n in PRESETS if n != "ideal"])
def test_noise_at_a_fronto_parallel_wall_matches_the_formula(name):
    model = PRESETS[name]
    lo, hi = model.min_range_m, model.max_range_m
    for z in np.linspace(lo + 0.3 * (hi - lo) / 3, hi * 0.8, 3):
        depth = wall_depth(float(z))
        got = sense(model, depth, INTR.matrix, np.random.default_rng(1))
        kept = got[got > 0]
        assert kept.size > 0.8 * depth.size  # a wall square to the camera returns almost everywhere
        want = float(model.std_m(z, INTR.fx))
        assert np.std(kept - depth[got > 0]) == pytest.approx(want, rel=0.1), (name, z)


def test_disparity_noise_grows_with_z_squared():
    m = PRESETS["structured_light"]
    assert m.std_m(4.0, 500.0) == pytest.approx(4 * m.std_m(2.0, 500.0))


def test_ideal_is_the_raycast_depth():
    d = wall_depth(3.0)
    np.testing.assert_array_equal(sense(PRESETS["ideal"], d, INTR.matrix, np.random.default_rng(0)), d)


def test_range_limits_and_grazing_angles_drop_returns():
    m = sensor("active_stereo", dropout=0.0)
    near = sense(m, wall_depth(0.2), INTR.matrix, np.random.default_rng(0))
    far = sense(m, wall_depth(12.0), INTR.matrix, np.random.default_rng(0))
    assert not near.any() and not far.any()
    steep = sense(m, wall_depth(3.0, tilt_deg=80.0), INTR.matrix, np.random.default_rng(0))
    square = sense(m, wall_depth(3.0, tilt_deg=10.0), INTR.matrix, np.random.default_rng(0))
    assert np.mean(steep > 0) < 0.5 * np.mean(square > 0)


def test_depth_edges_get_flying_pixels_and_dropouts():
    d = wall_depth(4.0)
    d[:, : INTR.width // 2] = 2.0  # a step: near on the left, far on the right
    m = sensor("time_of_flight", range_std_m=0.0, range_std_per_m=0.0, dropout=0.0)
    got = sense(m, d, INTR.matrix, np.random.default_rng(0))
    band = got[:, INTR.width // 2 - 1 : INTR.width // 2 + 1]
    assert np.mean(band == 0) > 0.05  # dropped at the edge
    between = (band > 2.01) & (band < 3.99)
    assert between.any()  # flying pixels between the two surfaces
    away = got[:, 10 : INTR.width // 2 - 10]
    assert np.all((away == 0) | (np.abs(away - 2.0) < 1e-6))  # no flying pixels away from the edge


def test_dark_surfaces_lose_returns_only_with_rgb():
    d = wall_depth(2.0)
    dark = np.zeros((*d.shape, 3), np.uint8)
    m = sensor("time_of_flight", dropout=0.0)
    lit = sense(m, d, INTR.matrix, np.random.default_rng(0), np.full_like(dark, 200))
    black = sense(m, d, INTR.matrix, np.random.default_rng(0), dark)
    assert np.mean(black > 0) < np.mean(lit > 0) - 0.5


def test_the_same_seed_gives_the_same_depth():
    d = wall_depth(3.0)
    for name in PRESETS:
        a = sense(PRESETS[name], d, INTR.matrix, np.random.default_rng(7))
        b = sense(PRESETS[name], d, INTR.matrix, np.random.default_rng(7))
        np.testing.assert_array_equal(a, b)
        assert np.all(np.isfinite(a)) and a.dtype == np.float32


def test_a_walk_with_a_sensor_keeps_the_raycast_depth_in_depth_gt(tmp_path):
    import copy

    from mine_o3d.config import parse_config
    from mine_o3d.dataset.outdir import check_target
    from mine_o3d.run.pipeline import run
    from tests.helpers import TINY

    cfg = copy.deepcopy(TINY)
    cfg["trajectory"]["frames"] = 2
    run(parse_config(copy.deepcopy(cfg)), tmp_path / "ideal")
    cfg["camera"]["depth_sensor"] = {"model": "active_stereo", "dropout": 0.1}
    for name in ("a", "b"):
        run(parse_config(copy.deepcopy(cfg)), tmp_path / name)
    ideal, a, b = (tmp_path / p / "scenes" / "scene_000" for p in ("ideal", "a", "b"))
    for f in ("000000.png", "000001.png"):
        assert (a / "depth_gt" / f).read_bytes() == (ideal / "depth" / f).read_bytes()
        assert (a / "labels" / f).read_bytes() == (ideal / "labels" / f).read_bytes()
        assert (a / "depth" / f).read_bytes() != (ideal / "depth" / f).read_bytes()
        assert (a / "depth" / f).read_bytes() == (b / "depth" / f).read_bytes()  # seeded
    import cv2

    sensed = cv2.imread(str(a / "depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    truth = cv2.imread(str(a / "depth_gt" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert 0.1 < np.mean((sensed == 0) & (truth > 0)) < 0.6  # dropout 0.1 plus range, grazing and edge losses
    check_target(tmp_path / "a", overwrite=True)  # depth_gt/ is in the manifest: --overwrite may replace it
    import json

    cam = json.loads((a / "camera.json").read_text())
    assert cam["depth_sensor"]["model"] == "active_stereo" and cam["depth_sensor"]["dropout"] == 0.1


def facing_reference(z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """|cos| between each pixel's ray and the normal of the depth map, in float64 from its (rows, cols, 3)
    back-projected points (np.gradient, np.cross): what the sensor's grazing rule is defined by."""
    rows, cols = np.indices(z.shape, dtype=np.float64)
    ray = np.stack([(cols + 0.5 - K[0, 2]) / K[0, 0], (rows + 0.5 - K[1, 2]) / K[1, 1], np.ones_like(rows)], -1)
    n = np.cross(np.gradient(ray * z[..., None], axis=1), np.gradient(ray * z[..., None], axis=0))
    norm = np.linalg.norm(n, axis=-1) * np.linalg.norm(ray, axis=-1)
    return np.abs(np.einsum("ijk,ijk->ij", n, ray)) / np.maximum(norm, 1e-300)


@pytest.mark.parametrize("tilt", [0.0, 40.0, 70.0, 85.0])
def test_the_grazing_rule_is_the_depth_maps_normal(tilt):
    from mine_o3d.sensors.depth import _facing

    d = wall_depth(3.0, tilt_deg=tilt).astype(np.float64)
    d[100:140, 50:120] = 1.5  # a box in front: steps and edges
    cos_ref = facing_reference(d, INTR.matrix)
    for grazing in (60.0, 75.0, 80.0):
        c = np.cos(np.radians(grazing))
        got = _facing(d.astype(np.float32), INTR.matrix, c)
        clear = np.abs(cos_ref - c) > 1e-4  # float32 may tip a pixel within 1e-4 of the threshold
        assert np.array_equal(got[clear], cos_ref[clear] >= c), (tilt, grazing)
        assert np.mean(got != (cos_ref >= c)) < 1e-3


def test_each_loss_drops_its_share():
    d = wall_depth(2.0)
    m = sensor("time_of_flight", dropout=0.2, edge_dropout=0.0, flying=0.0)
    kept = sense(m, d, INTR.matrix, np.random.default_rng(3)) > 0
    share, n = kept[d > 0].mean(), (d > 0).sum()
    assert abs(share - 0.8) < 4 * np.sqrt(0.16 / n)  # a Bernoulli(0.8) per pixel
    dark = sense(sensor("time_of_flight", dropout=0.0, dark_dropout=0.3), d, INTR.matrix, np.random.default_rng(4),
                 np.zeros((*d.shape, 3), np.uint8)) > 0
    assert abs(dark[d > 0].mean() - 0.7) < 4 * np.sqrt(0.21 / n)


def test_a_rare_loss_drops_its_share_too():
    d = wall_depth(2.0)
    n = (d > 0).sum()
    for p in (0.002, 0.02, 0.049):  # below 5 %: a binomial count of pixels, then which
        m = sensor("time_of_flight", dropout=p, edge_dropout=0.0, flying=0.0)
        lost = np.mean(sense(m, d, INTR.matrix, np.random.default_rng(5))[d > 0] == 0)
        assert abs(lost - p) < 4 * np.sqrt(p * (1 - p) / n), p


def test_the_flying_pixels_bounds_are_the_hits_around_them():
    import cv2

    from mine_o3d.sensors.depth import _sides

    rng = np.random.default_rng(2)
    z = rng.uniform(1.0, 5.0, (60, 80)).astype(np.float32)
    hit = rng.random(z.shape) > 0.2
    z[~hit] = 0.0
    at = rng.random(z.shape) > 0.7
    at[0, :] = at[-1, :] = at[:, 0] = at[:, -1] = True  # the borders too
    lo, hi = _sides(z, hit, at)
    kernel = np.ones((3, 3), np.uint8)
    np.testing.assert_array_equal(lo, cv2.erode(np.where(hit, z, np.float32(np.inf)), kernel)[at])
    np.testing.assert_array_equal(hi, cv2.dilate(np.where(hit, z, np.float32(0.0)), kernel)[at])

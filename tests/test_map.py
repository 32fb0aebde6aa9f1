"""Mapping experiments (python -m mine_o3d.map): TSDF fusion of the mapping
walk scored against the exported meshes, drifting poses, ATE/RPE against evo,
and the CLI's files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import yaml

from mine_o3d.config import parse_config
from mine_o3d.core.classes import BY_NAME
from mine_o3d.mapping.dataset import load_scene
from mine_o3d.mapping.metrics import score
from mine_o3d.mapping.poses import Drift, ate_rmse, drifted, rpe, rpe_distance, rpe_table, write_tum
from mine_o3d.mapping.run import MapOptions, map_scene
from mine_o3d.mapping.semantic import class_colors
from mine_o3d.run.pipeline import run

ROOT = Path(__file__).resolve().parents[1]
MAPPING_FRAMES = 40  # 2 s of the bundled mapping walk at 20 fps


@pytest.fixture(scope="module")
def mapping_dataset(tmp_path_factory):
    """The first 40 frames of trajectories/mapping.yaml, labels and depth only (no RGB: fast)."""
    data = yaml.safe_load((ROOT / "trajectories" / "mapping.yaml").read_text())
    data["trajectory"]["frames"] = MAPPING_FRAMES
    data["outputs"]["rgb"] = False
    out = tmp_path_factory.mktemp("mapping") / "out"
    run(parse_config(data), out)
    return out


@pytest.fixture(scope="module")
def scene(mapping_dataset):
    return load_scene(mapping_dataset, "scene_000")


@pytest.fixture(scope="module")
def gt_map(scene):
    return map_scene(scene, MapOptions(voxel=0.05, sensor="ideal"))


def test_ideal_depth_with_gt_poses_lands_on_the_meshes(gt_map):
    m, voxel = gt_map.metrics, 0.05
    assert m["tau_m"] == pytest.approx(2 * voxel)
    assert m["accuracy_m"]["median"] < voxel / 2
    assert m["completeness_m"]["median"] < voxel / 2
    assert m["recall"] >= 0.9 and m["precision"] >= 0.9
    assert m["fscore"] == pytest.approx(2 * m["precision"] * m["recall"] / (m["precision"] + m["recall"]))
    assert m["semantic_accuracy"] > 0.9
    assert "ate_rmse_m" not in m
    assert len(gt_map.errors) == m["fused_points"] and np.all(np.isfinite(gt_map.errors))


def test_semantic_accuracy_per_class_scores_each_vote_against_the_nearest_gt_class(gt_map, scene):
    per_class, m = gt_map.metrics["semantic_accuracy_per_class"], gt_map.metrics
    assert len(gt_map.classes) == m["fused_points"] and set(per_class) >= {"floor", "wall", "roof"}
    for name in ("floor", "wall", "roof"):
        assert per_class[name]["accuracy"] > 0.9, (name, per_class[name])
    voted = sum(v["vertices"] for v in per_class.values())
    assert voted == round(m["semantic_voted_share"] * m["fused_points"])
    overall = sum(v["accuracy"] * v["vertices"] for v in per_class.values()) / voted
    assert overall == pytest.approx(m["semantic_accuracy"], abs=1e-12)
    all_wall = np.where(gt_map.classes > 0, BY_NAME["wall"].id, 0)  # every vote says wall
    pts = np.asarray(gt_map.mesh.vertices)[::50]
    wrong = score(gt_map.mesh, scene.meshes(), pts, m["tau_m"], 0, all_wall)["semantic_accuracy_per_class"]
    assert wrong["wall"]["accuracy"] == 1.0 and wrong["floor"]["accuracy"] == 0.0 and wrong["roof"]["accuracy"] == 0.0


def test_the_walks_depth_sensor_is_fused_from_depth_and_scored_against_depth_gt(scene, gt_map):
    assert (scene.root / "depth_gt").is_dir()
    assert not np.array_equal(scene.depth(0), scene.depth(0, ideal=True))
    m = map_scene(scene, MapOptions(voxel=0.05)).metrics  # depth/: the structured-light sensor's
    assert m["sensor"] == "dataset"
    assert m["accuracy_m"]["median"] > 2 * gt_map.metrics["accuracy_m"]["median"]
    assert m["observed_points"] == gt_map.metrics["observed_points"]  # the truth is the raycast depth either way
    assert m["fscore"] < gt_map.metrics["fscore"]


def test_coverage_is_a_share_of_each_instance_surface(gt_map, scene):
    rows = gt_map.metrics["instances"]
    assert [r["id"] for r in rows] == [rec["id"] for rec, _ in scene.meshes()]
    assert all(0.0 <= r["coverage"] <= 1.0 for r in rows)
    # 2.4 m of walk see part of the floor of a 40 m drive, and not all of it
    floor = next(r for r in rows if r["class"] == "floor")
    assert 0.01 < floor["coverage"] < 0.5
    assert set(gt_map.metrics["coverage_per_class"]) == {r["class"] for r in rows}


@pytest.mark.slow
def test_drift_lowers_the_fscore_monotonically(scene):
    every_2nd = dict(voxel=0.05, sensor="ideal", stride=2)  # 20 frames over the same 2.4 m
    scores = [map_scene(scene, MapOptions(**every_2nd)).metrics["fscore"]]
    for k in (6, 12, 24):  # from a drift the 5 cm voxels resolve (k = 3 moves the F-score by less than 0.005)
        drift = Drift(position_m_per_sqrt_s=0.01 * k, heading_deg_per_sqrt_s=0.3 * k, seed=5)
        m = map_scene(scene, MapOptions(poses="noisy", drift=drift, **every_2nd)).metrics
        assert m["ate_rmse_m"] > 0 and m["rpe"]["trans_rmse_m"] > 0
        scores.append(m["fscore"])
    assert all(a > b + 0.005 for a, b in zip(scores, scores[1:])), scores


def test_drift_is_seeded_and_scales_with_its_rates(scene):
    a = drifted(scene.times, scene.poses, Drift(0.02, 0.5, seed=1))
    b = drifted(scene.times, scene.poses, Drift(0.02, 0.5, seed=1))
    c = drifted(scene.times, scene.poses, Drift(0.02, 0.5, seed=2))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_allclose(a[0], scene.poses[0])
    zero = drifted(scene.times, scene.poses, Drift(0.0, 0.0))
    np.testing.assert_allclose(zero, scene.poses, atol=1e-9)
    for m in a:  # still rigid transforms
        np.testing.assert_allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-12)


def test_ate_of_gt_against_itself_is_zero(scene):
    assert ate_rmse(scene.poses, scene.poses) == 0.0
    assert ate_rmse(scene.poses, scene.poses, align=True) < 1e-9
    r = rpe(scene.poses, scene.poses)
    assert r["trans_rmse_m"] < 1e-12 and r["rot_rmse_deg"] < 1e-5


def test_ate_and_rpe_equal_evo(scene, tmp_path):
    evo_metrics = pytest.importorskip("evo.core.metrics")
    from evo.tools import file_interface

    world = scene.poses.copy()
    world[:, :3, 3] += scene.origin
    est = drifted(scene.times, world, Drift(0.05, 1.0, seed=3))
    write_tum(tmp_path / "gt.txt", scene.times, world, "ground truth")
    write_tum(tmp_path / "est.txt", scene.times, est, "noisy")
    ref = file_interface.read_tum_trajectory_file(str(tmp_path / "gt.txt"))
    got = file_interface.read_tum_trajectory_file(str(tmp_path / "est.txt"))
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, got))
    ours_gt, ours_est = ref.poses_se3, got.poses_se3  # the same 9-decimal poses evo read
    assert ate_rmse(np.array(ours_gt), np.array(ours_est)) == pytest.approx(
        ape.get_statistic(evo_metrics.StatisticsType.rmse), abs=1e-6)
    rel = evo_metrics.RPE(evo_metrics.PoseRelation.translation_part, delta=1, delta_unit=evo_metrics.Unit.frames)
    rel.process_data((ref, got))
    assert rpe(np.array(ours_gt), np.array(ours_est))["trans_rmse_m"] == pytest.approx(
        rel.get_statistic(evo_metrics.StatisticsType.rmse), abs=1e-6)
    for delta in (5, 10):  # longer deltas, translation and rotation: evo_rpe --delta N --delta_unit f --all_pairs
        for relation, key in ((evo_metrics.PoseRelation.translation_part, "trans_rmse_m"),
                              (evo_metrics.PoseRelation.rotation_angle_deg, "rot_rmse_deg")):
            rel = evo_metrics.RPE(relation, delta=delta, delta_unit=evo_metrics.Unit.frames, all_pairs=True)
            rel.process_data((ref, got))
            ours = rpe(np.array(ours_gt), np.array(ours_est), delta)
            assert ours[key] == pytest.approx(rel.get_statistic(evo_metrics.StatisticsType.rmse), abs=1e-6)
            assert ours["pairs"] == len(rel.error)
    got.align(ref, correct_scale=False)  # evo's Umeyama alignment, in place
    ape.process_data((ref, got))
    assert ate_rmse(np.array(ours_gt), np.array(ours_est), align=True) == pytest.approx(
        ape.get_statistic(evo_metrics.StatisticsType.rmse), abs=1e-6)


def _line(n: int, step: float) -> np.ndarray:
    """n poses along world +x, ``step`` metres apart, all with the identity rotation."""
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = step * np.arange(n)
    return poses


def test_rpe_over_distance_is_a_share_of_the_travel():
    gt = _line(60, 0.3)  # 17.7 m in 0.3 m steps
    long = gt.copy()
    long[:, :3, 3] *= 1.01  # every displacement 1 % too long
    r = rpe_distance(gt, long, 1.0)
    assert r["trans_pct"] == pytest.approx(1.0, abs=1e-9) and r["rot_deg_per_m"] == pytest.approx(0.0, abs=1e-6)
    assert r["segments"] == 60 - 4  # from frame i to i + 4 (1.2 m, the first beyond 1 m)
    turning = gt.copy()
    for k, m in enumerate(turning):  # heading drifting 0.5° per metre travelled, positions exact
        a = np.radians(0.5 * 0.3 * k)
        m[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    r = rpe_distance(gt, turning, 10.0)
    assert r["rot_deg_per_m"] == pytest.approx(0.5, rel=1e-6) and r["segments"] == 60 - 34
    assert rpe_distance(gt, long, 20.0) is None  # the path is shorter than that
    assert rpe_distance(np.tile(np.eye(4), (5, 1, 1)), np.tile(np.eye(4), (5, 1, 1)), 1.0) is None  # standing still
    table = rpe_table(gt, long)
    assert [r["delta_frames"] for r in table["frames"]] == [1, 5, 10, 30]
    assert [r["delta_m"] for r in table["metres"]] == [1.0, 10.0]
    assert [r["delta_frames"] for r in rpe_table(gt[:8], long[:8])["frames"]] == [1, 5]


def test_the_cli_writes_a_map_its_metrics_and_report(mapping_dataset, tmp_path, capsys):
    from mine_o3d.cli.map import main

    out = tmp_path / "map"
    argv = [str(mapping_dataset), "--out", str(out), "--poses", "noisy", "--frames", "12", "--no-progress",
            "--sensor", "time_of_flight"]
    assert main(argv) == 0
    assert "frames/s" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["fused.ply", "map.png", "metrics.json", "poses_noisy.txt",
                                                    "report.md", "semantic.ply"]
    m = json.loads((out / "metrics.json").read_text())
    for key in ("accuracy_m", "completeness_m", "precision", "recall", "fscore", "tau_m", "instances",
                "coverage_per_class", "ate_rmse_m", "rpe", "rpe_deltas"):
        assert key in m
    assert m["frames"] == 12 and m["poses"] == "noisy"
    import open3d as o3d

    fused = o3d.io.read_triangle_mesh(str(out / "fused.ply"))
    assert len(fused.triangles) > 1000
    origin = load_scene(mapping_dataset, "scene_000").origin
    assert np.linalg.norm(np.asarray(fused.vertices).mean(0) - origin) < 60  # world coordinates, as the meshes
    from mine_o3d.mapping.poses import read_tum

    semantic = o3d.t.io.read_point_cloud(str(out / "semantic.ply"))  # Open3D's tensor reader keeps class_id
    np.testing.assert_array_equal(semantic.point.positions.numpy(), np.asarray(fused.vertices))
    voted = semantic.point["class_id"].numpy().ravel()
    assert set(np.unique(voted)) >= {7, 8, 9} and voted.min() >= 0
    np.testing.assert_array_equal(semantic.point.colors.numpy(), class_colors(voted))
    assert tuple(class_colors(np.array([8]))[0]) == BY_NAME["wall"].color
    coloured = o3d.io.read_triangle_mesh(str(out / "semantic.ply"))
    np.testing.assert_array_equal(np.asarray(coloured.triangles), np.asarray(fused.triangles))
    assert set(m["semantic_accuracy_per_class"]) >= {"floor", "wall", "roof"}
    times, _ = read_tum(out / "poses_noisy.txt")
    assert len(times) == 12
    assert "F-score" in (out / "report.md").read_text()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(argv) == 2  # an earlier map is kept without --overwrite
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert main(argv + ["--overwrite"]) == 0
    for name in before:  # same input and seed: the same bytes
        assert (out / name).read_bytes() == before[name], name


@pytest.mark.slow
def test_rgbd_odometry_tracks_the_20fps_walk(scene):
    m = map_scene(scene, MapOptions(poses="odometry", frames=12, sensor="ideal")).metrics
    assert m["odometry_failures"] == 0
    assert m["rpe"]["trans_rmse_m"] < 0.03  # the walk moves 6 cm per frame
    assert m["ate_rmse_m"] < 0.1
    assert m["fscore"] > 0.5


def test_depth_at_5000_units_per_metre_reads_in_tum_tools(tmp_path):
    """TUM's scale: camera.depth_scale 5000 with the 13 m it allows, read by Open3D's TUM reader."""
    import open3d as o3d

    from tests.helpers import tiny_config

    cfg = tiny_config(2)
    cfg["camera"].update(depth_scale=5000, max_depth_m=13)
    run(parse_config(cfg), tmp_path / "out")
    png = tmp_path / "out" / "scenes" / "scene_000" / "depth" / "000000.png"
    depth = o3d.io.read_image(str(png))
    h, w = np.asarray(depth).shape
    grey = o3d.geometry.Image(np.full((h, w, 3), 128, np.uint8))
    rgbd = o3d.geometry.RGBDImage.create_from_tum_format(grey, depth, convert_rgb_to_intensity=True)
    got = np.asarray(rgbd.depth)
    want = np.asarray(depth).astype(np.float64) / 5000.0
    near = (want > 0) & (want < 4.0)  # Open3D's TUM reader cuts at 4 m
    assert near.mean() > 0.1
    np.testing.assert_allclose(got[near], want[near], atol=1e-6)
    scene = load_scene(tmp_path / "out", "scene_000")
    assert scene.depth_scale == 5000 and scene.depth(0).max() <= 13.0


def test_mine_o3d_never_imports_evo():
    """evo is GPL: a test-only dependency."""
    for path in (ROOT / "mine_o3d").rglob("*.py"):
        text = path.read_text()
        assert "import evo" not in text and "from evo" not in text, path


def _hot_and_cold(view: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of a BGR view's red end of the error scale (≥ ~2τ) and of its dark purple-blue end (≈ 0)."""
    b, r = view[..., 0].astype(int), view[..., 2].astype(int)
    return (r > 60) & (r > 2 * b), (b > r + 5) & (view.max(axis=2) < 160)


def test_the_map_picture_is_rendered_and_hot_where_the_map_is_off(gt_map, scene, tmp_path):
    import copy

    import cv2

    from mine_o3d.mapping.metrics import gt_scene
    from mine_o3d.mapping.picture import BARS_W, PANEL_W, VIEW_SIZE, _project, write_picture
    from mine_o3d.sensors.render import get_renderer

    from .helpers import TINY

    get_renderer(TINY["camera"]["width"], TINY["camera"]["height"])  # this process renders TINY: the view spawns
    mesh = copy.deepcopy(gt_map.mesh)
    v = np.asarray(mesh.vertices)
    long_axis = int(np.argmax(np.ptp(v[:, :2], axis=0)))
    far_end = v[:, long_axis] > np.percentile(v[:, long_axis], 75)
    v[far_end] += [0.0, 0.0, 0.2]  # a quarter of the map lifted 20 cm (2τ is 10 cm)
    gt, _ = gt_scene(scene.meshes())
    error = gt.compute_distance(o3d.core.Tensor(v.astype(np.float32))).numpy()
    intr, pose = write_picture(tmp_path / "map.png", mesh, error, 0.1, scene.poses[:, :3, 3], None,
                               gt_map.metrics["coverage_per_class"])
    img = cv2.imread(str(tmp_path / "map.png"))
    assert img.shape == (VIEW_SIZE[1], VIEW_SIZE[0] + PANEL_W + BARS_W, 3)
    view = img[:, : VIEW_SIZE[0]]
    assert np.mean(np.any(view < 200, axis=2)) > 0.15  # the map fills the view, on white
    hot, cold = _hot_and_cold(view)
    assert hot.mean() > 0.02 and cold.mean() > 0.1
    lifted, rest = (_project(intr, pose, v[sel].mean(0, keepdims=True))[0] for sel in (far_end, ~far_end))
    for mask, near, other in ((hot, lifted, rest), (cold, rest, lifted)):  # red over the lifted quarter, blue elsewhere
        rows, cols = np.nonzero(mask)
        at = np.array([cols.mean(), rows.mean()])
        assert np.linalg.norm(at - near) < np.linalg.norm(at - other)


def test_gt_scene_takes_the_datasets_category_ids():
    """Classes added in a YAML and clutter are scored by the ids the dataset gave them (not the built-in table)."""
    from mine_o3d.mapping.metrics import _semantic_per_class, gt_scene

    box = o3d.geometry.TriangleMesh.create_box()
    recs = [({"class": "transformer", "category_id": 10}, box), ({"class": "clutter", "category_id": 11}, box)]
    _, cats = gt_scene(recs)
    assert cats.tolist() == [10, 11]
    per = _semantic_per_class(np.array([10, 11, 10]), np.array([10, 11, 11]), {10: "transformer", 11: "clutter"})
    assert per == {"clutter": {"accuracy": 0.5, "vertices": 2}, "transformer": {"accuracy": 1.0, "vertices": 1}}

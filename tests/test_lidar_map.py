"""LiDAR mapping (python -m mine_o3d.map --source lidar): the scans of the
mapping walk accumulated into a point-cloud map, scored against the exported
meshes like a fused depth map; ICP from drifting poses; the CLI's files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import yaml

from mine_o3d.config import parse_config
from mine_o3d.mapping.lidar_map import LidarMapOptions, load_lidar_scene, map_lidar, voxel_average
from mine_o3d.mapping.poses import Drift, read_tum
from mine_o3d.run.pipeline import run

ROOT = Path(__file__).resolve().parents[1]
VOXEL = 0.05
STRONG_DRIFT = Drift(0.2, 4.0, 0)  # m/√s and deg/√s: 0.10 m ATE over these 6 scans


@pytest.fixture(scope="module")
def lidar_walk(tmp_path_factory):
    """The first 12 frames of trajectories/mapping.yaml (6 one-pose scans of its 32-channel LiDAR), meshes only."""
    data = yaml.safe_load((ROOT / "trajectories" / "mapping.yaml").read_text())
    assert data["lidar"]["preset"] == 32
    data["trajectory"]["frames"] = 12
    data["lidar"].update(motion_distortion=False, every=2)  # one-pose scans, each taken at one frame's pose
    data["outputs"] = {"rgb": False, "labels": False, "depth": False, "coco": False, "panoptic": False, "meshes": True}
    out = tmp_path_factory.mktemp("lidar_map") / "out"
    run(parse_config(data), out)
    return out


@pytest.fixture(scope="module")
def scans(lidar_walk):
    return load_lidar_scene(lidar_walk, "scene_000")


def test_gt_poses_map_lands_on_the_meshes(scans):
    m = map_lidar(scans, LidarMapOptions(voxel=VOXEL)).metrics
    assert m["frames"] == 6 and m["sensor"] == "lidar" and m["lidar"] == "32"
    assert m["accuracy_m"]["median"] < VOXEL / 2
    assert m["completeness_m"]["median"] < VOXEL / 2
    assert m["recall"] >= 0.95 and m["precision"] >= 0.95
    assert m["semantic_accuracy"] > 0.95
    assert "ate_rmse_m" not in m
    floor = next(r for r in m["instances"] if r["class"] == "floor")
    assert 0.01 < floor["coverage"] < 1.0


def test_icp_from_drifting_poses_lowers_the_ate(scans):
    noisy = map_lidar(scans, LidarMapOptions(voxel=VOXEL, poses="noisy", drift=STRONG_DRIFT)).metrics
    icp = map_lidar(scans, LidarMapOptions(voxel=VOXEL, poses="noisy", drift=STRONG_DRIFT, icp=True)).metrics
    assert icp["prior_ate_rmse_m"] == pytest.approx(noisy["ate_rmse_m"])
    assert noisy["ate_rmse_m"] > 0.08
    assert icp["ate_rmse_m"] < noisy["ate_rmse_m"] / 2 and icp["fscore"] > noisy["fscore"]
    assert icp["icp_failures"] == 0 and icp["icp_fitness_mean"] > 0.8


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """The first 16 frames of trajectories/mapping.yaml as it is: 8 sweeping scans (timed points) and its IMU."""
    data = yaml.safe_load((ROOT / "trajectories" / "mapping.yaml").read_text())
    data["trajectory"]["frames"] = 16
    data["outputs"] = {"rgb": False, "labels": False, "depth": False, "coco": False, "panoptic": False, "meshes": True}
    out = tmp_path_factory.mktemp("lidar_sweeps") / "out"
    run(parse_config(data), out)
    return load_lidar_scene(out, "scene_000")


def test_deskewing_puts_sweeping_scans_back_on_the_meshes(sweeps):
    assert sweeps.timed
    raw = map_lidar(sweeps, LidarMapOptions(voxel=VOXEL, deskew=False)).metrics
    fixed = map_lidar(sweeps, LidarMapOptions(voxel=VOXEL)).metrics
    assert fixed["deskew"] and not raw["deskew"]
    # one-pose scans land within VOXEL / 2; raw sweeps of a walking, turning head miss by centimetres
    assert fixed["accuracy_m"]["median"] < VOXEL / 10 < raw["accuracy_m"]["median"] / 2
    assert fixed["accuracy_m"]["mean"] < VOXEL / 20 < raw["accuracy_m"]["mean"]
    assert fixed["precision"] > 0.99 > raw["precision"]


def test_deskew_with_drifting_poses_is_no_worse_than_without(sweeps):
    drift = Drift(0.05, 1.0, 3)
    on = map_lidar(sweeps, LidarMapOptions(voxel=VOXEL, poses="noisy", drift=drift, icp=True)).metrics
    off = map_lidar(sweeps, LidarMapOptions(voxel=VOXEL, poses="noisy", drift=drift, icp=True, deskew=False)).metrics
    assert on["fscore"] > off["fscore"] and on["accuracy_m"]["median"] < off["accuracy_m"]["median"] / 2
    assert on["ate_rmse_m"] <= off["ate_rmse_m"] + 0.01  # 8 scans: the poses agree to ICP's centimetre


def test_the_gyroscope_deskews_what_a_drifting_prior_cannot(sweeps):
    drift = Drift(0.1, 3.0, 0)  # 0.95° of heading noise per 0.1 s sweep
    runs = {name: map_lidar(sweeps, LidarMapOptions(voxel=VOXEL, poses="noisy", drift=drift, **kw)).metrics
            for name, kw in (("imu", {}), ("poses", {"imu": False}), ("off", {"deskew": False}))}
    assert runs["imu"]["deskew_rotation"] == "imu" and runs["poses"]["deskew_rotation"] == "poses"
    assert "deskew_rotation" not in runs["off"]
    scans = [sweeps.scan(i, times=True) for i in range(2)]
    t, gyro, lidar_from_imu = sweeps.gyro()
    from mine_o3d.mapping.deskew import GYRO_STEPS, gyro_rotations, period_motions

    truth, _ = period_motions(sweeps.poses, sweeps.times, 0.1)
    from scipy.spatial.transform import Rotation

    for k in range(len(scans)):  # the measured gyroscope's rotation over a sweep is the truth's, to its noise
        rot = gyro_rotations(t, gyro, lidar_from_imu, float(sweeps.times[k]), 0.1)
        assert rot.shape == (GYRO_STEPS + 1, 3, 3)
        err = Rotation.from_matrix(rot[-1]).inv() * Rotation.from_rotvec(truth[k])
        assert np.degrees(err.magnitude()) < 0.02 < np.degrees(np.linalg.norm(truth[k]))
    assert runs["imu"]["accuracy_m"]["median"] < runs["poses"]["accuracy_m"]["median"]
    assert runs["imu"]["accuracy_m"]["median"] < runs["off"]["accuracy_m"]["median"]


def test_gyro_rotations_follow_a_turning_body_through_the_sweep():
    from scipy.spatial.transform import Rotation

    from mine_o3d.mapping.deskew import gyro_rotations

    def world_from_imu(t):  # a body whose rates change within the sweep
        return Rotation.from_euler("ZYX", [0.8 * t + 0.2 * np.sin(5 * t), 0.3 * np.sin(7 * t), 0.1 * np.cos(3 * t)])

    lidar_from_imu = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    t = np.arange(0.0, 1.0, 1 / 2000)
    h = 1e-6
    gyro = np.array([(world_from_imu(x).inv() * world_from_imu(x + h)).as_rotvec() / h for x in t])  # body rates
    rot = gyro_rotations(t, gyro, lidar_from_imu, 0.3, 0.1)
    for j in range(0, len(rot), 20):
        tau = 0.1 * j / (len(rot) - 1)
        imu = (world_from_imu(0.3).inv() * world_from_imu(0.3 + tau)).as_matrix()
        want = lidar_from_imu @ imu @ lidar_from_imu.T  # lidar(start)_from_lidar(start + tau)
        assert np.degrees(Rotation.from_matrix(rot[j].T @ want).magnitude()) < 1e-3


def test_deskew_of_a_known_motion():
    from scipy.spatial.transform import Rotation

    from mine_o3d.mapping.deskew import deskew, period_motions

    # a LiDAR yawing 0.2 rad and moving 0.15 m along x per 0.1 s period; the points of a wall it sees
    start = np.eye(4)
    end = np.eye(4)
    end[:3, :3], end[:3, 3] = Rotation.from_rotvec([0, 0, 0.2]).as_matrix(), [0.15, 0, 0]
    rotvec, trans = period_motions(np.stack([start, end]), np.array([0.0, 0.1]), 0.1)
    np.testing.assert_allclose(rotvec, [[0, 0, 0.2]] * 2, atol=1e-12)
    world = np.array([[5.0, 1.0, 0.3], [4.0, -2.0, 0.0], [3.0, 0.5, -1.0]])
    t = np.array([0.0, 0.05, 0.1])
    s = t / 0.1
    local = [Rotation.from_rotvec([0, 0, 0.2 * k]).inv().apply(p - [0.15 * k, 0, 0]) for k, p in zip(s, world)]
    np.testing.assert_allclose(deskew(np.array(local), t, 0.1, rotvec[0], trans[0]), world, atol=1e-12)
    np.testing.assert_array_equal(deskew(world, np.zeros(3), 0.1, np.zeros(3), np.zeros(3)), world)


def test_voxel_average_is_the_mean_and_the_majority_class():
    pts = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [0.04, 0.02, 0.01], [0.26, 0.0, 0.0]])
    mean, cls = voxel_average(pts, np.array([5, 7, 7, 2]), 0.1)
    np.testing.assert_allclose(mean, [[0.08 / 3, 0.02, 0.05 / 3], [0.26, 0.0, 0.0]])
    assert cls.tolist() == [7, 2]
    _, tie = voxel_average(pts[:2], np.array([9, 4]), 0.1)
    assert tie.tolist() == [4]  # a tie goes to the smaller id


def test_the_cli_writes_a_point_cloud_map(lidar_walk, scans, tmp_path, capsys):
    from mine_o3d.cli.map import main

    out = tmp_path / "map"
    argv = [str(lidar_walk), "--out", str(out), "--source", "lidar", "--poses", "noisy", "--icp", "--frames", "4",
            "--no-progress"]
    assert main(argv) == 0
    assert "LiDAR scans" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["fused.ply", "metrics.json", "poses_icp.txt", "report.md"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["frames"] == 4 and m["icp"] and "ate_rmse_m" in m and "coverage_per_class" in m
    pc = o3d.t.io.read_point_cloud(str(out / "fused.ply"))
    assert len(pc.point.positions) == m["fused_points"] and "class_id" in pc.point
    assert np.linalg.norm(pc.point.positions.numpy().mean(0) - scans.origin) < 60  # world coordinates
    times, poses = read_tum(out / "poses_icp.txt")
    np.testing.assert_array_equal(times, scans.times[:4])
    assert "F-score" in (out / "report.md").read_text()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(argv + ["--overwrite"]) == 0
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # same input and seed: the same bytes


def test_the_depth_maps_are_not_needed_and_lidar_is(lidar_walk, tiny_dataset, tmp_path, capsys):
    from mine_o3d.cli.map import main

    assert not (lidar_walk / "scenes" / "scene_000" / "depth").exists()
    assert main([str(tiny_dataset), "--out", str(tmp_path / "m"), "--source", "lidar"]) == 2
    assert "LiDAR mapping needs a lidar: section" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()

"""KISS-ICP (PyPI kiss-icp, MIT), a state-of-the-art LiDAR odometry, run as a
client on trajectories/mapping.yaml's scans: through the KITTI export
(motion-compensated scans, as KITTI's are; KISS-ICP's KITTI setting, no
deskew) it tracks the drive to ≤ 1 % of the path, scored with our ATE and
evo's; the same scans uncompensated are measurably worse (docs/mapping.md,
"LiDAR odometry")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from mine_o3d.config import parse_config
from mine_o3d.mapping.poses import ate_rmse, read_tum
from mine_o3d.run.pipeline import run

ROOT = Path(__file__).resolve().parents[1]
FRAMES = 300  # 15 s of the walk: 150 scans, 18 m

pytestmark = pytest.mark.slow
pytest.importorskip("kiss_icp")
pytest.importorskip("evo")


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    from mine_o3d.cli.export import main

    data = yaml.safe_load((ROOT / "trajectories" / "mapping.yaml").read_text())
    data["trajectory"]["frames"] = FRAMES
    data["outputs"] = {"rgb": False, "labels": False, "depth": False, "coco": False, "panoptic": False,
                       "meshes": True}
    data.pop("imu")
    root = tmp_path_factory.mktemp("kiss")
    run(parse_config(data), root / "data")
    assert main(["kitti", str(root / "data"), "--out", str(root / "kitti")]) == 0
    return root


def odometry(scans, deskew: bool, times=None) -> np.ndarray:
    """KISS-ICP's poses of ``scans`` with its default configuration (voxel = max range / 100) on one thread."""
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    cfg = KISSConfig()
    cfg.data.deskew = deskew
    cfg.mapping.voxel_size = cfg.data.max_range / 100.0  # the library's own rule (config/parser.py)
    cfg.registration.max_num_threads = 1
    icp = KissICP(cfg)
    poses = []
    for k, xyz in enumerate(scans):
        icp.register_frame(xyz.astype(np.float64), np.zeros(0) if times is None else times[k])
        poses.append(icp.last_pose.copy())
    return np.array(poses)


def test_kiss_icp_tracks_the_drive_to_one_percent(drive):
    from evo.core import metrics
    from evo.core.trajectory import PosePath3D

    from mine_o3d.mapping.lidar_map import load_lidar_scene
    from tests.test_export import read_kitti

    gt, _, calib, scans = read_kitti(drive / "kitti")
    lidar_from_cam0 = np.linalg.inv(np.vstack([calib["Tr"], [0, 0, 0, 1]]))
    cam = np.concatenate([gt, np.tile([[[0, 0, 0, 1.0]]], (len(gt), 1, 1))], axis=1)
    truth = lidar_from_cam0 @ cam @ np.linalg.inv(lidar_from_cam0)  # lidar(0)_from_lidar(k)
    path = float(np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1).sum())
    est = odometry([s[:, :3] for s in scans], deskew=False)
    ate = ate_rmse(truth, est, align=True)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ref, got = PosePath3D(poses_se3=list(truth)), PosePath3D(poses_se3=list(est))
    got.align(ref)
    ape.process_data((ref, got))
    assert ape.get_statistic(metrics.StatisticsType.rmse) == pytest.approx(ate, abs=1e-6)
    assert path > 15 and ate <= 0.01 * path

    scene = load_lidar_scene(drive / "data", "scene_000")  # the timed scans as the walk wrote them
    raw = [scene.scan(i, times=True) for i in range(len(scene.frames))]
    t0, _ = read_tum(scene.root / "lidar_poses.txt")
    assert len(raw) == len(scans) == len(t0)
    uncompensated = ate_rmse(truth, odometry([r[0] for r in raw], deskew=False), align=True)
    assert uncompensated > 1.5 * ate

"""The sweeping LiDAR (mine_o3d/sensors/lidar.py ``sweep``, mine_o3d/products/lidar.py): each column is cast
from the pose at its own time, so a scan at rest is the one-pose scan and a scan taken while moving lies on
the scene once each point is moved by its own time's pose; every return carries that time."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import open3d as o3d
import pytest

from mine_o3d import build_variation
from mine_o3d.config import parse_config
from mine_o3d.config.lidar import PRESETS, Lidar, scan_frame, sweep_starts
from mine_o3d.core.geometry import rot_z
from mine_o3d.core.seeds import STREAM_TRAJECTORY
from mine_o3d.mapping.poses import read_tum
from mine_o3d.run.backends import local
from mine_o3d.scene.trajectory import HeadNoise, WalkClock
from mine_o3d.sensors.lidar import column_times, scan, sweep

from .helpers import run, tiny_config
from .test_lidar import labeller
from .test_lidar_dataset import meshes_scene
from .test_scale import tree_bytes

LIDAR = PRESETS["16"]


def moving(t: np.ndarray, velocity=(3.0, 1.0, 0.2), yaw_rate=2.0, start=(0.5, -1.0, 0.3)) -> np.ndarray:
    """(m, 4, 4) world_from_lidar at times ``t``: constant velocity (m/s) and yaw rate (rad/s) about z."""
    poses = np.repeat(np.eye(4)[None], len(t), axis=0)
    poses[:, :3, 3] = np.asarray(start) + np.outer(t, velocity)
    poses[:, :3, :3] = [rot_z(yaw_rate * s) @ rot_z(0.3) for s in t]
    return poses


def room_gap(world: np.ndarray, instance: np.ndarray) -> np.ndarray:
    """Distance of each world point to the surface of what it hit: the room's walls (id 3, the inside of a
    cube of half size 30 m) or the valve (id 4, a 1 m cube centred at (5.5, 0, 0))."""
    room = np.abs(30.0 - np.abs(world).max(axis=1))
    q = np.abs(world - [5.5, 0.0, 0.0]) - 0.5
    valve = np.abs(np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0))
    return np.where(instance == 4, valve, np.where(instance == 3, room, np.inf))


def test_a_sweep_at_rest_is_the_one_pose_scan():
    lab, pose = labeller(), moving(np.array([0.0]))[0]
    still = sweep(lab, np.repeat(pose[None], LIDAR.azimuths, axis=0), LIDAR)
    once = scan(lab, pose, LIDAR)
    assert set(still) == set(once) | {"time"} and len(once["range"]) == LIDAR.channels * LIDAR.azimuths
    for key, value in once.items():
        assert still[key].dtype == value.dtype and np.array_equal(still[key], value), key


def test_a_moving_sweep_lies_on_the_room_at_each_points_own_time():
    lab, lidar = labeller(), PRESETS["32"]
    col_t, _ = column_times(lidar)
    poses = moving(col_t)
    s = sweep(lab, poses, lidar)
    assert set(np.unique(s["instance"])) == {3, 4}
    col = np.rint(s["time"].astype(np.float64) * lidar.azimuths * lidar.rate_hz).astype(int)
    np.testing.assert_array_equal(s["time"], col_t[col].astype(np.float32))  # the time of the column that fired
    at_own = np.einsum("nij,nj->ni", poses[col, :3, :3], s["xyz"].astype(np.float64)) + poses[col, :3, 3]
    assert room_gap(at_own, s["instance"]).max() < 1e-4
    at_start = s["xyz"].astype(np.float64) @ poses[0, :3, :3].T + poses[0, :3, 3]
    assert np.percentile(room_gap(at_start, s["instance"]), 90) > 0.05  # one pose for all: the scan is distorted


def test_time_grows_with_azimuth_within_one_sweep():
    lidar = Lidar("slow", LIDAR.elevations_deg, 1.0, 0.5, 100.0, rate_hz=4.0)
    s = sweep(labeller(), moving(column_times(lidar)[0]), lidar)
    assert s["time"].dtype == np.float32
    assert s["time"].min() == 0.0 and s["time"].max() < 1.0 / lidar.rate_hz
    azimuth = np.mod(np.degrees(np.arctan2(s["xyz"][:, 1], s["xyz"][:, 0])), 360.0)
    for ring in range(lidar.channels):
        on = s["ring"] == ring
        order = np.argsort(azimuth[on], kind="stable")
        assert np.all(np.diff(s["time"][on][order]) > 0)  # one return per column of a ring, later as it turns
    np.testing.assert_allclose(s["time"], np.rint(azimuth) / (lidar.azimuths * lidar.rate_hz), atol=1e-6)


def test_a_sweep_takes_one_pose_per_column():
    with pytest.raises(ValueError, match="one pose per column"):
        sweep(labeller(), np.repeat(np.eye(4)[None], 10, axis=0), LIDAR)


@pytest.mark.parametrize("rate, frames, fps, count, first_frames", [
    (10.0, 21, 20.0, 10, [0, 2, 4]),  # 1 s of walk: ten whole sweeps, one every second frame
    (10.0, 3, 1.0, 20, [0] * 10 + [1] * 10),  # 2 s at 1 fps: ten sweeps start during each frame
    (3.0, 11, 10.0, 3, [0, 3, 6]),  # the start of scan 1 (1/3 s) falls inside frame 3
    (10.0, 2, 20.0, 0, []),  # 0.05 s of walk: no sweep fits
])
def test_scans_start_on_their_own_clock(rate, frames, fps, count, first_frames):
    starts = sweep_starts(rate, frames, fps)
    assert len(starts) == count and np.all(starts + 1.0 / rate <= (frames - 1) / fps + 1e-12)
    np.testing.assert_array_equal(starts, np.arange(count) / rate)
    assert scan_frame(starts, fps).tolist()[: len(first_frames)] == first_frames


# --- in a dataset -------------------------------------------------------------------------------------------

SWEEP = {"preset": 16, "azimuth_step_deg": 2.0}


def sweep_config(frames: int = 3) -> dict:
    c = tiny_config(frames, fps=4.0)  # 0.25 s frames: 10 Hz scans start 2 or 3 to a frame
    c["lidar"] = dict(SWEEP)
    return c


@pytest.fixture(scope="module")
def sweep_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "out"
    run(parse_config(sweep_config()), out)
    return out


def walk_clock(cfg):
    var = build_variation(cfg, 0)
    return var, WalkClock(cfg.trajectory, var.scene.samples, HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY))


def test_the_walk_clock_is_the_walk_at_frame_times_and_smooth_between():
    var, clock = walk_clock(parse_config(sweep_config(6)))
    np.testing.assert_allclose(clock.world_from_camera(var.walk.times), var.walk.world_from_camera, atol=1e-12)
    t = np.linspace(0.0, var.walk.times[-1], 401)
    p = clock.world_from_camera(t)
    step = np.linalg.norm(np.diff(p[:, :3, :], axis=0), axis=(1, 2))
    assert step.max() < 3 * np.median(step)  # no jump at the frames' boundaries
    np.testing.assert_allclose(np.einsum("nji,njk->nik", p[:, :3, :3], p[:, :3, :3]), np.broadcast_to(np.eye(3),
                               (len(t), 3, 3)), atol=1e-12)


def test_sweeps_are_timed_plys_on_the_meshes(sweep_dataset):
    root = sweep_dataset / "scenes" / "scene_000"
    info = json.loads((root / "lidar.json").read_text())
    assert info["motion_distortion"] is True and info["scans"] == 5 and "every" not in info
    lines = [ln.split() for ln in (root / "lidar.txt").read_text().splitlines() if not ln.startswith("#")]
    assert lines == [[f"{k / 10:.6f}", f"lidar/{k:06d}.ply"] for k in range(5)]
    assert sorted(p.name for p in (root / "lidar").iterdir()) == [f"{k:06d}.ply" for k in range(5)]
    times, poses = read_tum(root / "lidar_poses.txt")
    cfg = parse_config(sweep_config())
    _, clock = walk_clock(cfg)
    mount = np.array(info["camera_from_lidar"])
    np.testing.assert_allclose(times, np.arange(5) / 10.0, atol=1e-12)
    np.testing.assert_allclose(poses, clock.world_from_camera(np.arange(5) / 10.0) @ mount, atol=2e-8)
    np.testing.assert_allclose(poses[0], read_tum(root / "groundtruth.txt")[1][0] @ mount, atol=2e-8)
    rs, _ = meshes_scene(root)
    for k in range(5):
        path = root / "lidar" / f"{k:06d}.ply"
        header = path.read_bytes().split(b"end_header")[0].decode()
        assert header.splitlines()[-1] == "property float time"  # after the one-pose scan's properties
        pc = o3d.t.io.read_point_cloud(str(path))
        xyz, t = pc.point.positions.numpy().astype(np.float64), pc.point["time"].numpy().ravel()
        assert pc.point["time"].dtype == o3d.core.float32 and len(xyz) > 1000
        assert t.min() >= 0.0 and t.max() < 0.1
        own = clock.world_from_camera(times[k] + t.astype(np.float64)) @ mount
        world = np.einsum("nij,nj->ni", own[:, :3, :3], xyz) + own[:, :3, 3]
        gap = np.linalg.norm(rs.compute_closest_points(o3d.core.Tensor(world.astype(np.float32)))["points"].numpy()
                             - world, axis=1)
        assert np.percentile(gap, 99) < 2e-3  # at its own time's pose, every return on an exported mesh
        start = xyz @ poses[k][:3, :3].T + poses[k][:3, 3]
        gap0 = np.linalg.norm(rs.compute_closest_points(o3d.core.Tensor(start.astype(np.float32)))["points"].numpy()
                              - start, axis=1)
        assert np.percentile(gap0, 99) > 10 * np.percentile(gap, 99)  # at the start's pose alone: distorted



def test_a_walk_at_rest_sweeps_the_one_pose_scan(tmp_path):
    c = tiny_config(3, fps=4.0, speed_mps=0.0, step={"bob_vertical_m": 0.0, "bob_lateral_m": 0.0},
                    head={"yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0})
    c["lidar"] = dict(SWEEP)
    run(parse_config(c), tmp_path / "sweep")
    c["lidar"] = dict(SWEEP, motion_distortion=False)
    run(parse_config(c), tmp_path / "once")
    read = [o3d.t.io.read_point_cloud(str(tmp_path / d / "scenes/scene_000/lidar/000000.ply"))
            for d in ("sweep", "once")]
    assert "time" in read[0].point and "time" not in read[1].point
    for key in ("positions", "range", "ring", "instance", "class_id"):
        assert np.array_equal(read[0].point[key].numpy(), read[1].point[key].numpy()), key

def test_two_workers_give_the_same_sweeps(tmp_path):
    cfg = parse_config(sweep_config(9))  # 2 s: 20 sweeps over several units of work
    run(cfg, tmp_path / "one", workers=1)
    s = run(cfg, tmp_path / "two", backend=local.create(2, rgb=False, wait_for_helpers=True))
    assert s.processes == 2
    a, b = (tree_bytes(tmp_path / d) for d in ("one", "two"))
    assert a.keys() == b.keys() and sum("lidar/" in k for k in a) == 20
    assert [k for k in a if a[k] != b[k]] == []


# sha256 of the LiDAR files the one-pose code wrote (before sweeps existed) for ONE_POSE below; a change of the
# scene's geometry changes them too (regenerate them with motion_distortion: false, then)
ONE_POSE_FILES = {
    "lidar/000000.ply": "45a30bf98859ddef8f89b7c290ad7423b8cc300d3945240bb9af23b016de67c1",
    "lidar/000002.ply": "88c93c869af387b1337c7053e62063cb9eeec865e7042334f6e8deaf912a7317",
    "lidar.json": "6bdb284b18816cb7b73e6ca538e6205ac40e696075b7405558230b9d6b9cbe66",
    "lidar.txt": "a2acf214d618de8a9c884fc33a4267f6b1c933ccebc8929aeab3c0b120600bcd",
    "lidar_poses.txt": "0c54016943b1cb3bbecc7dcf765059265dc62bfb76d81bfebcecf801f072caff",
}


def test_without_motion_distortion_the_scans_are_the_one_pose_code_s(tmp_path):
    c = tiny_config(3)
    c["camera"].update(width=64, height=48)
    c["objects"] = []
    c["lidar"] = {"preset": 16, "azimuth_step_deg": 6.0, "every": 2, "motion_distortion": False}
    run(parse_config(c), tmp_path / "o")
    root = tmp_path / "o" / "scenes" / "scene_000"
    got = {rel: hashlib.sha256((root / rel).read_bytes()).hexdigest() for rel in ONE_POSE_FILES}
    assert got == ONE_POSE_FILES
    assert sorted(p.name for p in (root / "lidar").iterdir()) == ["000000.ply", "000002.ply"]

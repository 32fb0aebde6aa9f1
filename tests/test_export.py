"""``python -m mine_o3d.export``, read back by the tools' own readers: rosbags' reader reads every message of
the ROS 2 bag and its images, clouds, IMU samples and poses equal the dataset's files; pycolmap reads the
COLMAP export and its poses equal groundtruth.txt to 1e-9; a reader written from the KITTI odometry devkit's
description reads poses, times, calib and velodyne back."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import yaml

from mine_o3d.cli.export import main
from mine_o3d.config import parse_config
from mine_o3d.core.geometry import matrix_from_quat, se3_inverse_batch
from mine_o3d.dataset.reader import read_json, read_png
from mine_o3d.mapping.poses import read_tum
from mine_o3d.mapping.ros2bag import BASE_FROM_CAMERA, EPOCH_NS
from mine_o3d.mapping.scene_files import read_ply
from tests.helpers import run, tiny_config

FRAMES = 9


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    cfg = tiny_config(FRAMES, fps=20.0)
    cfg["imu"] = {"rate_hz": 100}
    # one-pose scans at every 2nd frame (sweeping ones: test_kitti_pairs_each_sweeping_scan_with_the_frame_at_its_start)
    cfg["lidar"] = {"preset": 16, "azimuth_step_deg": 3.0, "every": 2, "max_range_m": 30, "motion_distortion": False}
    cfg["outputs"] = {"rgb": True, "coco": False, "panoptic": False, "meshes": False}
    out = tmp_path_factory.mktemp("export") / "data"
    run(parse_config(cfg, "tiny"), out)
    return out


def export(fmt, data, out, *extra):
    assert main([fmt, str(data), "--out", str(out), *extra]) == 0
    assert read_json(out / "export.json")["format"] == fmt
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.export.")]  # staging gone
    return out


def stamp(header) -> float:
    return (header.stamp.sec * 10**9 + header.stamp.nanosec - EPOCH_NS) / 1e9


def _pose(p) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = matrix_from_quat(np.array([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]))
    m[:3, 3] = [p.position.x, p.position.y, p.position.z]
    return m


def _transform(t) -> np.ndarray:
    m = np.eye(4)
    r = t.transform.rotation
    m[:3, :3] = matrix_from_quat(np.array([r.x, r.y, r.z, r.w]))
    m[:3, 3] = [t.transform.translation.x, t.transform.translation.y, t.transform.translation.z]
    return m


def read_bag(path):
    """Every message of the bag: {topic: [(log time ns, message)]}, through rosbags' reader."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    out = {}
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    with Reader(path) as reader:
        (static,) = [c for c in reader.connections if c.topic == "/tf_static"]
        assert static.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, ts.deserialize_cdr(raw, conn.msgtype)))
        assert sum(len(v) for v in out.values()) == reader.message_count
    return out


def _check_images(msgs, scene, times):
    """Every image equals its file: rgb8 the PNG's pixels, 32FC1 its depth in metres (NaN for none), 16UC1 and
    mono8 the label PNGs' bytes."""
    scale = read_json(scene / "camera.json")["depth_scale"]
    for topic, folder, enc in (("/camera/color/image_raw", "rgb", "rgb8"),
                               ("/camera/depth/image_raw", "depth", "32FC1"),
                               ("/camera/instances/image_raw", "labels", "16UC1"),
                               ("/camera/classes/image_raw", "classes", "mono8")):
        assert len(msgs[topic]) == FRAMES
        for f, (t, m) in enumerate(msgs[topic]):
            assert m.encoding == enc and m.header.frame_id == "camera" and stamp(m.header) == pytest.approx(times[f])
            want = read_png(scene / folder / f"{f:06d}.png")
            if folder == "rgb":
                want = want[..., ::-1]
            elif folder == "depth":
                want = np.where(want == 0, np.nan, want.astype(np.float32) / np.float32(scale)).astype("<f4")
            assert (m.height, m.width, m.step) == (want.shape[0], want.shape[1], want.nbytes // want.shape[0])
            assert bytes(m.data) == np.ascontiguousarray(want).tobytes(), (topic, f)
            assert t == EPOCH_NS + round(times[f] * 1e9)


def _check_clouds(msgs, scene):
    frames = [int(ln.split()[1][6:12]) for ln in (scene / "lidar.txt").read_text().splitlines()[2:]]
    assert [stamp(m.header) for _, m in msgs["/lidar/points"]] == pytest.approx(read_tum(scene / "lidar_poses.txt")[0])
    for f, (_, m) in zip(frames, msgs["/lidar/points"], strict=True):
        fields = {p.name: (p.offset, p.datatype) for p in m.fields}
        assert list(fields) == ["x", "y", "z", "intensity", "ring", "time", "instance", "class_id"]
        dt = np.dtype({"names": list(fields), "offsets": [o for o, _ in fields.values()],
                       "formats": [{7: "<f4", 4: "<u2", 2: "u1"}[d] for _, d in fields.values()],
                       "itemsize": m.point_step})
        got, ply = np.frombuffer(bytes(m.data), dt), read_ply(scene / "lidar" / f"{f:06d}.ply")
        assert m.header.frame_id == "lidar" and m.width == len(ply) > 100
        for name in ("x", "y", "z", "ring", "instance", "class_id"):
            assert np.array_equal(got[name], ply[name]), name
        assert not got["intensity"].any() and not got["time"].any()


def _check_poses(msgs, scene):
    times, gt = read_tum(scene / "groundtruth.txt")
    for f, (_, m) in enumerate(msgs["/ground_truth/camera_pose"]):
        assert m.header.frame_id == "map" and stamp(m.header) == pytest.approx(times[f])
        assert np.abs(_pose(m.pose) - gt[f]).max() < 1e-12
    static = {t.child_frame_id: _transform(t) for t in msgs["/tf_static"][0][1].transforms}
    assert set(static) == {"camera", "lidar", "imu"}
    lidar_mount = np.array(read_json(scene / "lidar.json")["camera_from_lidar"])
    assert np.abs(static["lidar"] - BASE_FROM_CAMERA @ lidar_mount).max() < 1e-12
    for f, (_, m) in enumerate(msgs["/tf"]):
        (t,) = m.transforms
        assert (t.header.frame_id, t.child_frame_id) == ("map", "base_link")
        assert np.abs(_transform(t) @ static["camera"] - gt[f]).max() < 1e-12  # map → base_link → camera


def _check_imu(msgs, scene):
    lines = (scene / "imu.csv").read_text().splitlines()
    rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    for topic, cols in (("/imu0", slice(7, 13)), ("/imu0/clean", slice(1, 7))):
        got = np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z,
                         m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for _, m in msgs[topic]])
        assert np.array_equal(got, rows[:, cols]), topic
        assert [stamp(m.header) for _, m in msgs[topic]] == pytest.approx(rows[:, 0], abs=1e-9)
        assert all(m.header.frame_id == "imu" and m.orientation_covariance[0] == -1 for _, m in msgs[topic])


def test_rosbags_reads_every_message_back(data, tmp_path):
    bag = export("rosbag", data, tmp_path / "bag")
    assert (bag / "bag.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"
    msgs = read_bag(bag)
    scene = data / "scenes" / "scene_000"
    times = read_tum(scene / "groundtruth.txt")[0]
    assert {k: len(v) for k, v in msgs.items()} == {
        "/tf_static": 1, "/tf": FRAMES, "/ground_truth/camera_pose": FRAMES, "/camera/color/image_raw": FRAMES,
        "/camera/color/camera_info": FRAMES, "/camera/depth/image_raw": FRAMES, "/camera/depth/camera_info": FRAMES,
        "/camera/instances/image_raw": FRAMES, "/camera/classes/image_raw": FRAMES, "/lidar/points": 5,
        "/imu0": 41, "/imu0/clean": 41}
    _check_images(msgs, scene, times)
    _check_clouds(msgs, scene)
    _check_poses(msgs, scene)
    _check_imu(msgs, scene)
    info = msgs["/camera/color/camera_info"][0][1]
    cam = read_json(scene / "camera.json")
    assert info.distortion_model == "plumb_bob" and not np.any(info.d) and len(info.d) == 5
    assert np.array_equal(np.array(info.k).reshape(3, 3), np.array(cam["opencv"]["K"]))


def test_pycolmap_reads_the_colmap_export(data, tmp_path):
    import pycolmap
    out = export("colmap", data, tmp_path / "colmap")
    rec = pycolmap.Reconstruction(str(out / "colmap"))
    times, gt = read_tum(data / "scenes/scene_000/groundtruth.txt")
    assert len(rec.images) == FRAMES and len(rec.cameras) == 1
    cam = rec.cameras[1]
    k = np.array(read_json(data / "scenes/scene_000/camera.json")["K"])
    assert cam.model.name == "PINHOLE" and np.allclose(cam.params, [k[0, 0], k[1, 1], k[0, 2], k[1, 2]], atol=0)
    for image_id, image in rec.images.items():
        f = image_id - 1
        assert image.name == f"rgb/{f:06d}.png" and (out / image.name).read_bytes() == (
            data / "scenes/scene_000" / image.name).read_bytes()
        cfw = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
        world_from_cam = se3_inverse_batch(np.vstack([cfw.matrix(), [0, 0, 0, 1]])[None])[0]
        assert np.abs(world_from_cam - gt[f]).max() < 1e-9


def read_kitti(folder):
    """The KITTI odometry devkit's files: poses (n, 3, 4) from 12 numbers a line, times (n,), calib {key: (3, 4)}
    from ``KEY: 12 numbers`` lines, velodyne scans as float32 (m, 4) x y z reflectance."""
    poses = np.loadtxt(folder / "poses.txt").reshape(-1, 3, 4)
    times = np.loadtxt(folder / "times.txt")
    calib = {}
    for line in (folder / "calib.txt").read_text().splitlines():
        key, values = line.split(":", 1)
        calib[key] = np.array(values.split(), dtype=np.float64).reshape(3, 4)
    scans = [np.fromfile(p, dtype=np.float32).reshape(-1, 4) for p in sorted((folder / "velodyne").glob("*.bin"))]
    return poses, times, calib, scans


def test_kitti_layout_reads_back(data, tmp_path):
    out = export("kitti", data, tmp_path / "kitti")
    poses, times, calib, scans = read_kitti(out)
    scene = data / "scenes/scene_000"
    t, gt = read_tum(scene / "groundtruth.txt")
    frames = list(range(0, FRAMES, 2))  # the scanned frames (lidar.every 2)
    assert [int(x) for x in (out / "frames.txt").read_text().split()] == frames
    rel = se3_inverse_batch(gt[:1])[0] @ gt[frames]
    assert np.abs(poses - rel[:, :3, :4]).max() < 1e-9 and np.allclose(poses[0], np.eye(4)[:3])
    assert np.allclose(times, t[frames] - t[0], atol=1e-9)
    k = np.array(read_json(scene / "camera.json")["opencv"]["K"])
    assert set(calib) == {"P0", "P1", "P2", "P3", "Tr"}
    assert all(np.allclose(calib[p], np.hstack([k, np.zeros((3, 1))]), atol=1e-9) for p in ("P0", "P1", "P2", "P3"))
    mount = np.array(read_json(scene / "lidar.json")["camera_from_lidar"])
    assert np.allclose(calib["Tr"], mount[:3], atol=1e-12)
    assert len(scans) == len(frames)
    for f, scan in zip(frames, scans):
        ply = read_ply(scene / "lidar" / f"{f:06d}.ply")
        assert np.array_equal(scan[:, :3], np.stack([ply["x"], ply["y"], ply["z"]], axis=1)) and not scan[:, 3].any()
    for i, f in enumerate(frames):
        assert (out / "image_2" / f"{i:06d}.png").read_bytes() == (scene / "rgb" / f"{f:06d}.png").read_bytes()


def test_an_earlier_export_is_replaced_only_when_asked(data, tmp_path, capsys):
    out = export("kitti", data, tmp_path / "k")
    assert main(["transforms", str(data), "--out", str(out)]) == 2
    assert "holds an earlier export; pass --overwrite" in capsys.readouterr().err
    export("transforms", data, out, "--overwrite")
    assert (out / "transforms.json").is_file() and not (out / "poses.txt").exists()


def test_a_lens_goes_into_camera_info(tmp_path):
    """camera.distortion → CameraInfo's plumb_bob D, in OpenCV's order, beside the integer-centre K."""
    cfg = tiny_config(2)
    cfg["camera"]["distortion"] = [-0.1, 0.02, 0.001, -0.002, 0.0]
    cfg["outputs"] = {"coco": False, "panoptic": False, "meshes": False}
    run(parse_config(cfg, "tiny"), tmp_path / "data")
    msgs = read_bag(export("rosbag", tmp_path / "data", tmp_path / "bag"))
    (_, info), _ = msgs["/camera/depth/camera_info"]
    assert info.distortion_model == "plumb_bob" and list(info.d) == cfg["camera"]["distortion"]
    assert "/camera/color/image_raw" not in msgs and "/lidar/points" not in msgs  # what the walk did not write
    assert (info.width, info.height) == (128, 96)


def test_without_rosbags_the_bag_export_says_what_to_install(data, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rosbags.rosbag2", None)  # an interpreter without rosbags
    assert main(["rosbag", str(data), "--out", str(tmp_path / "bag")]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "pip install 'mine_o3d[export]'" in line
    assert list(tmp_path.iterdir()) == []


def sweeping_walk(tmp_path, rate_hz, frames=6):
    cfg = tiny_config(frames, fps=20.0)
    cfg["lidar"] = {"preset": 16, "azimuth_step_deg": 6.0, "max_range_m": 30, "rate_hz": rate_hz}  # sweeps: the default
    cfg["outputs"] = {"rgb": True, "coco": False, "panoptic": False, "meshes": False}
    config = parse_config(cfg, "tiny")
    run(config, tmp_path / "data")
    return tmp_path / "data", config


def test_kitti_refuses_a_lidar_whose_scans_start_between_frames(tmp_path, capsys):
    data, _ = sweeping_walk(tmp_path, 15)  # scans start every 1/15 s, frames every 1/20 s
    assert main(["kitti", str(data), "--out", str(tmp_path / "k")]) == 2
    assert "between frames, but KITTI's layout pairs each scan with an image" in capsys.readouterr().err
    assert not (tmp_path / "k").exists()
    bag = export("rosbag", data, tmp_path / "bag")  # the bag takes it, each point timed
    clouds = read_bag(bag)["/lidar/points"]
    assert clouds and len(clouds) == len(read_tum(data / "scenes/scene_000/lidar_poses.txt")[0])


def test_kitti_pairs_each_sweeping_scan_with_the_frame_at_its_start(tmp_path):
    from mine_o3d.core.seeds import STREAM_TRAJECTORY
    from mine_o3d.scene.trajectory import HeadNoise, WalkClock
    from mine_o3d.scene.variation import build_variation

    data, cfg = sweeping_walk(tmp_path, 10, frames=8)  # scans start at frames 0, 2, 4
    scene = data / "scenes/scene_000"
    st, sp = read_tum(scene / "lidar_poses.txt")
    t, gt = read_tum(scene / "groundtruth.txt")
    poses, times, calib, scans = read_kitti(export("kitti", data, tmp_path / "k"))
    frames = [int(x) for x in (tmp_path / "k" / "frames.txt").read_text().split()]
    assert frames == [0, 2, 4][: len(st)] and len(frames) >= 2 and np.allclose(t[frames], st, atol=1e-9)
    rel = se3_inverse_batch(gt[:1])[0] @ gt[frames]
    assert np.abs(poses - rel[:, :3, :4]).max() < 1e-9
    # against the exact pose of every column (the walk's own clock, as the LiDAR cast them)
    clock = WalkClock(cfg.trajectory, build_variation(cfg, 0).scene.samples, HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY))
    mount = np.vstack([calib["Tr"], [0, 0, 0, 1]])
    for k, scan in enumerate(scans):
        ply = read_ply(scene / "lidar" / f"{k:06d}.ply")
        raw = np.stack([ply["x"], ply["y"], ply["z"]], axis=1).astype(np.float64)
        cols = clock.world_from_camera(st[k] + ply["time"].astype(np.float64), mount)
        start = np.linalg.inv(clock.world_from_camera(np.array([st[k]]), mount)[0])
        exact = np.einsum("ij,njk,nk->ni", start[:3, :3], cols[:, :3, :3], raw)
        exact += np.einsum("ij,nj->ni", start[:3, :3], cols[:, :3, 3]) + start[:3, 3]
        err, moved = np.linalg.norm(scan[:, :3] - exact, axis=1), np.linalg.norm(raw - exact, axis=1)
        assert moved.max() > 0.02  # the head moved during the sweep
        assert err.max() < 0.01 and err.max() < moved.max() / 20, (err.max(), moved.max())

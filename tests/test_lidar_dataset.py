"""LiDAR scans in a dataset (the ``lidar:`` section): PLY files Open3D reads,
whose returns lie on the exported meshes and carry their labels, poses that
are the camera's through the extrinsic, listed in the manifest; off, nothing
changes."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest

from mine_o3d.config import parse_config, resolved_dict
from mine_o3d.config.lidar import HELMET
from mine_o3d.dataset.records import read_file_list
from mine_o3d.dataset.writers.lidar import scan_ply
from mine_o3d.mapping.poses import read_tum
from mine_o3d.run.pipeline import config_key

from .helpers import run, tiny_config

LIDAR = {"preset": 16, "azimuth_step_deg": 2.0, "every": 2, "motion_distortion": False}  # one-pose scans
# (sweeping scans: tests/test_lidar_sweep.py)


@pytest.fixture(scope="module")
def lidar_dataset(tmp_path_factory):
    c = tiny_config(5)
    c["lidar"] = LIDAR
    out = tmp_path_factory.mktemp("lidar") / "out"
    run(parse_config(c), out)
    return out


def meshes_scene(root):
    """A RaycastingScene of the scene's exported meshes (world frame, float32 near the origin) and each
    geometry's (instance id, class name)."""
    index = json.loads((root / "meshes" / "instances.json").read_text())
    rs, ids = o3d.t.geometry.RaycastingScene(), []
    for rec in index["instances"]:
        rs.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(str(root / rec["file"]))))
        ids.append((rec["id"], rec["class"]))
    return rs, ids


def test_scans_are_plys_on_the_meshes_with_their_labels(lidar_dataset):
    root = lidar_dataset / "scenes" / "scene_000"
    info = json.loads((root / "lidar.json").read_text())
    assert info["channels"] == 16 and info["azimuths"] == 180 and info["scans"] == 3 and info["every"] == 2
    times, poses = read_tum(root / "lidar_poses.txt")
    gt_times, gt = read_tum(root / "groundtruth.txt")
    np.testing.assert_array_equal(times, gt_times[[0, 2, 4]])
    np.testing.assert_allclose(poses, gt[[0, 2, 4]] @ np.array(info["camera_from_lidar"]), atol=2e-8)
    np.testing.assert_array_equal(np.array(info["camera_from_lidar"]), HELMET)
    rs, ids = meshes_scene(root)
    classes = {c["name"]: c["id"] for c in json.loads((lidar_dataset / "dataset.json").read_text())["classes"]}
    assert sorted(p.name for p in (root / "lidar").iterdir()) == ["000000.ply", "000002.ply", "000004.ply"]
    for k, f in enumerate((0, 2, 4)):
        pc = o3d.t.io.read_point_cloud(str(root / "lidar" / f"{f:06d}.ply"))
        xyz = pc.point.positions.numpy().astype(np.float64)
        rng, ring = pc.point["range"].numpy().ravel(), pc.point["ring"].numpy().ravel()
        inst, cls = pc.point["instance"].numpy().ravel(), pc.point["class_id"].numpy().ravel()
        assert len(xyz) > 1000 and ring.min() >= 0 and ring.max() == 15
        np.testing.assert_allclose(np.linalg.norm(xyz, axis=1), rng, rtol=1e-5)
        assert np.all((rng >= info["min_range_m"]) & (rng <= info["max_range_m"]))
        world = xyz @ poses[k][:3, :3].T + poses[k][:3, 3]
        near = rs.compute_closest_points(o3d.core.Tensor(world.astype(np.float32)))
        gap = np.linalg.norm(near["points"].numpy() - world, axis=1)
        assert np.percentile(gap, 99) < 2e-3  # every return on an exported mesh
        gid = near["geometry_ids"].numpy()
        clear = gap < 1e-3
        match = np.array([ids[g][0] for g in gid[clear]]) == inst[clear]
        assert match.mean() > 0.97  # the nearest mesh is the instance hit (edges and contacts aside)
        for i, c in {ids[g] for g in gid}:
            assert np.all(cls[inst == i] == classes[c])


def test_the_manifest_lists_every_lidar_file(lidar_dataset):
    files = set(read_file_list(lidar_dataset))
    on_disk = {p.relative_to(lidar_dataset).as_posix() for p in lidar_dataset.rglob("*") if p.is_file()}
    assert on_disk == files | {"dataset.json", "files.sha256"}
    lidar = {f for f in files if "lidar" in f}
    assert lidar == {f"scenes/scene_000/{n}" for n in ("lidar.json", "lidar_poses.txt", "lidar.txt",
                                                        "lidar/000000.ply", "lidar/000002.ply", "lidar/000004.ply")}


def test_without_lidar_nothing_changes(tmp_path):
    base = tiny_config(2)
    off = dict(base, lidar=None)
    assert resolved_dict(parse_config(off)) == resolved_dict(parse_config(base))
    assert config_key(parse_config(off)) == config_key(parse_config(base))
    run(parse_config(base), tmp_path / "a")
    run(parse_config(off), tmp_path / "b")
    man = [json.loads((tmp_path / d / "dataset.json").read_text()) for d in "ab"]
    listed = [read_file_list(tmp_path / d) for d in "ab"]
    assert "lidar" not in man[0]["config"] and listed[0] == listed[1]  # every file but dataset.json, byte for byte
    assert not [f for f in listed[0] if "lidar" in f]
    assert (tmp_path / "a" / "files.sha256").read_bytes() == (tmp_path / "b" / "files.sha256").read_bytes()
    for rel in listed[0]:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


def test_a_configured_extrinsic_moves_the_scans(tmp_path):
    c = tiny_config(2)
    c["lidar"] = dict(LIDAR, every=1, extrinsic=np.eye(4).tolist())  # the LiDAR frame on the camera's
    run(parse_config(c), tmp_path / "o")
    root = tmp_path / "o" / "scenes" / "scene_000"
    _, poses = read_tum(root / "lidar_poses.txt")
    _, gt = read_tum(root / "groundtruth.txt")
    np.testing.assert_allclose(poses, gt, atol=1e-9)
    # the LiDAR's z (its spin axis) is now the camera's forward: it sweeps the tunnel's cross-section
    rng = o3d.t.io.read_point_cloud(str(root / "lidar" / "000001.ply")).point["range"].numpy()
    assert len(rng) > 1000 and rng.max() < 8.0


def test_an_empty_scan_is_a_ply_open3d_reads(tmp_path):
    empty = {"xyz": np.zeros((0, 3), np.float32), "range": np.zeros(0, np.float32), "ring": np.zeros(0, np.uint16),
             "instance": np.zeros(0, np.uint16), "class_id": np.zeros(0, np.uint8)}
    (tmp_path / "e.ply").write_bytes(scan_ply(empty))
    pc = o3d.t.io.read_point_cloud(str(tmp_path / "e.ply"))
    assert len(pc.point.positions) == 0


@pytest.mark.parametrize("lidar, n_channels, elevations", [
    ({"preset": 64}, 64, (-24.9, 2.0)),
    ({"elevations_deg": [-10.0, 0.0, 10.0]}, 3, (-10.0, 10.0)),
    ({"vertical_fov_deg": [-20.0, 20.0], "channels": 5}, 5, (-20.0, 20.0)),
])
def test_the_channels_come_from_one_source(lidar, n_channels, elevations):
    from mine_o3d.config.lidar import sensor_of

    c = tiny_config(2)  # a sweep (the default) needs a walk at least as long as itself
    c["lidar"] = lidar
    s = sensor_of(parse_config(c).lidar)
    assert s.channels == n_channels and (s.elevations_deg[0], s.elevations_deg[-1]) == elevations

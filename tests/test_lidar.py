"""The spinning LiDAR (mine_o3d/sensors/lidar.py): its rings and elevations are the
preset's, its returns carry the labels of what they hit, and its scans are
PLY files Open3D reads with every attribute."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from mine_o3d.config.lidar import HELMET, PRESETS
from mine_o3d.core.types import Intrinsics, Scene, SceneObject
from mine_o3d.dataset.writers.lidar import write_scan_ply
from mine_o3d.scene.primitives import box
from mine_o3d.sensors.lidar import directions, scan
from mine_o3d.sensors.raycast import Labeller

from .helpers import looking_along_x


def room() -> Scene:
    """A 60 m cube of roof (id 3) around the origin and a 1 m valve cube (id 4) whose front face is x = 5."""
    objects = (SceneObject(3, "roof", "roof", box((30.0, 30.0, 30.0), (0.0, 0.0, 0.0))),  # half sizes
               SceneObject(4, "valve", "valve", box((0.5, 0.5, 0.5), (5.5, 0.0, 0.0))))
    return Scene("room", objects, np.zeros(3), None, None, 0, 0)


def labeller() -> Labeller:
    return Labeller(room(), Intrinsics.from_hfov(8, 8, 90.0), (8, 8), cull_segment=None)


@pytest.mark.parametrize("name", list(PRESETS))
def test_rings_and_elevations_match_the_preset(name):
    lidar = PRESETS[name]
    s = scan(labeller(), np.eye(4), lidar)
    assert len(s["range"]) == lidar.channels * lidar.azimuths  # every ray hits the room
    assert np.array_equal(np.unique(s["ring"]), np.arange(lidar.channels))
    elevation = np.degrees(np.arcsin(s["xyz"][:, 2] / s["range"]))
    np.testing.assert_allclose(elevation, np.array(lidar.elevations_deg)[s["ring"]], atol=1e-3)
    np.testing.assert_allclose(np.linalg.norm(s["xyz"], axis=1), s["range"], rtol=1e-5)
    d, ring = directions(lidar)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0) and np.all(np.diff(ring.astype(int)) >= 0)


def test_returns_carry_the_instance_and_class_they_hit():
    s = scan(labeller(), np.eye(4), PRESETS["64"])
    ahead = (np.abs(np.arctan2(s["xyz"][:, 1], s["xyz"][:, 0])) < np.radians(3)) & (np.abs(s["xyz"][:, 2]) < 0.3)
    assert ahead.sum() > 10
    assert np.all(s["instance"][ahead] == 4) and np.all(s["class_id"][ahead] == 2)  # the valve's front face
    np.testing.assert_allclose(s["xyz"][ahead, 0], 5.0, atol=1e-4)
    assert set(np.unique(s["instance"])) == {3, 4}


def test_the_helmet_mount_puts_the_lidar_above_the_camera_and_level():
    world_from_lidar = looking_along_x((0.0, 0.0, 1.6)) @ HELMET
    np.testing.assert_allclose(world_from_lidar[:3, 3], [0.0, 0.0, 1.72], atol=1e-12)
    np.testing.assert_allclose(world_from_lidar[:3, :3], np.eye(3), atol=1e-12)  # x forward, z up in this world
    s = scan(labeller(), world_from_lidar, PRESETS["16"])
    world = s["xyz"].astype(np.float64) + world_from_lidar[:3, 3]
    on_room = s["instance"] == 3
    np.testing.assert_allclose(np.abs(world[on_room]).max(axis=1), 30.0, atol=1e-3)  # every return on the cube


def test_a_scan_is_a_ply_open3d_reads_with_its_attributes(tmp_path):
    s = scan(labeller(), np.eye(4), PRESETS["32"])
    write_scan_ply(tmp_path / "scan.ply", s)
    pc = o3d.t.io.read_point_cloud(str(tmp_path / "scan.ply"))
    np.testing.assert_array_equal(pc.point.positions.numpy(), s["xyz"])
    for key in ("range", "ring", "instance", "class_id"):
        np.testing.assert_array_equal(pc.point[key].numpy().ravel(), s[key])


def test_a_scan_that_sees_nothing_is_an_empty_ply(tmp_path):
    far = np.eye(4)
    far[:3, 3] = (1000.0, 0.0, 0.0)  # outside the room: every ray misses
    s = scan(labeller(), far, PRESETS["16"])
    assert all(len(v) == 0 for v in s.values()) and s["xyz"].shape == (0, 3)
    write_scan_ply(tmp_path / "empty.ply", s)
    pc = o3d.t.io.read_point_cloud(str(tmp_path / "empty.ply"))
    assert pc.point.positions.shape[0] == 0 and set(pc.point) >= {"range", "ring", "instance", "class_id"}


def test_returns_beyond_the_range_limits_are_dropped():
    lidar = PRESETS["16"]
    near_only = type(lidar)("near", lidar.elevations_deg, lidar.azimuth_step_deg, 0.5, 10.0)
    s = scan(labeller(), np.eye(4), near_only)  # the room's walls are 30 m away; only the valve is within 10 m
    assert len(s["range"]) > 0 and s["range"].max() <= 10.0 and set(np.unique(s["instance"])) == {4}

"""Analytic scenes with known answers for the raycaster wrapper."""

import numpy as np
import open3d as o3d
import pytest

from mine_o3d.label import Labeller, grid_directions
from mine_o3d.types import Intrinsics

from .helpers import box_scene, looking_along_x


def test_box_depth_and_ids_are_exact():
    intr = Intrinsics.from_hfov(64, 48, 90.0)
    lab = Labeller(box_scene(), intr, (64, 48)).cast(looking_along_x())
    wall = lab.instance == 4
    # z-depth to a fronto-parallel plane is the same on every pixel that hits it
    np.testing.assert_allclose(lab.depth[wall], 5.0, atol=1e-5)
    small = lab.instance == 5
    assert lab.depth[small].min() == pytest.approx(2.75, abs=1e-5)
    # the small box's front face (x = 2.75, y in [0.75, 1.25], z in [0.25, 0.75])
    # projects to u in [cx - f·1.25/2.75, cx - f·0.75/2.75]; along the row through
    # its centre, pixel c is on the face iff its centre c + 0.5 is in that range
    f = intr.fx
    v0 = int(np.floor(intr.cy - f * 0.5 / 2.75))
    u_left = intr.cx - f * 1.25 / 2.75
    centres = np.arange(64) + 0.5
    left_of_face = centres < u_left
    assert np.all(lab.instance[v0, left_of_face] == 4)
    first = int(np.argmax(~left_of_face))
    assert lab.instance[v0, first] == 5
    assert lab.depth[v0, first] == pytest.approx(2.75, abs=1e-5)
    assert lab.class_id[wall].max() == 5 and lab.class_id[lab.instance == 5].max() == 2
    assert lab.normals is None


def test_cached_directions_match_open3d_create_rays_pinhole():
    intr = Intrinsics.from_hfov(40, 30, 70.0)
    pose = looking_along_x()
    rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        o3d.core.Tensor(intr.matrix), o3d.core.Tensor(np.linalg.inv(pose)), intr.width, intr.height
    ).numpy()
    ours = grid_directions(intr, 40, 30) @ pose[:3, :3].T
    np.testing.assert_allclose(ours, rays[..., 3:], atol=1e-6)


def test_far_from_origin_labels_identically():
    shift = (3e5, 7e6, 1.2e3)
    intr = Intrinsics.from_hfov(64, 48, 90.0)
    a = Labeller(box_scene(), intr, (64, 48)).cast(looking_along_x())
    b = Labeller(box_scene(shift), intr, (64, 48)).cast(looking_along_x(shift))
    np.testing.assert_array_equal(a.instance, b.instance)
    hit = np.isfinite(a.depth)
    np.testing.assert_allclose(a.depth[hit], b.depth[hit], atol=1e-3 / 2)


def test_coarse_grid_covers_the_same_field_of_view():
    intr = Intrinsics.from_hfov(64, 48, 90.0)
    full = Labeller(box_scene(), intr, (64, 48)).cast(looking_along_x())
    half = Labeller(box_scene(), intr, (32, 24)).cast(looking_along_x())
    # grid cell (r, c) of the half grid has its centre at image pixel corner (2r+1, 2c+1)
    small_full = np.argwhere(full.instance == 5).mean(0) + 0.5
    small_half = (np.argwhere(half.instance == 5).mean(0) + 0.5) * 2
    np.testing.assert_allclose(small_full, small_half, atol=1.0)


def test_normals_only_when_asked():
    intr = Intrinsics.from_hfov(16, 12, 60.0)
    lab = Labeller(box_scene(), intr, (16, 12), normals=True).cast(looking_along_x())
    assert lab.normals.shape == (12, 16, 3)
    np.testing.assert_allclose(np.abs(lab.normals[lab.instance == 4][:, 0]), 1.0, atol=1e-6)

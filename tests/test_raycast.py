"""Analytic scenes with known answers for the raycaster wrapper."""

import numpy as np
import open3d as o3d
import pytest

from mine_o3d.core.types import Intrinsics
from mine_o3d.sensors.raycast import Labeller, grid_directions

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


def distance_to_triangles(p, a, b, c):
    """(n,) float64 exact distance of points p to triangles (a, b, c), all (n, 3)
    (Open3D's compute_distance works in float32 and is ~1 mm off on long thin
    triangles such as a ladder's stile)."""
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    inside = np.ones(len(p), bool)
    edge = np.full(len(p), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(v - u, p - u), n) >= 0
        t = np.clip(np.einsum("ij,ij->i", p - u, v - u) / np.einsum("ij,ij->i", v - u, v - u), 0, 1)
        edge = np.minimum(edge, np.linalg.norm(p - (u + t[:, None] * (v - u)), axis=-1))
    return np.where(inside, np.abs(np.einsum("ij,ij->i", p - a, n)), edge)


@pytest.mark.parametrize("s", [2, 3])
def test_supersampled_depth_back_projects_onto_the_mesh(s):
    """Every supersampled depth pixel, back-projected through its pixel centre
    (+0.5 intrinsics), lies on its label's mesh within the export quantum;
    depth and normals are the centre ray's, so they equal a one-sample cast's."""
    from mine_o3d import build_variation
    from mine_o3d.config import parse_config

    from .helpers import tiny_config

    var = build_variation(parse_config(tiny_config(6)), 0, None)
    scene, intr = var.scene, var.intrinsics
    w, h = intr.width, intr.height
    ss = Labeller(scene, intr, (w, h), supersample=s, normals=True, max_range=60.0)
    one = Labeller(scene, intr, (w, h), normals=True, max_range=60.0)
    meshes = {obj.id: obj.mesh for obj in scene.objects}
    quantum = 1e-3  # depth_scale 1000: the PNG keeps millimetres
    rays = grid_directions(intr, w, h)  # camera frame, z = 1, through (u + 0.5, v + 0.5)
    n_depth = 0
    for pose in var.walk.world_from_camera[::2]:
        a, b = ss.cast(pose), one.cast(pose)
        hit = np.isfinite(a.depth)
        assert np.all(a.instance[hit] > 0) and np.all(a.instance[hit] == b.instance[hit])
        for depth, tol in ((a.depth, 1e-5), (np.round(a.depth * 1000) / 1000, 1e-5 + quantum / 2)):
            world = (rays[hit] * depth[hit][:, None].astype(np.float64)) @ pose[:3, :3].T + pose[:3, 3]
            for i in np.unique(a.instance[hit]):  # on the mesh of the pixel's own label
                m, pts = meshes[int(i)], world[a.instance[hit] == i]
                near = o3d.t.geometry.RaycastingScene()
                near.add_triangles(o3d.core.Tensor(m.vertices.astype(np.float32)),
                                   o3d.core.Tensor(m.triangles.astype(np.uint32)))
                # candidates: the triangle nearest each point and the one its pixel-centre ray meets
                d_world = rays[hit][a.instance[hit] == i] @ pose[:3, :3].T
                o = np.broadcast_to(pose[:3, 3], d_world.shape)
                pixel_rays = o3d.core.Tensor(np.hstack([o, d_world]).astype(np.float32))
                hit_tri = near.cast_rays(pixel_rays)["primitive_ids"].numpy()
                close_tri = near.compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))["primitive_ids"]
                close_tri = close_tri.numpy()
                dist = np.inf
                for t in (close_tri, hit_tri):
                    # a miss (INVALID_ID) gives some triangle: an upper bound
                    tri = m.triangles[np.minimum(t, len(m.triangles) - 1)]
                    dist = np.minimum(dist, distance_to_triangles(pts, *(m.vertices[tri[:, k]] for k in range(3))))
                assert dist.max() <= tol * np.linalg.norm(rays, axis=-1).max(), (i, dist.max())
        np.testing.assert_allclose(a.depth[hit], b.depth[hit], rtol=1e-6)
        np.testing.assert_allclose(a.normals[hit], b.normals[hit], atol=1e-6)
        assert np.all(a.normals[~hit] == 0)
        n_depth += hit.sum()
    assert n_depth > 0.5 * w * h * 3  # most pixels keep depth


def test_pose_rays_are_the_matmul_of_the_homogeneous_directions_bit_for_bit():
    """pose_rays (one compiled pass) gives the bits of Open3D's matmul [x, y, 1, 1] · [[0, Rᵀ], [o, 0]] (the
    labels' rays as they were made), signed zeros included: random poses, axis-aligned ones (exact zeros in
    R and o) and directions with zero and negative-zero components."""
    from mine_o3d.sensors.rays import pose_rays

    rng = np.random.default_rng(7)
    xy = rng.uniform(-1.5, 1.5, (4000, 2)).astype(np.float32)
    xy[:50] = 0.0
    xy[50:100] = -0.0
    xy[100:150, 0] = -0.0
    origin = np.array([1000.0, -250.0, 3.0])
    poses = []
    for _ in range(40):
        q, _r = np.linalg.qr(rng.normal(size=(3, 3)))
        p = np.eye(4)
        p[:3, :3], p[:3, 3] = q * np.sign(np.linalg.det(q)), origin + rng.normal(size=3) * 60
        poses.append(p)
    neg = -np.eye(3)  # −0 off the diagonal
    neg[0, 0] = 1.0
    for rot in (np.eye(3), neg, np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])):
        for at in (origin, origin + np.array([0.0, 5.0, 0.0])):  # at the local origin: o = 0
            p = np.eye(4)
            p[:3, :3], p[:3, 3] = rot, at
            poses.append(p)
    hom = o3d.core.Tensor(np.concatenate([xy, np.ones((len(xy), 2), np.float32)], axis=1))
    for p in poses:
        m = np.zeros((4, 6), np.float32)
        m[3, :3] = p[:3, 3] - origin
        m[:3, 3:] = p[:3, :3].T
        want = hom.matmul(o3d.core.Tensor(m)).numpy()
        got = pose_rays(xy, p, origin).numpy()
        assert got.dtype == np.float32 and got.shape == (len(xy), 6)
        assert np.array_equal(got.view(np.uint32), want.view(np.uint32))

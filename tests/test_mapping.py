"""The digital-twin use: the exported depth, intrinsics and poses fuse with
Open3D's own TSDF into a surface that lies on the exported meshes."""

import json

import numpy as np
import open3d as o3d
import pytest

from .helpers import TINY


@pytest.fixture
def dataset(tiny_dataset):
    return tiny_dataset / "scenes" / "scene_000"


def test_open3d_reads_the_camera_trajectory(dataset):
    cam = json.loads((dataset / "camera.json").read_text())
    traj = o3d.io.read_pinhole_camera_trajectory(str(dataset / "trajectory.json"))
    assert len(traj.parameters) == TINY["trajectory"]["frames"]
    k = traj.parameters[0].intrinsic.intrinsic_matrix
    np.testing.assert_allclose(k, np.array(cam["opencv"]["K"]))
    gt = np.loadtxt(dataset / "groundtruth.txt", comments="#")
    cam_centre = np.linalg.inv(traj.parameters[5].extrinsic)[:3, 3]
    np.testing.assert_allclose(cam_centre, gt[5, 1:4], atol=1e-6)


def test_tsdf_fusion_of_exported_depth_lands_on_the_meshes(dataset):
    cam = json.loads((dataset / "camera.json").read_text())
    origin = np.array(cam["local_origin"])
    traj = o3d.io.read_pinhole_camera_trajectory(str(dataset / "trajectory.json"))
    voxel = 0.05
    vol = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=voxel, sdf_trunc=4 * voxel, color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor
    )
    to_local = np.eye(4)
    to_local[:3, 3] = origin
    for f, p in enumerate(traj.parameters):
        depth = o3d.io.read_image(str(dataset / "depth" / f"{f:06d}.png"))
        grey = o3d.geometry.Image(np.full((cam["height"], cam["width"], 3), 128, np.uint8))
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            grey, depth, depth_scale=cam["depth_scale"], depth_trunc=12.0, convert_rgb_to_intensity=False
        )
        vol.integrate(rgbd, p.intrinsic, p.extrinsic @ to_local)  # fuse in the scene's local frame
    mesh = vol.extract_triangle_mesh()
    assert len(mesh.vertices) > 1000
    # distance of the fused surface to the exported ground-truth meshes
    scene = o3d.t.geometry.RaycastingScene()
    index = json.loads((dataset / "meshes" / "instances.json").read_text())
    for rec in index["instances"]:
        m = o3d.io.read_triangle_mesh(str(dataset / rec["file"]))
        m.translate(-origin)
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    pts = np.asarray(mesh.vertices, dtype=np.float32)
    dist = scene.compute_distance(o3d.core.Tensor(pts)).numpy()
    assert np.median(dist) < voxel / 2
    assert np.percentile(dist, 95) < 2 * voxel

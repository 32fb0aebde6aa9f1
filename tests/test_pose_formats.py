"""COLMAP's text model and nerfstudio/instant-ngp's transforms.json
(python -m mine_o3d.map --formats): read back with readers written from the
formats' specifications, the poses are groundtruth.txt's to 1e-9."""

from __future__ import annotations

import json

import numpy as np

from mine_o3d.cli.map import main
from mine_o3d.dataset.outdir import check_target
from mine_o3d.mapping.formats import CV_TO_GL, read_colmap, read_transforms
from mine_o3d.mapping.poses import read_tum


def test_colmap_and_transforms_round_trip_the_tum_poses(tiny_dataset_copy, capsys):
    scene = tiny_dataset_copy / "scenes" / "scene_000"
    assert main([str(tiny_dataset_copy), "--formats", "colmap,transforms"]) == 0
    assert "colmap" in capsys.readouterr().out
    _, tum = read_tum(scene / "groundtruth.txt")
    cam = json.loads((scene / "camera.json").read_text())
    k, names, poses = read_colmap(scene / "colmap")
    np.testing.assert_allclose(k, cam["K"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(poses, tum, rtol=0, atol=1e-9)
    assert names == [f"depth/{f:06d}.png" for f in range(len(tum))]  # no RGB in this dataset: the depth maps
    assert all((scene / n).is_file() for n in names)
    k2, files, poses2 = read_transforms(scene / "transforms.json")
    np.testing.assert_allclose(k2, cam["K"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(poses2, tum, rtol=0, atol=1e-9)
    assert all((scene / f).is_file() for f in files)
    check_target(tiny_dataset_copy, overwrite=True)  # files mine_o3d.map adds: --overwrite still replaces the dataset


def test_colmap_poses_are_world_to_camera_and_project_as_ours(tiny_dataset_copy):
    scene = tiny_dataset_copy / "scenes" / "scene_000"
    assert main([str(tiny_dataset_copy), "--formats", "colmap"]) == 0
    _, tum = read_tum(scene / "groundtruth.txt")
    k = np.array(json.loads((scene / "camera.json").read_text())["K"])
    line = [ln for ln in (scene / "colmap" / "images.txt").read_text().splitlines() if not ln.startswith("#")][0]
    qw, qx, qy, qz, tx, ty, tz = (float(v) for v in line.split()[1:8])
    assert qw >= 0 and abs(np.linalg.norm([qw, qx, qy, qz]) - 1.0) < 1e-9  # Hamilton, w first
    # a world point 3 m in front of pixel (10, 20) (its centre at 10.5, 20.5) under our pose
    x_world = tum[0][:3, :3] @ (3.0 * np.linalg.solve(k, [10.5, 20.5, 1.0])) + tum[0][:3, 3]
    from mine_o3d.core.geometry import matrix_from_quat

    x_cam = matrix_from_quat(np.array([qx, qy, qz, qw])) @ x_world + [tx, ty, tz]  # COLMAP: X_cam = R·X + t
    uv = (k @ x_cam)[:2] / x_cam[2]
    np.testing.assert_allclose(uv, [10.5, 20.5], atol=1e-6)  # COLMAP's pixel centres are at +0.5 too


def test_transforms_use_the_opengl_camera_axes(tiny_dataset_copy):
    scene = tiny_dataset_copy / "scenes" / "scene_000"
    assert main([str(tiny_dataset_copy), "--formats", "transforms"]) == 0
    _, tum = read_tum(scene / "groundtruth.txt")
    doc = json.loads((scene / "transforms.json").read_text())
    gl = np.array(doc["frames"][0]["transform_matrix"])
    np.testing.assert_allclose(gl[:3, 2], -tum[0][:3, 2], atol=1e-9)  # OpenGL looks down −z
    np.testing.assert_allclose(gl[:3, 1], -tum[0][:3, 1], atol=1e-9)  # and has +y up
    np.testing.assert_allclose(gl[:3, 3], tum[0][:3, 3], atol=1e-9)
    np.testing.assert_array_equal(CV_TO_GL @ CV_TO_GL, np.eye(4))
    assert doc["depth_unit_scale_factor"] == 1 / 1000

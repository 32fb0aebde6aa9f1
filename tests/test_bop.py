"""outputs.bop against BOP's published format description (bop_toolkit's docs/bop_datasets_format.md: file
names, keys, units) read here without the writer's code, and against geometry: every model vertex,
posed and projected with cam_K, falls in its amodal mask, and the model alone, posed and raycast, draws
the mask again."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest

from mine_o3d.config import parse_config

from .helpers import TINY, run

GT_INFO_KEYS = {"bbox_obj", "bbox_visib", "px_count_all", "px_count_valid", "px_count_visib", "visib_fract"}
MODEL_INFO_KEYS = {"diameter", "min_x", "min_y", "min_z", "size_x", "size_y", "size_z"}


@pytest.fixture(scope="module")
def bop_dataset(tmp_path_factory) -> Path:
    c = copy.deepcopy(TINY)
    c["outputs"] = {"amodal": True, "bop": True, "rgb": True, "jpeg_quality": 0}
    out = tmp_path_factory.mktemp("bop") / "out"
    run(parse_config(c), out)
    return out


def _scene(root: Path) -> Path:
    (scene,) = sorted((root / "bop").iterdir())
    return scene


def test_the_folder_is_in_bop_format(bop_dataset):
    scene = _scene(bop_dataset)
    info = json.loads((scene / "models" / "models_info.json").read_text())
    assert info and all(set(v) == MODEL_INFO_KEYS for v in info.values())
    for obj_id, v in info.items():
        mesh = o3d.io.read_triangle_mesh(str(scene / "models" / f"obj_{int(obj_id):06d}.ply"))
        pts = np.asarray(mesh.vertices)
        assert len(mesh.triangles) and mesh.has_vertex_normals()
        assert np.allclose(pts.min(axis=0), [v["min_x"], v["min_y"], v["min_z"]], atol=1e-2)
        assert np.allclose(np.ptp(pts, axis=0), [v["size_x"], v["size_y"], v["size_z"]], atol=1e-2)
        assert v["diameter"] >= max(v["size_x"], v["size_y"], v["size_z"]) - 1e-6
    meshes = {e["id"]: e for e in json.loads((bop_dataset / "scenes" / scene.name / "meshes" / "instances.json")
                                             .read_text())["instances"]}
    split = scene / "train" / "000000"
    cams = json.loads((split / "scene_camera.json").read_text())
    gts = json.loads((split / "scene_gt.json").read_text())
    infos = json.loads((split / "scene_gt_info.json").read_text())
    assert sorted(cams, key=int) == sorted(gts, key=int) == sorted(infos, key=int) == [str(i) for i in range(6)]
    for im, cam in cams.items():
        assert set(cam) == {"cam_K", "depth_scale", "cam_R_w2c", "cam_t_w2c"} and len(cam["cam_K"]) == 9
        r = np.asarray(cam["cam_R_w2c"]).reshape(3, 3)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-9)
        assert (split / "rgb" / f"{int(im):06d}.png").is_file()
        depth = cv2.imread(str(split / "depth" / f"{int(im):06d}.png"), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.shape == (96, 128)
        assert len(gts[im]) == len(infos[im]) > 0
        for k, (gt, gi) in enumerate(zip(gts[im], infos[im], strict=True)):
            assert set(gt) == {"obj_id", "cam_R_m2c", "cam_t_m2c"} and str(gt["obj_id"]) in info
            assert meshes[gt["obj_id"]]["class"] != "clutter"
            rm = np.asarray(gt["cam_R_m2c"]).reshape(3, 3)
            assert np.allclose(rm @ rm.T, np.eye(3), atol=1e-9) and np.linalg.det(rm) > 0
            assert set(gi) == GT_INFO_KEYS
            full = cv2.imread(str(split / "mask" / f"{int(im):06d}_{k:06d}.png"), cv2.IMREAD_UNCHANGED) > 0
            seen = cv2.imread(str(split / "mask_visib" / f"{int(im):06d}_{k:06d}.png"), cv2.IMREAD_UNCHANGED) > 0
            assert gi["px_count_all"] == full.sum() and gi["px_count_visib"] == seen.sum()
            assert not (seen & ~full).any() and 0 < gi["visib_fract"] <= 1
            # depth × depth_scale is millimetres: the visible pixels lie at the model's distances
            z = depth[seen].astype(float) * cam["depth_scale"]
            lo, hi = _model_depth_range(scene, gt)
            assert lo - 5 <= np.median(z) <= hi + 5, (lo, np.median(z), hi)


def _posed(scene: Path, gt: dict) -> tuple[np.ndarray, np.ndarray]:
    mesh = o3d.io.read_triangle_mesh(str(scene / "models" / f"obj_{gt['obj_id']:06d}.ply"))
    v = np.asarray(mesh.vertices) @ np.asarray(gt["cam_R_m2c"]).reshape(3, 3).T + np.asarray(gt["cam_t_m2c"])
    return v, np.asarray(mesh.triangles)


def _model_depth_range(scene: Path, gt: dict) -> tuple[float, float]:
    v, _ = _posed(scene, gt)
    return float(v[:, 2].min()), float(v[:, 2].max())


def test_posed_models_project_into_and_redraw_their_masks(bop_dataset):
    """Every instance's model, posed with cam_R_m2c and cam_t_m2c, raycast alone through the pixel centres,
    draws its amodal mask again (IoU 0.99 on average); and its vertices projected with cam_K land within a
    pixel of the mask: all but 1 % of them for a mask of 100 pixels or more (parts thinner than a pixel,
    such as a far ladder's rails, cover no pixel centre and are left to the raycast check)."""
    scene = _scene(bop_dataset)
    split = scene / "train" / "000000"
    cams = json.loads((split / "scene_camera.json").read_text())
    gts = json.loads((split / "scene_gt.json").read_text())
    ious, outside = [], []
    for im, cam in cams.items():
        k = np.asarray(cam["cam_K"]).reshape(3, 3)
        for g, gt in enumerate(gts[im]):
            full = cv2.imread(str(split / "mask" / f"{int(im):06d}_{g:06d}.png"), cv2.IMREAD_UNCHANGED) > 0
            v, tris = _posed(scene, gt)
            front = v[:, 2] > 1.0
            uv = v[front] @ k.T
            uv = uv[:, :2] / uv[:, 2:]  # OpenCV's convention: pixel (c, r) is centred on (c, r)
            px = np.rint(uv).astype(int)
            inside = (px[:, 0] >= 0) & (px[:, 0] < 128) & (px[:, 1] >= 0) & (px[:, 1] < 96)
            near = cv2.dilate(full.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0  # ≤ 1 px at the edges
            if full.sum() >= 100:
                outside.append((~near[px[inside, 1], px[inside, 0]]).mean())
            # the model alone, raycast through every pixel centre (Open3D puts centres at +0.5)
            rs = o3d.t.geometry.RaycastingScene()
            rs.add_triangles(o3d.core.Tensor((v / 1000.0).astype(np.float32)), o3d.core.Tensor(tris.astype(np.uint32)))
            k3 = k.copy()
            k3[:2, 2] += 0.5
            rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(o3d.core.Tensor(k3), o3d.core.Tensor(np.eye(4)),
                                                                       128, 96)
            t_hit = rs.cast_rays(rays)["t_hit"].numpy()
            hit = t_hit <= 60.0  # the view range (inf: a miss)
            ious.append((hit & full).sum() / max((hit | full).sum(), 1))
    assert outside and max(outside) <= 0.01, outside
    assert np.mean(ious) >= 0.99 and min(ious) >= 0.95, (np.mean(ious), min(ious))


def test_bop_needs_the_amodal_masks():
    from mine_o3d.core.errors import ConfigError

    c = copy.deepcopy(TINY)
    c["outputs"] = {"bop": True}
    with pytest.raises(ConfigError, match="outputs.bop: .*outputs.amodal"):
        parse_config(c, "t.yaml")


@pytest.mark.slow  # two walks, one with a helper process
def test_bop_files_are_the_same_from_a_helper(tmp_path):
    from mine_o3d.run.backends import local

    from .helpers import tree_bytes

    c = copy.deepcopy(TINY)
    c["trajectory"]["frames"] = 8
    c["outputs"] = {"amodal": True, "bop": True, "meshes": False}
    cfg = parse_config(c)
    run(cfg, tmp_path / "one")
    run(cfg, tmp_path / "two", backend=local.create(2, rgb=False, wait_for_helpers=True))
    one = tree_bytes(tmp_path / "one")
    assert len([k for k in one if k.startswith("bop/") and "/mask/" in k]) > 8
    assert tree_bytes(tmp_path / "two") == one


def test_export_bop_from_the_files_matches_the_walks_own(bop_dataset, tmp_path):
    """``python -m mine_o3d.export bop`` rebuilds the BOP folder from the dataset's files: the same poses,
    boxes and masks as outputs.bop wrote during the walk."""
    from mine_o3d.cli.export import main

    assert main(["bop", str(bop_dataset), "--out", str(tmp_path / "bop")]) == 0
    ours, theirs = _scene(bop_dataset), tmp_path / "bop"
    for rel in ("train/000000/scene_gt.json", "train/000000/scene_gt_info.json", "train/000000/scene_camera.json",
                "train/000000/scene_gt_boxes.json",
                "models/models_info.json"):
        a, b = json.loads((ours / rel).read_text()), json.loads((theirs / rel).read_text())
        assert a.keys() == b.keys(), rel
        flat_a, flat_b = json.dumps(a, sort_keys=True), json.dumps(b, sort_keys=True)
        if flat_a != flat_b:  # the same up to the poses' rounding in groundtruth.txt
            np.testing.assert_allclose(_numbers(a), _numbers(b), rtol=1e-9, atol=1e-3)  # µm: TUM's digits
    masks = sorted(p.relative_to(ours) for p in ours.rglob("mask*/*.png"))
    assert masks == sorted(p.relative_to(theirs) for p in theirs.rglob("mask*/*.png")) and masks
    for rel in masks:
        assert (ours / rel).read_bytes() == (theirs / rel).read_bytes(), rel
    assert sorted(p.name for p in (theirs / "train/000000/rgb").iterdir()) == [f"{f:06d}.png" for f in range(6)]


def _numbers(obj) -> list[float]:
    if isinstance(obj, dict):
        return [x for k in sorted(obj) for x in _numbers(obj[k])]
    if isinstance(obj, list):
        return [x for v in obj for x in _numbers(v)]
    return [float(obj)]


def test_boxes_hold_their_posed_models_and_project_their_corners(bop_dataset):
    """scene_gt_boxes.json: each instance's oriented 3D box (camera frame, metres) holds its posed model and
    is the model's box of models_info; its 8 corners as COCO keypoints are the corners projected with cam_K,
    2 where the depth image shows nothing nearer than the corner, 1 hidden, 0 out of the image."""
    scene = _scene(bop_dataset)
    split = scene / "train" / "000000"
    cams = json.loads((split / "scene_camera.json").read_text())
    gts = json.loads((split / "scene_gt.json").read_text())
    boxes = json.loads((split / "scene_gt_boxes.json").read_text())
    info = json.loads((scene / "models" / "models_info.json").read_text())
    flags = []
    for im, cam in cams.items():
        k = np.asarray(cam["cam_K"]).reshape(3, 3)
        depth = cv2.imread(str(split / "depth" / f"{int(im):06d}.png"), cv2.IMREAD_UNCHANGED).astype(float)
        depth = np.where(depth > 0, depth * cam["depth_scale"] / 1000.0, np.inf)
        assert len(boxes[im]) == len(gts[im])
        for gt, box in zip(gts[im], boxes[im], strict=True):
            v, _ = _posed(scene, gt)
            r, c, half = np.asarray(box["R"]).reshape(3, 3), np.asarray(box["centre"]), np.asarray(box["half_size"])
            assert np.all(np.abs((v / 1000.0 - c) @ r) <= half + 1e-6)
            m = info[str(gt["obj_id"])]
            assert np.allclose(2000 * half, [m["size_x"], m["size_y"], m["size_z"]], atol=1e-3)
            kp = np.asarray(box["keypoints"]).reshape(8, 3)
            assert box["num_keypoints"] == int((kp[:, 2] > 0).sum())
            for (x, y, z), (u, vv, flag) in zip(box["corners"], kp, strict=True):
                if flag == 0:
                    continue
                assert np.allclose([u, vv], [k[0, 0] * x / z + k[0, 2], k[1, 1] * y / z + k[1, 2]], atol=1e-6)
                d = depth[int(np.rint(vv)), int(np.rint(u))]
                assert (d >= z - (0.01 * z + 0.02)) == (flag == 2)
                flags.append(flag)
    assert 1 in flags and 2 in flags

"""Amodal masks and visibility (outputs.amodal): read back with pycocotools and
checked against the geometry computed here, not by the product."""

import json

import numpy as np
import open3d as o3d
import pytest
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from scipy import ndimage

from mine_o3d import build_variation
from mine_o3d.config import parse_config
from mine_o3d.products.amodal import normalised_bounds
from mine_o3d.run.work import SceneWork

from .helpers import run, tiny_config

AMODAL_KEYS = ("amodal_segmentation", "amodal_bbox", "amodal_area", "visible_fraction")
LENS = [-0.25, 0.06, 0.002, -0.001, 0.0]


def amodal_config(frames: int = 3, **camera) -> dict:
    c = tiny_config(frames, fps=2.0)
    c["camera"].update(camera)
    c["outputs"] = {"amodal": True}
    return c


def made(tmp_path, c) -> dict:
    run(parse_config(c), tmp_path / "out")
    return json.loads((tmp_path / "out/annotations/instances.json").read_text())


@pytest.mark.parametrize("camera", [{}, {"supersample": 2, "grid": [64, 48]}, {"supersample": 3},
                                    {"distortion": LENS}], ids=["pinhole", "grid-ss2", "ss3", "lens"])
def test_amodal_masks_decode_and_hold_the_visible_ones(tmp_path, camera):
    d = made(tmp_path, amodal_config(**camera))
    coco = COCO(str(tmp_path / "out/annotations/instances.json"))  # a COCO reader takes the file as it is
    anns, hidden = d["annotations"], d["hidden_annotations"]
    assert len(coco.getAnnIds()) == len(anns) > 5
    images = {im["id"]: im for im in d["images"]}
    partly = 0
    for a in anns + hidden:
        im = images[a["image_id"]]
        am = mask_utils.decode(a["amodal_segmentation"]).astype(bool)
        assert am.shape == (im["height"], im["width"]) == (96, 128)
        assert am.sum() == a["amodal_area"] > 0
        assert mask_utils.toBbox(a["amodal_segmentation"]).tolist() == a["amodal_bbox"]
        if "segmentation" in a:
            vis = coco.annToMask(coco.anns[a["id"]]).astype(bool)
            assert not (vis & ~am).any()  # the amodal mask holds the visible one
            partly += a["visible_fraction"] < 1
        assert a["visible_fraction"] == a["area"] / a["amodal_area"] <= 1
    assert partly > 0  # some things are partly hidden in this walk
    assert all(a["area"] < 4 for a in hidden)  # too few visible pixels to be annotated (outputs.min_area_px)
    # one id space: the hidden ones go on from the last annotation
    assert [a["id"] for a in hidden] == list(range(len(anns) + 1, len(anns) + len(hidden) + 1))


def test_amodal_off_changes_nothing_and_on_only_adds(tmp_path):
    c = amodal_config()
    on = made(tmp_path, c)
    c["outputs"]["amodal"] = False
    run(parse_config(c), tmp_path / "off")
    off_text = (tmp_path / "off/annotations/instances.json").read_text()
    assert "amodal" not in off_text and "hidden_annotations" not in off_text
    stripped = dict(on, annotations=[{k: v for k, v in a.items() if k not in AMODAL_KEYS} for a in on["annotations"]])
    del stripped["hidden_annotations"]
    assert json.dumps(stripped, sort_keys=True, separators=(",", ":")) + "\n" == off_text
    files = sorted(p.relative_to(tmp_path / "off") for p in (tmp_path / "off").rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(tmp_path / "out") for p in (tmp_path / "out").rglob("*") if p.is_file())
    for rel in files:
        if rel.name not in ("instances.json", "dataset.json", "files.sha256"):  # the config and seconds; the list
            assert (tmp_path / "out" / rel).read_bytes() == (tmp_path / "off" / rel).read_bytes(), rel


def alone(scene, obj_id, pose, intr, max_range) -> np.ndarray:
    """The pixels instance ``obj_id`` covers alone: a raycasting scene of it alone, Open3D's own pinhole rays."""
    rs = o3d.t.geometry.RaycastingScene()
    obj = next(o for o in scene.objects if o.id == obj_id)
    rs.add_triangles(o3d.core.Tensor((obj.mesh.vertices - scene.local_origin).astype(np.float32)),
                     o3d.core.Tensor(obj.mesh.triangles.astype(np.uint32)))
    local = pose.copy()
    local[:3, 3] -= scene.local_origin
    rays = rs.create_rays_pinhole(o3d.core.Tensor(intr.matrix), o3d.core.Tensor(np.linalg.inv(local)),
                                  intr.width, intr.height)
    t = rs.cast_rays(rays)["t_hit"].numpy()
    return t <= max_range


def test_amodal_masks_are_the_instance_cast_alone_and_hold_its_vertices(tmp_path):
    """Each amodal mask is what Open3D's own pinhole rays see of the instance alone, and the instance's vertices
    project into it (within 1 px: its edges). The vertex check leaves out what the pixel-centre rays cannot
    resolve at 128×96 (f = 64 px): ladders (rails and rungs of a few cm) and anything beyond 15 m (a 0.2 m pipe
    is under 1 px there), where the rays pass between the samples of a part thinner than a pixel."""
    c = amodal_config(4)
    d = made(tmp_path, c)
    cfg = parse_config(c)
    var = build_variation(cfg)
    intr, scene, poses = var.intrinsics, var.scene, var.walk.world_from_camera
    k, far = intr.matrix, cfg.camera.max_depth_m
    frame_of = {im["id"]: im["frame"] for im in d["images"]}
    checked = 0
    for a in d["annotations"] + d["hidden_annotations"]:
        pose = poses[frame_of[a["image_id"]]]
        am = mask_utils.decode(a["amodal_segmentation"]).astype(bool)
        ref = alone(scene, a["instance_id"], pose, intr, far)
        assert (am != ref).sum() <= max(2, 0.01 * ref.sum())  # the same rays up to float32 rounding at edges
        obj = next(o for o in scene.objects if o.id == a["instance_id"])
        if obj.class_name == "ladder":
            continue
        q = (obj.mesh.vertices - pose[:3, 3]) @ pose[:3, :3]
        q = q[(q[:, 2] > 0.5) & (q[:, 2] < 15.0)]
        u, v = k[0, 0] * q[:, 0] / q[:, 2] + k[0, 2], k[1, 1] * q[:, 1] / q[:, 2] + k[1, 2]
        inside = (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
        near = ndimage.binary_dilation(am, np.ones((3, 3), bool))  # within 1 px of the mask (its edges)
        assert near[v[inside].astype(int), u[inside].astype(int)].sum() >= 0.99 * inside.sum()
        checked += int(inside.sum())
    assert checked > 1000


@pytest.mark.parametrize("camera", [{}, {"supersample": 2}, {"distortion": LENS}], ids=["pinhole", "ss2", "lens"])
def test_every_visible_sample_hits_the_instance_alone(camera):
    """Before the visible mask is added: the rays cast against the instance alone hit it wherever the labels
    see it, and no visible cell lies outside the block the bounds chose."""
    cfg = parse_config(amodal_config(3, **camera))
    work = SceneWork.build(cfg, 0)
    product = next(p for p in work.products if p.name == "amodal")
    s = cfg.camera.supersample
    for f in range(3):
        work.prepare(f)
        maps = work.maps(f)
        inst = maps["instance"]
        for i in product.info.thing_ids:
            visible = inst == i
            if i not in maps["amodal"]:
                assert not visible.any()
                continue
            r0, c0, cells = maps["amodal"][i]
            grown = np.zeros_like(visible)
            grown[r0 : r0 + cells.shape[0], c0 : c0 + cells.shape[1]] = cells
            if s == 1:
                assert not (visible & ~grown).any()
            else:  # a plurality of half the samples or fewer can win a cell: the visible mask is added for those
                assert (visible & ~grown).sum() <= 0.05 * visible.sum() + 2


def test_bounds_hold_every_point_of_a_polytope_through_the_camera_plane():
    rng = np.random.default_rng(5)
    for _ in range(200):
        pts = rng.normal(size=(8, 3)) * [2, 2, 1] + [0, 0, rng.uniform(-1, 1.5)]
        from scipy.spatial import ConvexHull

        hull = ConvexHull(pts)
        edges = np.unique(np.sort(np.concatenate([hull.simplices[:, [0, 1]], hull.simplices[:, [1, 2]],
                                                  hull.simplices[:, [0, 2]]]), axis=1), axis=0)
        b = normalised_bounds(pts, edges)
        w = rng.dirichlet(np.ones(8) * 0.3, size=4000)
        inner = w @ pts
        front = inner[inner[:, 2] > 1e-9]
        if b is None:
            assert len(front) == 0
            continue
        lo, hi = b
        xy = front[:, :2] / front[:, 2:]
        assert (xy >= lo).all() and (xy <= hi).all()


def test_amodal_needs_the_coco_annotations():
    from mine_o3d.core.errors import ConfigError

    c = amodal_config()
    c["outputs"]["coco"] = False
    with pytest.raises(ConfigError, match="outputs.amodal: .*turn on outputs.coco"):
        parse_config(c)


@pytest.mark.parametrize("camera", [{}, {"supersample": 2}, {"distortion": LENS}], ids=["pinhole", "ss2", "lens"])
def test_the_rays_of_any_samples_are_the_labels_rays_bit_for_bit(camera):
    from mine_o3d.sensors.raycast import grid_directions
    from mine_o3d.sensors.rays import pose_rays

    cfg = parse_config(amodal_config(3, **camera))
    work = SceneWork.build(cfg, 0)
    work.start()
    lab = work.labeller
    dirs = grid_directions(work.intr, lab.cols, lab.rows, work.lens).astype(np.float32)[..., :2]
    rng = np.random.default_rng(1)
    for f in range(3):
        pose = work.traj.world_from_camera[f]
        full = lab.rays(pose).numpy().reshape(lab.rows, lab.cols, 6)  # one band at this size: the whole grid
        for _ in range(10):
            pick = rng.random((lab.rows, lab.cols)) < rng.uniform(0.001, 0.5)
            assert np.array_equal(pose_rays(dirs[pick], pose, lab.origin).numpy(), full[pick])


def test_stats_count_the_visible_fractions_per_class(tmp_path):
    from mine_o3d.analysis.stats import compute

    d = made(tmp_path, amodal_config(4))
    stats = compute(tmp_path / "out")
    seen = stats["visible_fraction"]
    for name, c in seen.items():
        assert sum(c["bands"].values()) == sum(c["histogram"]) == stats["per_class"][name]["count"]
    assert sum(c["hidden"] for c in seen.values()) == len(d["hidden_annotations"]) > 0
    low = sum(a["visible_fraction"] < 0.25 for a in d["annotations"])
    assert sum(c["bands"]["0–0.25"] for c in seen.values()) == low
    c = amodal_config(2)
    c["outputs"]["amodal"] = False
    run(parse_config(c), tmp_path / "off")
    assert "visible_fraction" not in compute(tmp_path / "off")  # without amodal masks, stats are as they were


@pytest.mark.parametrize("camera", [{}, {"supersample": 2}], ids=["pinhole", "ss2"])
def test_the_masks_do_not_depend_on_the_chunks_the_rays_are_cast_in(monkeypatch, camera):
    from mine_o3d.sensors import raycast

    work = SceneWork.build(parse_config(amodal_config(3, **camera)), 0)
    work.start()
    amodal = next(p for p in work.products if p.name == "amodal")
    whole = [amodal.capture(work, f)["amodal"] for f in range(3)]
    assert sum(int(m.size) for w in whole for _, _, m in w.values()) > 10 * 97
    for chunk in (97, 1):  # chunks that cut through instances' rays; chunks that end where every instance does
        monkeypatch.setattr(raycast, "MAX_RAYS_PER_CAST", chunk)
        for f, want in enumerate(whole):
            got = amodal.capture(work, f)["amodal"]
            assert got.keys() == want.keys()
            for i, (r0, c0, m) in want.items():
                assert got[i][:2] == (r0, c0) and np.array_equal(got[i][2], m)

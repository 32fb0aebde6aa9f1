"""End to end on a tiny config: files that other tools read, and read back."""

import copy
import json
import subprocess
import sys

import cv2
import numpy as np
import open3d as o3d
import pytest
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO

from mine_o3d.config import parse_config
from mine_o3d.core.errors import OutputError
from mine_o3d.dataset.annotate import upsample_nearest

from .helpers import TINY, run, tiny_config


@pytest.fixture
def dataset(tiny_dataset):
    """The session's dataset of TINY (read only)."""
    return tiny_dataset


def read(path):
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def test_layout(dataset):
    s = dataset / "scenes" / "scene_000"
    for rel in ["dataset.json", "annotations/instances.json", "annotations/panoptic.json"]:
        assert (dataset / rel).is_file(), rel
    for rel in ["camera.json", "groundtruth.txt", "depth.txt", "meshes/instances.json"]:
        assert (s / rel).is_file(), rel
    assert len(list((s / "labels").glob("*.png"))) == 6
    assert len(list((s / "classes").glob("*.png"))) == 6
    assert len(list((s / "depth").glob("*.png"))) == 6
    assert len(list((dataset / "panoptic").glob("*.png"))) == 6
    lab = read(s / "labels" / "000000.png")
    assert lab.dtype == np.uint16 and lab.shape == (96, 128)
    cam = json.loads((s / "camera.json").read_text())
    assert cam["cx"] == 64.0 and cam["opencv"]["cx"] == 63.5
    man = json.loads((dataset / "dataset.json").read_text())
    assert man["counts"]["frames"] == 6 and man["versions"]["open3d"] == o3d.__version__
    assert not [p for p in dataset.parent.iterdir() if ".partial" in p.name]


def test_coco_loads_and_decodes_exactly(dataset):
    coco = COCO(str(dataset / "annotations" / "instances.json"))
    assert len(coco.getImgIds()) == 6 and len(coco.getAnnIds()) > 0
    assert sorted(coco.getCatIds()) == [1, 2, 3, 4, 5, 6]
    for ann in coco.loadAnns(coco.getAnnIds()):
        img = coco.loadImgs(ann["image_id"])[0]
        lab = read(dataset / img["label_file"])
        np.testing.assert_array_equal(coco.annToMask(ann), (lab == ann["instance_id"]).astype(np.uint8))
        assert ann["area"] == int((lab == ann["instance_id"]).sum()) and ann["iscrowd"] == 0


def test_panoptic_id_rule(dataset):
    pan = json.loads((dataset / "annotations" / "panoptic.json").read_text())
    cats = {c["id"]: c for c in pan["categories"]}
    assert {c["name"] for c in cats.values() if not c["isthing"]} == {"floor", "wall", "roof"}
    images = {im["id"]: im for im in pan["images"]}
    inst = {im["id"]: im for im in json.loads((dataset / "annotations" / "instances.json").read_text())["images"]}
    for ann in pan["annotations"]:
        rgb = cv2.cvtColor(read(dataset / "panoptic" / ann["file_name"]), cv2.COLOR_BGR2RGB).astype(np.uint32)
        ids = rgb[..., 0] + 256 * rgb[..., 1] + 256 * 256 * rgb[..., 2]
        assert ids.shape == (images[ann["image_id"]]["height"], images[ann["image_id"]]["width"])
        lab = read(dataset / inst[ann["image_id"]]["label_file"])
        segs = {s["id"]: s for s in ann["segments_info"]}
        assert set(np.unique(ids)) - {0} == set(segs)
        for sid, s in segs.items():
            assert s["category_id"] in cats
            assert s["area"] == int((ids == sid).sum()) == int((lab == sid).sum())


def test_recast_with_plain_open3d_reproduces_labels(dataset):
    s = dataset / "scenes" / "scene_000"
    cam = json.loads((s / "camera.json").read_text())
    index = json.loads((s / "meshes" / "instances.json").read_text())
    origin = np.array(cam["local_origin"])
    rs = o3d.t.geometry.RaycastingScene()
    gid_to_inst = []
    for rec in index["instances"]:
        m = o3d.io.read_triangle_mesh(str(s / rec["file"]))
        v = np.asarray(m.vertices) - origin
        rs.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                         o3d.core.Tensor(np.asarray(m.triangles).astype(np.uint32)))
        gid_to_inst.append(rec["id"])
    lut = np.array(gid_to_inst + [0], dtype=np.int64)
    K = np.array([[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1.0]])
    rows = [line.split() for line in (s / "groundtruth.txt").read_text().splitlines() if not line.startswith("#")]
    from scipy.spatial.transform import Rotation

    for f, r in enumerate(rows):
        vals = np.array(r[1:], dtype=np.float64)
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_quat(vals[3:7]).as_matrix()  # scipy: (x, y, z, w)
        pose[:3, 3] = vals[:3] - origin
        rays = rs.create_rays_pinhole(o3d.core.Tensor(K), o3d.core.Tensor(np.linalg.inv(pose)), cam["width"],
                                      cam["height"])
        ans = rs.cast_rays(rays)
        gid = ans["geometry_ids"].numpy().astype(np.int64)
        inst = lut[np.minimum(gid, len(gid_to_inst))]
        lab = read(s / "labels" / f"{f:06d}.png")
        assert (inst == lab).mean() >= 0.999
        depth = read(s / "depth" / f"{f:06d}.png").astype(np.float64) / cam["depth_scale"]
        t = ans["t_hit"].numpy()
        ok = depth > 0
        assert np.abs(t[ok] - depth[ok]).max() <= 1.0 / cam["depth_scale"]


def test_same_seed_identical_bytes_other_seed_differs(dataset, tmp_path):
    out2 = tmp_path / "again"
    run(parse_config(copy.deepcopy(TINY)), out2)
    for rel in ["annotations/instances.json", "annotations/panoptic.json", "scenes/scene_000/labels/000003.png",
                "scenes/scene_000/depth/000003.png", "scenes/scene_000/groundtruth.txt"]:
        assert (dataset / rel).read_bytes() == (out2 / rel).read_bytes(), rel
    other = copy.deepcopy(TINY)
    other["seed"] = 11
    out3 = tmp_path / "other"
    run(parse_config(other), out3)
    assert (dataset / "annotations/instances.json").read_bytes() != (out3 / "annotations/instances.json").read_bytes()


def test_refuses_non_empty_out_unless_overwrite(tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    cfg = tiny_config(1)
    with pytest.raises(OutputError, match="not empty; pass --overwrite"):
        run(parse_config(cfg), out)
    with pytest.raises(OutputError, match="not a mine_o3d dataset"):
        run(parse_config(cfg), out, overwrite=True)  # --overwrite replaces only a dataset
    assert (out / "keep.txt").read_text() == "mine"
    (out / "keep.txt").unlink()
    run(parse_config(cfg), out)
    run(parse_config(tiny_config(2)), out, overwrite=True)
    assert (out / "dataset.json").exists() and len(list((out / "scenes/scene_000/labels").iterdir())) == 2


def test_coarse_grid_and_polygons(tmp_path):
    cfg = copy.deepcopy(TINY)
    cfg["camera"]["grid"] = [96, 64]  # 1.33 and 1.5 image pixels per cell: polygons traced at image size
    # panoptic on: with rgb off it is the image-size file images[*].file_name names (a label map is at grid size)
    cfg["outputs"] = {"polygons": True, "panoptic": True, "meshes": False, "depth": False}
    out = tmp_path / "grid"
    run(parse_config(cfg), out)
    assert not (out / "scenes/scene_000/depth").exists()
    coco = COCO(str(out / "annotations" / "instances.json"))
    n_poly = 0
    for ann in coco.loadAnns(coco.getAnnIds()):
        img = coco.loadImgs(ann["image_id"])[0]
        grid = read(out / img["label_file"])
        assert grid.shape == (64, 96)
        truth = upsample_nearest(grid, 128, 96) == ann["instance_id"]
        n_poly += isinstance(ann["segmentation"], list)
        m = coco.annToMask(ann)
        np.testing.assert_array_equal(m, truth)  # polygons and RLE alike decode to the instance map
        assert ann["area"] == int(m.sum()) and ann["bbox"] == [int(v) for v in mask_utils.toBbox(coco.annToRLE(ann))]
    assert n_poly > 0


def test_cli_end_to_end(tmp_path, write_cfg):
    cfg = tiny_config(2)
    p = write_cfg(cfg)
    out = tmp_path / "cli"
    r = subprocess.run([sys.executable, "-m", "mine_o3d.walk", "--trajectory", str(p), "--out", str(out),
                        "--no-progress"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "wrote 2 frames" in r.stdout and "seconds per stage" in r.stdout
    r = subprocess.run([sys.executable, "-m", "mine_o3d.walk", "--trajectory", str(p), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--overwrite" in r.stderr
    for bad in ("0", "many"):
        r = subprocess.run([sys.executable, "-m", "mine_o3d.walk", "--trajectory", str(p), "--out", str(tmp_path / "w"),
                            "--workers", bad], capture_output=True, text=True)
        assert r.returncode == 2 and "--workers" in r.stderr and "'auto'" in r.stderr and not (tmp_path / "w").exists()


def test_streamed_json_is_canonical(dataset):
    for name in ("instances", "panoptic"):
        text = (dataset / "annotations" / f"{name}.json").read_text()
        assert text == json.dumps(json.loads(text), sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"


def test_cocoeval_scores_ground_truth_against_itself_perfectly(dataset):
    import contextlib
    import io

    from pycocotools.cocoeval import COCOeval

    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(dataset / "annotations" / "instances.json"))
        results = [dict(a, score=1.0) for a in gt.loadAnns(gt.getAnnIds())]
        for r in results:
            r.pop("id")
        dt = gt.loadRes(results)
        ev = COCOeval(gt, dt, "segm")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    assert ev.stats[0] == pytest.approx(1.0)  # AP@[.5:.95]


@pytest.mark.parametrize("outputs, expect", [
    ({"rgb": True}, "scenes/scene_000/rgb/000000.png"),
    ({"rgb": False}, "panoptic/scene_000_000000.png"),
    ({"rgb": False, "panoptic": False}, "scenes/scene_000/labels/000000.png"),
    ({"rgb": False, "panoptic": False, "labels": False}, "scenes/scene_000/depth/000000.png"),
])
def test_every_coco_file_name_is_a_file_the_dataset_has(tmp_path, outputs, expect):
    # TINY's image size: the one offscreen renderer of this process, if rgb is on
    cfg = tiny_config(2)
    cfg["outputs"] = dict(outputs, meshes=False)
    out = tmp_path / "o"
    run(parse_config(cfg), out)
    inst = json.loads((out / "annotations" / "instances.json").read_text())
    jsons = [inst] + ([json.loads((out / "annotations" / "panoptic.json").read_text())] if outputs.get("panoptic",
                                                                                                       True) else [])
    assert inst["images"][0]["file_name"] == expect
    for data in jsons:
        assert len(data["images"]) == 2
        for im in data["images"]:
            image = read(out / im["file_name"])  # what a loader opens
            assert image is not None, im["file_name"]
            if "labels/" not in im["file_name"] and "depth/" not in im["file_name"]:
                assert image.shape[:2] == (im["height"], im["width"])
    for im in inst["images"]:
        for key in ("label_file", "depth_file"):
            assert im[key] is None or (out / im[key]).is_file()


def test_files_sha256_lists_every_file_and_sha256sum_checks_it(dataset, tiny_dataset_copy):
    """files.sha256 is what `sha256sum -c` reads: every file but itself and dataset.json, sorted by path;
    dataset.json only names it. A damaged file fails the real tool's check."""
    text = (dataset / "files.sha256").read_text(encoding="utf-8")
    lines = text.splitlines()
    paths = [ln[66:] for ln in lines]
    assert all(len(ln) > 66 and ln[64:66] == "  " and set(ln[:64]) <= set("0123456789abcdef") for ln in lines)
    assert paths == sorted(paths) and text.endswith("\n")
    on_disk = sorted(p.relative_to(dataset).as_posix() for p in dataset.rglob("*") if p.is_file())
    assert sorted({*paths, "dataset.json", "files.sha256"}) == on_disk
    check = ["sha256sum", "--check", "--strict", "--quiet", "files.sha256"]
    r = subprocess.run(check, cwd=dataset, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout == "", r.stdout + r.stderr
    raw = (dataset / "dataset.json").read_text()
    assert json.loads(raw)["files"] == "files.sha256" and "labels/000000.png" not in raw
    label = tiny_dataset_copy / "scenes/scene_000/labels/000003.png"
    label.write_bytes(label.read_bytes()[:-1] + b"\0")
    r = subprocess.run(check, cwd=tiny_dataset_copy, capture_output=True, text=True)
    assert r.returncode == 1 and "scenes/scene_000/labels/000003.png: FAILED" in r.stdout, r.stdout


def test_stats_are_in_the_dataset_listed_and_the_same_bytes_however_made(tmp_path):
    """The walk writes OUT/stats/ and OUT/previews/ before the rename and lists them; two runs give the same
    bytes, and `mine_o3d.stats` on a --no-stats dataset makes the same files and the same list."""
    from mine_o3d.cli import stats as stats_cli
    from mine_o3d.dataset.records import read_file_list

    cfg = parse_config(tiny_config(3))
    run(cfg, tmp_path / "a", stats=True)
    run(cfg, tmp_path / "b", stats=True)
    run(cfg, tmp_path / "c")
    derived = {"stats/stats.json", "stats/summary.md", "stats/per_class.png", "stats/distributions.png",
               "previews/contact_sheet.png"}
    listed = read_file_list(tmp_path / "a")
    assert derived <= set(listed) and not derived & set(read_file_list(tmp_path / "c"))
    assert (tmp_path / "a" / "files.sha256").read_bytes() == (tmp_path / "b" / "files.sha256").read_bytes()
    assert all((tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes() for f in derived)
    assert stats_cli.main([str(tmp_path / "c")]) == 0
    assert (tmp_path / "c" / "files.sha256").read_bytes() == (tmp_path / "a" / "files.sha256").read_bytes()
    r = subprocess.run(["sha256sum", "--check", "--strict", "--quiet", "files.sha256"], cwd=tmp_path / "c")
    assert r.returncode == 0

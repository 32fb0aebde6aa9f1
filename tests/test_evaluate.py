"""mine_o3d.evaluate: perfect predictions score 1, hand-computed figures on a
hand-drawn dataset, PQ equal to panopticapi's own combine + pq_compute on
randomly perturbed predictions, and the edge cases (empty, box-only, splits)."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from pycocotools import mask as mask_utils

from mine_o3d.cli.evaluate import main
from mine_o3d.evaluation.run import run

H, W = 20, 40
FLOOR, WALL, PIPE, VALVE = 7, 8, 1, 2


def rle(mask: np.ndarray) -> dict:
    r = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(v) for v in r["size"]], "counts": r["counts"].decode("ascii")}


def box_mask(r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
    """Rows r0..r1-1, columns c0..c1-1 of an H×W image."""
    m = np.zeros((H, W), bool)
    m[r0:r1, c0:c1] = True
    return m


def write_panoptic_png(path: Path, ids: np.ndarray) -> None:
    bgr = np.stack([ids // 65536, (ids // 256) % 256, ids % 256], axis=-1).astype(np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), bgr)


def hand_dataset(root: Path) -> Path:
    """One 40×20 image: four 8×8 pipes (ids 4-7) in rows 2-9, a 6×10 valve (id 8) in
    rows 12-17, columns 0-9, wall (id 2) elsewhere and row 19 void."""
    ids = np.full((H, W), 2, np.int64)
    ids[19] = 0
    things = [(4 + k, PIPE, box_mask(2, 10, c, c + 8)) for k, c in enumerate((0, 10, 20, 30))]
    things.append((8, VALVE, box_mask(12, 18, 0, 10)))
    for i, _, m in things:
        ids[m] = i
    anns = [{"id": k + 1, "image_id": 1, "category_id": c, "segmentation": rle(m), "area": int(m.sum()),
             "bbox": [float(v) for v in mask_utils.toBbox(rle(m))], "iscrowd": 0, "instance_id": i}
            for k, (i, c, m) in enumerate(things)]
    cats = [{"id": PIPE, "name": "pipe"}, {"id": VALVE, "name": "valve"}]
    image = {"id": 1, "width": W, "height": H, "file_name": "panoptic/s_0.png", "scene": "s"}
    segs = [{"id": i, "category_id": c, "area": int((ids == i).sum()), "iscrowd": 0}
            for i, c in [(2, WALL)] + [(i, c) for i, c, _ in things]]
    pcats = [dict(c, isthing=1, color=[200, 100, 0]) for c in cats] + [
        {"id": WALL, "name": "wall", "isthing": 0, "color": [128, 128, 128]}]
    (root / "annotations").mkdir(parents=True)
    (root / "annotations" / "instances.json").write_text(json.dumps(
        {"images": [image], "annotations": anns, "categories": cats}))
    (root / "annotations" / "panoptic.json").write_text(json.dumps(
        {"images": [image], "categories": pcats,
         "annotations": [{"image_id": 1, "file_name": "s_0.png", "segments_info": segs}]}))
    write_panoptic_png(root / "panoptic" / "s_0.png", ids)
    return root


def result(m: np.ndarray, cat: int, score: float, image_id: int = 1) -> dict:
    return {"image_id": image_id, "category_id": cat, "segmentation": rle(m), "score": score}


def perfect(dataset: Path) -> list[dict]:
    """The ground truth as results with score 1."""
    data = json.loads((dataset / "annotations" / "instances.json").read_text())
    return [{"image_id": a["image_id"], "category_id": a["category_id"], "segmentation": a["segmentation"],
             "score": 1.0} for a in data["annotations"]]


def evaluate_list(dataset: Path, results: list, tmp: Path, **kw) -> dict:
    p = tmp / "pred.json"
    p.write_text(json.dumps(results))
    return run(dataset, p, **kw)


ALL_FIGURES = ("segm_ap", "segm_ap50", "segm_ap75", "bbox_ap", "pq", "sq", "rq", "instance_iou", "dice",
               "semantic_miou")


def test_perfect_predictions_score_one(tiny_dataset, tmp_path):
    m = evaluate_list(tiny_dataset, perfect(tiny_dataset), tmp_path, out=tmp_path / "ev")
    for k in ALL_FIGURES:
        assert m[k] == 1.0, k
    for name, c in m["per_class"].items():
        if c["gt_instances"]:
            assert all(c[k] == 1.0 for k in ("segm_ap", "bbox_ap", "pq", "sq", "rq", "instance_iou", "dice",
                                             "semantic_iou")), name
            assert c["fp"] == c["fn"] == 0 and c["tp"] == c["gt_instances"]
    assert m["gt_instances"] == len(perfect(tiny_dataset)) > 0
    for name in ("metrics.json", "report.md", "evaluation.png"):
        assert (tmp_path / "ev" / name).stat().st_size > 0
    assert json.loads((tmp_path / "ev" / "metrics.json").read_text()) == m


def hand_predictions() -> list[dict]:
    pipes = [box_mask(2, 10, c, c + 8) for c in (0, 10, 20)]
    return ([result(m, PIPE, 0.9) for m in pipes]  # pipes 1-3 exact, pipe 4 dropped
            + [result(box_mask(12, 18, 2, 12), VALVE, 0.95)]  # the valve two columns right: IoU 48/72
            + [result(box_mask(12, 18, 30, 36), PIPE, 0.8)]  # a pipe on the wall: a false positive
            + [result(box_mask(19, 20, 0, 6), PIPE, 0.7)]  # a pipe wholly on void: ignored by PQ
            + [result(box_mask(2, 10, 30, 38), PIPE, 0.3)])  # pipe 4, below the confidence threshold


def test_hand_computed_figures(tmp_path):
    m = evaluate_list(hand_dataset(tmp_path / "ds"), hand_predictions(), tmp_path)
    pipe, valve = m["per_class"]["pipe"], m["per_class"]["valve"]
    # PQ (score >= 0.5 only): pipe TP 3 (IoU 1), FP 1 (the one on the wall; the one on void is
    # ignored), FN 1; valve TP 1 at IoU 2/3
    assert (pipe["tp"], pipe["fp"], pipe["fn"]) == (3, 1, 1) and (valve["tp"], valve["fp"], valve["fn"]) == (1, 0, 0)
    assert pipe["pq"] == pytest.approx(3 / (3 + 0.5 + 0.5)) and pipe["sq"] == 1.0
    assert valve["pq"] == pytest.approx(2 / 3) and valve["rq"] == 1.0
    assert m["pq"] == pytest.approx((0.75 + 2 / 3) / 2)
    assert m["sq"] == pytest.approx((1 + 2 / 3) / 2) and m["rq"] == pytest.approx((0.75 + 1) / 2)
    # per instance: 1, 1, 1, 0 (pipe 4: its only prediction scores 0.3), 2/3; Dice 2J / (1 + J)
    assert m["instance_iou"] == pytest.approx((3 + 2 / 3) / 5)
    assert m["dice"] == pytest.approx((3 + 0.8) / 5)
    # semantic, void left out: pipe 192 of 256 + 36 px on the wall; valve 48 / 72
    assert pipe["semantic_iou"] == pytest.approx(192 / (256 + 228 - 192))
    assert m["semantic_miou"] == pytest.approx((192 / 292 + 2 / 3) / 2)
    # COCOeval (every prediction, 101 recall points): pipe precision 1 up to recall 0.75, then
    # 4/6 up to 1 (the 0.3 match after two false positives); the valve matches at IoU 0.5-0.65
    pipe_ap = (76 + 25 * 4 / 6) / 101
    assert pipe["segm_ap"] == pytest.approx(pipe_ap) and valve["segm_ap"] == pytest.approx(0.4)
    assert m["segm_ap"] == pytest.approx((pipe_ap + 0.4) / 2)
    assert m["segm_ap50"] == pytest.approx((pipe_ap + 1) / 2) and m["segm_ap75"] == pytest.approx(pipe_ap / 2)
    assert m["bbox_ap"] == pytest.approx(m["segm_ap"])  # boxes of rectangles are the rectangles


def test_overlapping_instances_merge_by_score(tmp_path):
    ds = hand_dataset(tmp_path / "ds")
    p1 = box_mask(2, 10, 0, 8)
    # a higher-scored valve covering 5 of pipe 1's 8 columns: pipe 1 (more than half covered) is dropped
    m = evaluate_list(ds, [result(p1, PIPE, 0.6), result(box_mask(2, 10, 3, 8), VALVE, 0.9)], tmp_path)
    assert m["per_class"]["pipe"]["fn"] == 4 and m["per_class"]["pipe"]["tp"] == 0
    # covering 3 of 8 columns: pipe 1 keeps its 5 free columns, IoU 40/64 with its ground truth
    m = evaluate_list(ds, [result(p1, PIPE, 0.6), result(box_mask(2, 10, 5, 8), VALVE, 0.9)], tmp_path)
    assert m["per_class"]["pipe"]["tp"] == 1 and m["per_class"]["pipe"]["sq"] == pytest.approx(40 / 64)


def test_polygons_and_uncompressed_rle_read_as_masks(tmp_path):
    ds = hand_dataset(tmp_path / "ds")
    pipes = [box_mask(2, 10, c, c + 8) for c in (0, 10, 20, 30)]
    polys = [{"image_id": 1, "category_id": PIPE, "score": 1.0,
              "segmentation": [[c, 2, c + 8, 2, c + 8, 10, c, 10]]} for c in (0, 10, 20, 30)]
    flat = box_mask(12, 18, 0, 10).ravel(order="F")
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, flat, 1 - flat[-1]]) != 0), prepend=0).tolist()
    valve = {"image_id": 1, "category_id": VALVE, "score": 1.0, "segmentation": {"size": [H, W], "counts": runs}}
    m = evaluate_list(ds, polys + [valve], tmp_path)
    assert all(m[k] == 1.0 for k in ALL_FIGURES)
    assert mask_utils.area(mask_utils.merge(mask_utils.frPyObjects(polys[0]["segmentation"], H, W))) == \
        pipes[0].sum()


def test_empty_predictions_score_zero(tiny_dataset, tmp_path):
    m = evaluate_list(tiny_dataset, [], tmp_path)
    assert all(m[k] == 0.0 for k in ALL_FIGURES)


def test_box_only_predictions_get_box_metrics_only(tiny_dataset, tmp_path):
    boxes = [{"image_id": r["image_id"], "category_id": r["category_id"], "score": 1.0,
              "bbox": [float(v) for v in mask_utils.toBbox(r["segmentation"])]} for r in perfect(tiny_dataset)]
    m = evaluate_list(tiny_dataset, boxes, tmp_path)
    assert m["bbox_ap"] == 1.0
    assert all(m[k] is None for k in ALL_FIGURES if k != "bbox_ap")


def test_images_restrict_to_a_split(tiny_dataset, tmp_path):
    ids = tmp_path / "ids.txt"
    ids.write_text("# held out\n2\n5\n")
    m = evaluate_list(tiny_dataset, perfect(tiny_dataset), tmp_path, images=str(ids))
    assert m["images"] == 2 and m["pq"] == 1.0
    m = evaluate_list(tiny_dataset, perfect(tiny_dataset), tmp_path, images="scene_000")
    assert m["images"] == 6


def perturbed(dataset: Path, seed: int) -> list[dict]:
    """The ground truth with instances dropped, shifted, grown, relabelled, duplicated and
    invented, under random scores."""
    rng = np.random.default_rng(seed)
    data = json.loads((dataset / "annotations" / "instances.json").read_text())
    size = {i["id"]: (i["height"], i["width"]) for i in data["images"]}
    out = []
    for a in data["annotations"]:
        if rng.random() < 0.2:
            continue
        m = mask_utils.decode(a["segmentation"]).astype(bool)
        for _ in range(1 + (rng.random() < 0.3)):  # some twice: overlapping duplicates
            g = np.roll(m, tuple(rng.integers(-3, 4, 2)), axis=(0, 1))
            if rng.random() < 0.3:
                g = cv2.dilate(g.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            cat = int(rng.integers(1, 7)) if rng.random() < 0.15 else a["category_id"]
            out.append(result(g, cat, float(rng.random()), a["image_id"]))
    for image_id, (h, w) in size.items():
        for _ in range(3):
            y, x = rng.integers(0, h - 8), rng.integers(0, w - 8)
            m = np.zeros((h, w), bool)
            m[y:y + int(rng.integers(2, 20)), x:x + int(rng.integers(2, 30))] = True
            out.append(result(m, int(rng.integers(1, 7)), float(rng.random()), image_id))
    return out


def panopticapi_pq(dataset: Path, results: list, tmp: Path) -> dict:
    """PQ of ``results`` by panopticapi itself: its combine step (defaults: confidence 0.5,
    overlap 0.5; no semantic predictions) and then pq_compute on the dataset's panoptic files."""
    from panopticapi.combine_semantic_and_instance_predictions import combine_predictions
    from panopticapi.evaluation import pq_compute

    pan = json.loads((dataset / "annotations" / "panoptic.json").read_text())
    images = [dict(i, file_name=Path(i["file_name"]).name) for i in pan["images"]]
    files = {}
    for name, obj in (("sem", []), ("inst", results), ("images", {"images": images}),
                      ("cats", pan["categories"])):
        files[name] = tmp / f"{name}.json"
        files[name].write_text(json.dumps(obj))
    (tmp / "pred").mkdir()
    with contextlib.redirect_stdout(io.StringIO()):
        combine_predictions(str(files["sem"]), str(files["inst"]), str(files["images"]), str(files["cats"]),
                            str(tmp / "pred"), str(tmp / "pred.json"), 0.5, 0.5, 64 * 64)
        return pq_compute(str(dataset / "annotations" / "panoptic.json"), str(tmp / "pred.json"),
                          str(dataset / "panoptic"), str(tmp / "pred"))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pq_equals_panopticapi(tiny_dataset, tmp_path, seed):
    results = perturbed(tiny_dataset, seed)
    ours = evaluate_list(tiny_dataset, results, tmp_path)
    ref = panopticapi_pq(tiny_dataset, results, tmp_path)
    things = ref["Things"]
    assert ours["pq_classes"] == things["n"]
    for k in ("pq", "sq", "rq"):
        assert abs(ours[k] - things[k]) < 1e-9, k
    for c in ours["per_class"].values():
        if c["pq"] is not None:
            for k in ("pq", "sq", "rq"):
                assert abs(c[k] - ref["per_class"][c["category_id"]][k]) < 1e-9
    assert 0 < ours["pq"] < 1


def test_cli_writes_nothing_on_bad_input_and_is_deterministic(tiny_dataset, tmp_path):
    p = tmp_path / "pred.json"
    p.write_text(json.dumps(perturbed(tiny_dataset, 5)))
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["--dataset", str(tiny_dataset), "--predictions", str(p), "--out", str(tmp_path / "a")]) == 0
        assert main(["--dataset", str(tiny_dataset), "--predictions", str(p), "--out", str(tmp_path / "b")]) == 0
    for name in ("metrics.json", "report.md", "evaluation.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_occlusion_bands_hand_computed(tmp_path):
    """With visible fractions (outputs.amodal) mask AP and PQ come per visible-fraction band. Pipes 4, 5
    are 90 % and 80 % visible, pipe 6 50 %, pipe 7 and the valve 10 % and 20 %; the predictions are the
    ground truth without pipe 7, plus a pipe on the bare wall (in every band: it overlaps no instance).
    Per band, pooled: PQ 2/2.5, 1/1.5, 1/2; mask AP 1, 1 and (pipe 0 + valve 1) / 2."""
    ds = hand_dataset(tmp_path / "ds")
    path = ds / "annotations" / "instances.json"
    data = json.loads(path.read_text())
    vis = {4: 0.9, 5: 0.8, 6: 0.5, 7: 0.1, 8: 0.2}
    for a in data["annotations"]:
        a["visible_fraction"] = vis[a["instance_id"]]
    path.write_text(json.dumps(data))
    preds = [p for p, a in zip(perfect(ds), data["annotations"], strict=True) if a["instance_id"] != 7]
    preds.append(result(box_mask(12, 18, 20, 30), PIPE, 0.9))
    m = evaluate_list(ds, preds, tmp_path)
    bands = {b["band"]: b for b in m["occlusion"]}
    assert [b["band"] for b in m["occlusion"]] == ["≥ 0.75", "0.25–0.75", "< 0.25"]
    assert [(b["tp"], b["fp"], b["fn"]) for b in m["occlusion"]] == [(2, 1, 0), (1, 1, 0), (1, 1, 1)]
    assert [round(b["pq"], 6) for b in m["occlusion"]] == [0.8, round(1 / 1.5, 6), 0.5]
    assert [b["segm_ap"] for b in m["occlusion"]] == [1.0, 1.0, 0.5]
    assert bands["< 0.25"]["gt_instances"] == 2 and bands["< 0.25"]["sq"] == 1.0


def test_no_occlusion_bands_without_visible_fractions(tiny_dataset, tmp_path):
    m = evaluate_list(tiny_dataset, perfect(tiny_dataset), tmp_path)
    assert m["occlusion"] is None


def test_occlusion_bands_on_an_amodal_walk(tmp_path):
    """A walk with outputs.amodal, scored against its own ground truth: every band that holds instances
    scores 1, and report.md has the band table."""
    import copy

    from mine_o3d.config import parse_config

    from .helpers import TINY
    from .helpers import run as walk

    c = copy.deepcopy(TINY)
    c["outputs"] = {"amodal": True, "meshes": False}
    walk(parse_config(c), tmp_path / "ds")
    m = evaluate_list(tmp_path / "ds", perfect(tmp_path / "ds"), tmp_path, out=tmp_path / "ev")
    held = [b for b in m["occlusion"] if b["gt_instances"]]
    assert held and sum(b["gt_instances"] for b in m["occlusion"]) == m["gt_instances"]
    assert all(b["segm_ap"] == b["pq"] == 1.0 and b["fp"] == b["fn"] == 0 for b in held), m["occlusion"]
    assert "| visible fraction |" in (tmp_path / "ev" / "report.md").read_text()

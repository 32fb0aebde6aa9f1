"""Scoring a model's predictions against a dataset's own ground truth.

Box and mask AP come from pycocotools' COCOeval on ``annotations/instances.json``;
PQ, the instance IoUs and the semantic IoU from the panoptic ground truth
(``annotations/panoptic.json`` and ``panoptic/*.png``) and the predictions
merged into one panoptic map per image as panopticapi's
``combine_semantic_and_instance_predictions.py`` merges them. docs/evaluation.md
defines every figure.
"""

from __future__ import annotations

import contextlib
import copy
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import OutputError
from . import occlusion
from .metrics import pq_accumulate, pq_average, pq_image, segment_overlaps
from .predictions import Predictions

# panopticapi's combine step, with its command-line defaults:
CONFIDENCE_THR = 0.5  # --confidence_thr: instances scored below it are left out of the panoptic map
OVERLAP_THR = 0.5  # --overlap_thr: an instance more than half covered by higher-scored ones is dropped


@dataclass(frozen=True)
class GroundTruth:
    """A dataset's ground truth as the evaluation reads it.

    coco: pycocotools COCO of instances.json; images: id → image entry;
    things: category id → name (instances.json's categories); panoptic: image
    id → panoptic.json annotation; panoptic_dir: the folder of its PNGs.
    """

    root: Path
    coco: object
    images: dict
    things: dict
    panoptic: dict
    panoptic_dir: Path

    def sizes(self) -> dict[int, tuple[int, int]]:
        """image id → (height, width)."""
        return {i: (img["height"], img["width"]) for i, img in self.images.items()}


def load_ground_truth(root: Path) -> GroundTruth:
    """The ground truth of the dataset in ``root``; a missing or corrupt file is an OutputError naming it."""
    from pycocotools.coco import COCO

    from ..dataset.reader import read_json

    root = Path(root)
    inst, pan = root / "annotations" / "instances.json", root / "annotations" / "panoptic.json"
    for f, key in ((inst, "coco"), (pan, "panoptic")):
        if not f.is_file():
            raise OutputError(f"{f}: not found; evaluation needs a dataset written with outputs.{key}: true")
    data, pdata = read_json(inst), read_json(pan)
    try:
        coco = COCO()
        coco.dataset = data
        with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints progress
            coco.createIndex()
        images = {img["id"]: img for img in data["images"]}
        things = {c["id"]: c["name"] for c in data["categories"]}
        panoptic = {a["image_id"]: a for a in pdata["annotations"]}
    except (KeyError, TypeError) as err:
        raise OutputError(f"{inst.parent}: not COCO annotations (missing {err}); re-run the walk") from None
    missing = sorted(set(images) - set(panoptic))
    if missing:
        raise OutputError(f"{pan}: no panoptic annotation for image {missing[0]}; re-run the walk into a fresh --out")
    return GroundTruth(root, coco, images, things, panoptic, root / "panoptic")


def select_images(gt: GroundTruth, spec: str | None) -> list[int]:
    """The image ids to score: all, or those ``spec`` names.

    ``spec`` is a file of image ids or scene names (one a line, ``#`` comments)
    or, when no such file exists, scene names separated by commas.
    """
    if spec is None:
        return sorted(gt.images)
    path = Path(spec)
    if path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise OutputError(f"--images {spec}: cannot be read ({err}); pass a text file of ids or scenes") from None
        items = [ln.split("#")[0].strip() for ln in text.splitlines()]
    else:
        items = spec.split(",")
    items = [s.strip() for s in items if s.strip()]
    scenes = {img.get("scene") for img in gt.images.values()}
    chosen = set()
    for s in items:
        if s.isdigit() and int(s) in gt.images:
            chosen.add(int(s))
        elif s in scenes:
            chosen.update(i for i, img in gt.images.items() if img.get("scene") == s)
        else:
            raise OutputError(f"--images: {s!r} is neither an image id nor a scene of {gt.root}; "
                              f"scenes are {', '.join(sorted(str(x) for x in scenes))}")
    if not chosen:
        raise OutputError(f"--images {spec}: names no image; give image ids or scene names")
    return sorted(chosen)


def coco_scores(gt: GroundTruth, entries: list[dict], image_ids: list[int], iou_type: str) -> dict:
    """AP, AP50, AP75, AP per category and precision against recall (IoU 0.5), by COCOeval.

    ``entries``: checked results of the chosen images. No ground-truth instance
    of a category gives it AP None; no prediction at all gives every category
    with ground truth AP 0 (pycocotools cannot load an empty result list).
    """
    from pycocotools.cocoeval import COCOeval

    cats = sorted(gt.things)
    has_gt = {c: bool(gt.coco.getAnnIds(imgIds=image_ids, catIds=[c], iscrowd=False)) for c in cats}
    if not entries:
        per = {c: (0.0 if has_gt[c] else None) for c in cats}
        overall = 0.0 if any(has_gt.values()) else None
        return {"ap": overall, "ap50": overall, "ap75": overall, "per_class": per, "pr": {}}
    if iou_type == "segm":
        res = [{k: e[k] for k in ("image_id", "category_id", "score", "segmentation")} for e in entries]
    else:
        res = [dict(e, bbox=e.get("bbox") or _mask_box(e)) for e in entries]
        for r in res:
            r.pop("segmentation", None)
    with contextlib.redirect_stdout(io.StringIO()):
        ev = COCOeval(gt.coco, gt.coco.loadRes(copy.deepcopy(res)), iou_type)
        ev.params.imgIds = image_ids
        ev.params.catIds = cats
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    prec = ev.eval["precision"][:, :, :, 0, -1]  # [IoU, recall, category], area all, 100 detections

    def mean(p: np.ndarray) -> float | None:
        p = p[p > -1]
        return float(p.mean()) if p.size else None

    per = {c: mean(prec[:, :, k]) for k, c in enumerate(cats)}
    pr = {c: prec[0, :, k].tolist() for k, c in enumerate(cats) if has_gt[c]}
    return {"ap": mean(prec), "ap50": mean(prec[0]), "ap75": mean(prec[5]), "per_class": per, "pr": pr}


def _mask_box(e: dict) -> list[float]:
    from pycocotools import mask as mask_utils

    return [float(v) for v in mask_utils.toBbox(e["segmentation"])]


def read_panoptic_ids(gt: GroundTruth, image_id: int) -> np.ndarray:
    """The ground-truth segment-id map of one image: id = R + 256·G + 256²·B."""
    import cv2

    path = gt.panoptic_dir / gt.panoptic[image_id]["file_name"]
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    h, w = gt.images[image_id]["height"], gt.images[image_id]["width"]
    if img is None or img.shape != (h, w, 3) or img.dtype != np.uint8:
        raise OutputError(f"{path}: not an 8-bit RGB panoptic PNG of {w}×{h}; re-run the walk into a fresh --out")
    img = img.astype(np.int64)
    return img[..., 2] + 256 * img[..., 1] + 65536 * img[..., 0]  # OpenCV gives BGR


def combine(entries: list[dict], hw: tuple[int, int]) -> tuple[np.ndarray, dict]:
    """Instances merged into one segment map as panopticapi's combine step does.

    In order of falling score (ties in file order), those scored at least
    CONFIDENCE_THR: an empty mask is skipped, a mask more than OVERLAP_THR
    covered by those placed before it is dropped, and the rest takes its free
    pixels. Returns the map (0 = nothing, segments 1, 2, ...) and id → category.
    """
    from pycocotools import mask as mask_utils

    kept = sorted((e for e in entries if e["score"] >= CONFIDENCE_THR), key=lambda e: -e["score"])
    pan = np.zeros(hw, np.int64)
    cats: dict[int, int] = {}
    if not kept:
        return pan, cats
    masks = mask_utils.decode([e["segmentation"] for e in kept])
    boxes = mask_utils.toBbox([e["segmentation"] for e in kept]).astype(int)
    for k, (x, y, w, h) in enumerate(boxes):
        m = masks[y:y + h, x:x + w, k].astype(bool)
        area = int(np.count_nonzero(m))
        if area == 0:
            continue
        window = pan[y:y + h, x:x + w]
        free = m & (window == 0)
        if (area - int(np.count_nonzero(free))) / area > OVERLAP_THR:
            continue
        cats[len(cats) + 1] = kept[k]["category_id"]
        window[free] = len(cats)
    return pan, cats


def matched_ious(dts: list[dict], gts: list[dict], hw: tuple[int, int]) -> list[float]:
    """Per ground-truth instance: the IoU of the prediction paired with it, 0 when none.

    Pairs are formed one to one, greedily in order of falling IoU (IoU > 0)."""
    from pycocotools import mask as mask_utils

    if not gts:
        return []
    if not dts:
        return [0.0] * len(gts)
    g = [gt_rle(a, hw) for a in gts]
    ious = np.asarray(mask_utils.iou([d["segmentation"] for d in dts], g, [0] * len(g)), dtype=np.float64)
    best = np.zeros(len(gts))
    used_d, used_g = set(), set()
    order = np.argsort(-ious, axis=None, kind="stable")
    for flat in order:
        d, j = divmod(int(flat), len(gts))
        if ious[d, j] <= 0:
            break
        if d not in used_d and j not in used_g:
            used_d.add(d)
            used_g.add(j)
            best[j] = ious[d, j]
    return best.tolist()


def gt_rle(ann: dict, hw: tuple[int, int]) -> dict:
    """A ground-truth annotation's mask as compressed RLE (polygons are merged as COCO.annToRLE does)."""
    from pycocotools import mask as mask_utils

    seg = ann["segmentation"]
    if isinstance(seg, list):
        return mask_utils.merge(mask_utils.frPyObjects(seg, *hw))
    if isinstance(seg["counts"], list):
        return mask_utils.frPyObjects(seg, *hw)
    return seg


def semantic_counts(sem: dict, pairs: dict, pred_area: dict, gt_segments: dict, pred_categories: dict) -> None:
    """Add one image's per-class [intersection, ground truth, prediction] pixels (void left out) into ``sem``."""
    for seg in gt_segments.values():
        if seg["category_id"] in sem:
            sem[seg["category_id"]][1] += seg["area"]
    for p, area in pred_area.items():
        sem[pred_categories[p]][2] += area - pairs.get((0, p), 0)
    for (g, p), inter in pairs.items():
        seg = gt_segments.get(g)
        if seg is not None and seg["category_id"] == pred_categories[p]:
            sem[seg["category_id"]][0] += inter


def pixel_scores(gt: GroundTruth, entries: list[dict], image_ids: list[int]) -> dict:
    """PQ counts per category, matched IoUs per ground-truth instance and semantic pixel counts, per class."""
    by_image: dict[int, list] = {}
    for e in entries:
        by_image.setdefault(e["image_id"], []).append(e)
    pq_total: dict = {}
    bands = occlusion.new_counts() if occlusion.has_visibility(gt) else None
    inst = {c: [] for c in gt.things}
    sem = {c: [0, 0, 0] for c in gt.things}
    for i in image_ids:
        hw = (gt.images[i]["height"], gt.images[i]["width"])
        dets = by_image.get(i, [])
        pan, cats = combine(dets, hw)
        segs = {s["id"]: s for s in gt.panoptic[i]["segments_info"]}
        pairs, parea = segment_overlaps(read_panoptic_ids(gt, i), pan)
        trace: dict = {}
        pq_accumulate(pq_total, pq_image(pairs, parea, segs, cats, trace=trace))
        if bands is not None:
            occlusion.add_image(bands, trace, pairs, occlusion.fractions(gt, i))
        semantic_counts(sem, pairs, parea, segs, cats)
        anns = gt.coco.loadAnns(gt.coco.getAnnIds(imgIds=[i], iscrowd=False))
        kept = [d for d in dets if d["score"] >= CONFIDENCE_THR]
        for c in gt.things:
            inst[c] += matched_ious([d for d in kept if d["category_id"] == c],
                                    [a for a in anns if a["category_id"] == c], hw)
    return {"pq": pq_total, "instance": inst, "semantic": sem, "bands": bands}


def _mean(values) -> float | None:
    values = list(values)
    return float(np.mean(values)) if values else None


def summarise(gt: GroundTruth, image_ids: list[int], n_pred: int, segm: dict | None, bbox: dict,
              pix: dict | None) -> dict:
    """The figures of metrics.json (docs/evaluation.md names each one)."""
    cats = sorted(gt.things)
    pq, pq_per = pq_average(pix["pq"], cats) if pix else ({"pq": None, "sq": None, "rq": None, "n": 0}, {})
    per_class = {}
    for c in cats:
        ious = pix["instance"][c] if pix else []
        i, g, p = pix["semantic"][c] if pix else (0, 0, 0)
        per_class[gt.things[c]] = {
            "category_id": c,
            "gt_instances": len(gt.coco.getAnnIds(imgIds=image_ids, catIds=[c], iscrowd=False)),
            "segm_ap": segm["per_class"][c] if segm else None,
            "bbox_ap": bbox["per_class"][c],
            **({k: pq_per[c][k] for k in ("pq", "sq", "rq", "tp", "fp", "fn")} if pix else {}),
            "instance_iou": _mean(ious) if pix else None,
            "dice": _mean(2 * v / (1 + v) for v in ious) if pix else None,
            "semantic_iou": (i / (g + p - i) if g + p - i > 0 else None) if pix else None,
        }
    all_ious = [v for c in cats for v in (pix["instance"][c] if pix else [])]
    return {
        "images": len(image_ids), "predictions": n_pred,
        "gt_instances": sum(v["gt_instances"] for v in per_class.values()),
        "segm_ap": segm["ap"] if segm else None, "segm_ap50": segm["ap50"] if segm else None,
        "segm_ap75": segm["ap75"] if segm else None,
        "bbox_ap": bbox["ap"], "bbox_ap50": bbox["ap50"], "bbox_ap75": bbox["ap75"],
        "pq": pq["pq"], "sq": pq["sq"], "rq": pq["rq"], "pq_classes": pq["n"],
        "instance_iou": _mean(all_ious) if pix else None,
        "dice": _mean(2 * v / (1 + v) for v in all_ious) if pix else None,
        "semantic_miou": _mean(v["semantic_iou"] for v in per_class.values() if v["semantic_iou"] is not None)
        if pix else None,
        "per_class": per_class,
        "settings": {"confidence_thr": CONFIDENCE_THR, "overlap_thr": OVERLAP_THR, "pq_match_iou": 0.5,
                     "void_share": 0.5, "max_detections": 100},
    }


def evaluate(gt: GroundTruth, preds: Predictions, image_ids: list[int]) -> tuple[dict, dict]:
    """(metrics, precision-recall curves) of ``preds`` on the images ``image_ids`` of ``gt``.

    Predictions for images outside ``image_ids`` are left out; box-only
    predictions get box AP only (every mask figure None)."""
    chosen = set(image_ids)
    entries = [e for e in preds.entries if e["image_id"] in chosen]
    segm = coco_scores(gt, entries, image_ids, "segm") if preds.has_masks else None
    bbox = coco_scores(gt, entries, image_ids, "bbox")
    pix = pixel_scores(gt, entries, image_ids) if preds.has_masks else None
    curves = {gt.things[c]: v for c, v in (segm or bbox)["pr"].items()}
    metrics = summarise(gt, image_ids, len(entries), segm, bbox, pix)
    metrics["occlusion"] = None  # no visible fractions (outputs.amodal) or no masks
    if pix is not None and pix["bands"] is not None:
        metrics["occlusion"] = occlusion.summary(occlusion.band_ap(gt, entries, image_ids), pix["bands"])
    return rounded(metrics), curves


def rounded(obj, digits: int = 12):
    """``obj`` with every float rounded to ``digits`` decimals: COCOeval's 0.9999999999999998 is reported as
    the 1.0 it stands for, and the file is the same on any machine."""
    if isinstance(obj, float):
        return round(obj, digits)
    if isinstance(obj, dict):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, list):
        return [rounded(v, digits) for v in obj]
    return obj

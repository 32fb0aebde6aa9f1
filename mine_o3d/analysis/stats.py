"""Dataset statistics: what ``python -m mine_o3d.stats OUT`` writes to OUT/stats/.

Per class: annotation count, total area and mean area (the three charts of
Kilian et al. 2024), COCO size buckets, pieces per instance and distance from the
camera; per frame: instances visible; along the tunnel: which stations the
camera covered; with amodal masks (outputs.amodal), the visible fractions per
class and the hidden instances. Everything is read back from the dataset's own files
(instances.json through pycocotools, label and depth PNGs, groundtruth.txt).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from ..core.errors import OutputError
from ..dataset.reader import class_table, fail, grid_of, read_json, read_map
from ..dataset.writers.files import write_json
from ..dataset.writers.png import write_bytes

SIZE_BUCKETS = (("small", 0, 32**2), ("medium", 32**2, 96**2), ("large", 96**2, float("inf")))  # COCO's


def check_coco(ann_file: Path, data, by_id) -> None:
    """Refuse an instances.json that is not the COCO structure stats reads (pycocotools asserts
    or raises KeyError on one), naming the file and the first entry that is wrong."""
    if not isinstance(data, dict) or not all(isinstance(data.get(k), list) for k in ("images", "annotations")):
        raise fail(ann_file, "not COCO instances (a mapping with 'images' and 'annotations' lists)")
    ids = set()
    for i, im in enumerate(data["images"]):
        if not (isinstance(im, dict) and isinstance(im.get("id"), int) and all(
                isinstance(im.get(k), str) or im.get(k) is None for k in ("label_file", "depth_file", "scene"))):
            raise fail(ann_file, f"images[{i}] is not a COCO image (an integer id, file names as strings)")
        ids.add(im["id"])
    for i, a in enumerate(data["annotations"]):
        if not (isinstance(a, dict) and all(isinstance(a.get(k), int) for k in ("id", "image_id", "category_id",
                                                                                 "instance_id"))
                and a["image_id"] in ids and a["category_id"] in by_id and isinstance(a.get("area"), (int, float))):
            raise fail(ann_file, f"annotations[{i}] is not an annotation of this dataset (id, instance_id, area, "
                                  "a known category_id and an image_id of images)")


def trajectory_coverage(out: Path) -> list[dict]:
    """Per scene: frames, path length and mean step, from its groundtruth.txt."""
    coverage = []
    for sdir in sorted((out / "scenes").iterdir()) if (out / "scenes").is_dir() else []:
        gt = sdir / "groundtruth.txt"
        if gt.is_file():
            try:
                rows = np.loadtxt(gt, comments="#", ndmin=2)
            except ValueError:
                raise OutputError(f"{gt}: not a TUM trajectory (rows of 8 numbers); re-run the walk into a fresh "
                                  "--out") from None
            step = np.linalg.norm(np.diff(rows[:, 1:4], axis=0), axis=1)
            coverage.append({"scene": sdir.name, "frames": int(len(rows)),
                             "path_length_m": float(step.sum()),
                             "mean_step_m": float(step.mean()) if len(step) else 0.0})
    return coverage


def class_summary(areas: list, pieces: list, distances: list) -> dict:
    """One class's figures from its annotations' areas, piece counts and median distances."""
    a = np.array(areas, dtype=np.float64)
    return {
        "count": int(len(a)),
        "total_area": int(a.sum()),
        "mean_area": float(a.mean()) if len(a) else 0.0,
        "size_buckets": {b: int(((a >= lo) & (a < hi)).sum()) for b, lo, hi in SIZE_BUCKETS},
        "mean_pieces": float(np.mean(pieces)) if pieces else 0.0,
        "multi_piece": int(np.sum(np.array(pieces) > 1)),
        "median_distance_m": float(np.median(distances)) if distances else None,
    }


VISIBILITY_BANDS = (("0.75–1", 0.75, 1.01), ("0.25–0.75", 0.25, 0.75), ("0–0.25", 0.0, 0.25))  # [lo, hi)


def visibility(data: dict, table) -> dict | None:
    """Per class, with amodal masks (outputs.amodal): annotations per visible-fraction band, a 10-bin histogram
    of their visible fractions (0–0.1 … 0.9–1) and the hidden instances (``hidden_annotations``); None
    without amodal masks."""
    if "hidden_annotations" not in data:
        return None
    frac: dict[str, list] = defaultdict(list)
    for a in data["annotations"]:
        frac[table.by_id[a["category_id"]].name].append(float(a["visible_fraction"]))
    hidden: dict[str, int] = defaultdict(int)
    for a in data["hidden_annotations"]:
        hidden[table.by_id[a["category_id"]].name] += 1
    out = {}
    for name in table.thing_names:
        v = np.array(frac.get(name, []))
        out[name] = {"bands": {b: int(((v >= lo) & (v < hi)).sum()) for b, lo, hi in VISIBILITY_BANDS},
                     "histogram": np.histogram(v, bins=10, range=(0.0, 1.0))[0].tolist(),
                     "mean": float(v.mean()) if len(v) else None, "hidden": hidden.get(name, 0)}
    return out


def frame_maps(out: Path, img: dict, cameras: dict) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The label map and depth (metres) of COCO image ``img``, or (None, None) where it has not both."""
    dpath, lpath, scene = img.get("depth_file"), img.get("label_file"), img.get("scene")
    if not (dpath and lpath and scene and (out / dpath).is_file() and (out / lpath).is_file()):
        return None, None
    if scene not in cameras:
        cameras[scene] = grid_of(out / "scenes" / scene / "camera.json")
    cols, rows, scale = cameras[scene]
    return read_map(out / lpath, cols, rows), read_map(out / dpath, cols, rows).astype(np.float64) / scale


def compute(out: Path) -> dict:
    """Statistics of the dataset in ``out`` as a JSON-ready dict."""
    import contextlib
    import io

    from pycocotools.coco import COCO

    ann_file = out / "annotations" / "instances.json"
    if not ann_file.is_file():
        raise OutputError(f"{ann_file}: not found; stats need a dataset written with outputs.coco: true")
    data = read_json(ann_file)  # a truncated or corrupt file fails here, with its name
    table = class_table(out)
    check_coco(ann_file, data, table.by_id)
    coco = COCO()
    coco.dataset = data
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints progress
        coco.createIndex()
    dist: dict[str, list] = defaultdict(list)
    pieces: dict[str, list] = defaultdict(list)
    areas: dict[str, list] = defaultdict(list)
    per_frame = []
    cameras: dict[str, tuple[int, int, float]] = {}
    for img in coco.loadImgs(sorted(coco.getImgIds())):
        anns = coco.loadAnns(coco.getAnnIds(imgIds=img["id"]))
        per_frame.append({"image_id": img["id"], "scene": img.get("scene"), "frame": img.get("frame"),
                          "instances": len(anns)})
        lab, dep = frame_maps(out, img, cameras)
        for a in anns:
            name = table.by_id[a["category_id"]].name
            areas[name].append(a["area"])
            pieces[name].append(a.get("num_pieces", 1))
            if lab is not None:  # label and depth maps are at grid resolution, like each other
                m = (lab == a["instance_id"]) & (dep > 0)
                if m.any():
                    dist[name].append(float(np.median(dep[m])))
    per_class = {name: class_summary(areas.get(name, []), pieces.get(name, []), dist.get(name, []))
                 for name in table.thing_names}
    coverage = trajectory_coverage(out)
    vis = np.array([f["instances"] for f in per_frame]) if per_frame else np.zeros(1)
    seen = visibility(data, table)
    return {
        **({"visible_fraction": seen} if seen is not None else {}),
        "images": len(per_frame),
        "annotations": int(sum(c["count"] for c in per_class.values())),
        "per_class": per_class,
        "colors": {c.name: list(c.color) for c in table.classes if c.isthing},
        "per_frame": {"mean_instances": float(vis.mean()), "max_instances": int(vis.max()),
                      "frames_without_instances": int((vis == 0).sum()),
                      "instances": [f["instances"] for f in per_frame]},
        "trajectory": coverage,
    }


def _save(fig, path: Path) -> None:
    """The figure as PNG bytes, written in one go (a full disk is an OSError that names ``path``)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    write_bytes(path, buf.getvalue())


def _charts(sdir: Path, stats: dict) -> None:
    """per_class.png and distributions.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per = stats["per_class"]
    names = list(per)
    ticks = (range(len(names)), [n.replace("_", "\n") for n in names])
    colors = [np.array(stats["colors"][n]) / 255 for n in names]
    charts = (("count", "annotations"), ("total_area", "total area (px)"), ("mean_area", "mean area (px)"))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), dpi=100)
    for ax, (key, title) in zip(axes, charts):
        vals = [per[n][key] for n in names]
        ax.bar(range(len(names)), vals, color=colors)
        ax.set_xticks(*ticks, fontsize=8)
        ax.set_title(title)
        for i, v in enumerate(vals):
            ax.text(i, v, f"{v:,.0f}", ha="center", va="bottom", fontsize=7)
    fig.suptitle("Per class: count, total area, mean area")
    fig.tight_layout()
    _save(fig, sdir / "per_class.png")
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), dpi=100)
    bottom = np.zeros(len(names))
    for b, _, _ in SIZE_BUCKETS:
        v = np.array([per[n]["size_buckets"][b] for n in names], dtype=float)
        axes[0].bar(range(len(names)), v, bottom=bottom, label=b)
        bottom += v
    axes[0].set_xticks(*ticks, fontsize=8)
    axes[0].set_title("COCO size buckets")
    axes[0].legend(fontsize=8)
    axes[1].bar(range(len(names)), [per[n]["median_distance_m"] or 0 for n in names], color=colors)
    axes[1].set_xticks(*ticks, fontsize=8)
    axes[1].set_title("median distance from camera (m)")
    axes[2].plot(stats["per_frame"]["instances"], lw=1)
    axes[2].set_title("instances visible per frame")
    axes[2].set_xlabel("image")
    fig.tight_layout()
    _save(fig, sdir / "distributions.png")
    plt.close(fig)


def _summary_md(stats: dict) -> str:
    per = stats["per_class"]
    lines = ["# Dataset statistics", "", f"{stats['images']} images, {stats['annotations']} annotations.", "",
             "| class | count | total area px | mean area px | small / medium / large | mean pieces | median distance "
             "m |",
             "|---|---|---|---|---|---|---|"]
    for n, c in per.items():
        sb = c["size_buckets"]
        md = "–" if c["median_distance_m"] is None else f"{c['median_distance_m']:.1f}"
        lines.append(f"| {n} | {c['count']} | {c['total_area']:,} | {c['mean_area']:,.0f} | {sb['small']} / "
                     f"{sb['medium']} / {sb['large']} | {c['mean_pieces']:.2f} | {md} |")
    pf = stats["per_frame"]
    lines += ["", f"Instances visible per frame: mean {pf['mean_instances']:.1f}, max {pf['max_instances']}, "
              f"{pf['frames_without_instances']} frames without any."]
    for t in stats["trajectory"]:
        lines.append(f"Trajectory {t['scene']}: {t['frames']} frames over {t['path_length_m']:.1f} m "
                     f"({t['mean_step_m']:.2f} m per frame).")
    lines += _visibility_md(stats.get("visible_fraction"))
    lines += ["", "![per class](per_class.png)", "", "![distributions](distributions.png)", ""]
    return "\n".join(lines)


STATS_FILES = ("stats/per_class.png", "stats/distributions.png", "stats/stats.json", "stats/summary.md")
SHEET_FILE = "previews/contact_sheet.png"


def _visibility_md(seen: dict | None) -> list[str]:
    """The visible-fraction table of summary.md (datasets with amodal masks)."""
    if seen is None:
        return []
    bands = [b for b, _, _ in VISIBILITY_BANDS]
    lines = ["", "Visible fraction (visible / amodal pixels) of the annotations, and the hidden instances:", "",
             "| class | " + " | ".join(bands) + " | mean | hidden |", "|---|" + "---|" * (len(bands) + 2)]
    for n, c in seen.items():
        mean = "–" if c["mean"] is None else f"{c['mean']:.2f}"
        lines.append(f"| {n} | " + " | ".join(str(c["bands"][b]) for b in bands) + f" | {mean} | {c['hidden']} |")
    return lines


def write(out: Path, stats: dict) -> Path:
    """OUT/stats/: the charts, stats.json and summary.md (the same bytes for the same dataset)."""
    sdir = out / "stats"
    sdir.mkdir(exist_ok=True)
    _charts(sdir, stats)
    write_json(sdir / "stats.json", stats, indent=2)
    write_bytes(sdir / "summary.md", _summary_md(stats).encode("utf-8"))
    return sdir


def write_derived(out: Path, coco: bool = True) -> list[str]:
    """OUT/stats/ (when the dataset has COCO annotations) and OUT/previews/; returns the files written,
    relative to ``out``. The walk writes them into its staging directory before the rename, so that a
    finished dataset always has them; a failed write is an OSError naming the file."""
    from .preview import contact_sheet

    written = list(STATS_FILES) if coco and write(out, compute(out)) else []
    if contact_sheet(out) is not None:
        written.append(SHEET_FILE)
    return written

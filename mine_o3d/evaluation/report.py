"""The human-readable side of an evaluation: report.md and evaluation.png
(per-class bars and precision–recall curves) beside metrics.json."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PNG_NAME = "evaluation.png"


def pct(v) -> str:
    """A [0, 1] figure as a percentage with two decimals (the tables of Kilian et al. 2024), '–' when undefined."""
    return "–" if v is None else f"{100 * v:.2f}"


def report_md(m: dict, dataset: str, predictions: str) -> str:
    """report.md: the headline figures, which IoU is which, and the per-class table."""
    s = m["settings"]
    lines = [
        "# Evaluation", "",
        f"Predictions `{predictions}` on `{dataset}`: {m['images']} images, {m['gt_instances']} ground-truth "
        f"instances, {m['predictions']} predictions.", "",
        "| figure | value (%) |", "|---|---|",
        f"| mask AP (COCO AP@[.5:.95], segm) | {pct(m['segm_ap'])} |",
        f"| mask AP50 / AP75 | {pct(m['segm_ap50'])} / {pct(m['segm_ap75'])} |",
        f"| box AP (COCO AP@[.5:.95], bbox) | {pct(m['bbox_ap'])} |",
        f"| PQ / SQ / RQ (things, {m['pq_classes']} classes) | {pct(m['pq'])} / {pct(m['sq'])} / {pct(m['rq'])} |",
        f"| instance IoU (per instance, misses 0) | {pct(m['instance_iou'])} |",
        f"| instance Dice (per instance, misses 0) | {pct(m['dice'])} |",
        f"| semantic mIoU (things) | {pct(m['semantic_miou'])} |", "",
        "Which IoU is which: Kilian et al. (2024)'s \"IoU\" column is most likely the mask AP above (torchvision's",
        "evaluation prints it under \"IoU metric: segm\"); the other reading is the instance IoU. SQ is the mean",
        "IoU of PQ's matches and is never below PQ. See docs/evaluation.md.", "",
        f"PQ as panopticapi: instances scored >= {s['confidence_thr']} merged by score, an instance more than "
        f"{s['overlap_thr']} covered by higher-scored ones dropped; matches within a class at IoU > "
        f"{s['pq_match_iou']}, void left out of the union, unmatched predictions more than {s['void_share']} "
        "on void ignored.", "",
        "| class | GT | mask AP | box AP | PQ | SQ | RQ | TP / FP / FN | instance IoU | Dice | semantic IoU |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, c in m["per_class"].items():
        counts = f"{c['tp']} / {c['fp']} / {c['fn']}" if "tp" in c else "–"
        lines.append(f"| {name} | {c['gt_instances']} | {pct(c['segm_ap'])} | {pct(c['bbox_ap'])} | "
                     f"{pct(c.get('pq'))} | {pct(c.get('sq'))} | {pct(c.get('rq'))} | {counts} | "
                     f"{pct(c['instance_iou'])} | {pct(c['dice'])} | {pct(c['semantic_iou'])} |")
    lines += occlusion_lines(m.get("occlusion"))
    lines += ["", f"![per-class figures and precision–recall curves]({PNG_NAME})", ""]
    return "\n".join(lines)


def occlusion_lines(bands: list[dict] | None) -> list[str]:
    """The visible-fraction table of report.md (a dataset walked with outputs.amodal), or nothing."""
    if not bands:
        return []
    lines = ["", "By visible fraction (outputs.amodal): ground truth of the band alone; a false positive in the band "
             "of the instance it overlaps most, in every band when it overlaps none; PQ pooled over the classes.",
             "", "| visible fraction | GT | mask AP | PQ | SQ | RQ | TP / FP / FN |", "|---|---|---|---|---|---|---|"]
    for b in bands:
        lines.append(f"| {b['band']} | {b['gt_instances']} | {pct(b['segm_ap'])} | {pct(b['pq'])} | {pct(b['sq'])} | "
                     f"{pct(b['rq'])} | {b['tp']} / {b['fp']} / {b['fn']} |")
    return lines


def chart(path: Path, m: dict, curves: dict) -> None:
    """Per-class bars (mask AP, PQ, instance IoU) and precision against recall at IoU 0.5."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..core.classes import BY_NAME

    names = list(m["per_class"])
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(13, 4.5), dpi=100)
    keys = (("segm_ap", "mask AP"), ("pq", "PQ"), ("instance_iou", "instance IoU"))
    x = np.arange(len(names))
    for k, (key, label) in enumerate(keys):
        vals = [m["per_class"][n].get(key) or 0.0 for n in names]
        ax0.bar(x + (k - 1) * 0.27, vals, width=0.27, label=label)
    ax0.set_xticks(x, [n.replace("_", "\n") for n in names], fontsize=8)
    ax0.set_ylim(0, 1)
    ax0.set_title("per class")
    ax0.legend(fontsize=8)
    recall = np.linspace(0, 1, 101)  # COCOeval's recall thresholds
    for n, p in curves.items():
        p = np.asarray(p, dtype=float)
        color = np.array(BY_NAME[n].color) / 255 if n in BY_NAME else None
        ax1.plot(recall[p > -1], p[p > -1], label=n, color=color)
    ax1.set_xlim(0, 1)
    ax1.set_ylim(0, 1.02)
    ax1.set_xlabel("recall")
    ax1.set_ylabel("precision")
    ax1.set_title("precision–recall at IoU 0.5" + ("" if curves else " (no predictions)"))
    if curves:
        ax1.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)

"""CLI: ``python -m mine_o3d.evaluate --dataset OUT --predictions FILE --out DIR [--images SPLIT]``.

Scores any model's predictions (COCO results: image_id, category_id,
segmentation as RLE or polygons, score) against the dataset's own ground
truth and writes DIR/metrics.json, DIR/report.md and DIR/evaluation.png.
Exit status: 0 on success, 2 on bad input (one line naming the file and
entry), with nothing written.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

from ..core.errors import OutputError
from .common import OneLineParser, one_line_errors

FILES = ("metrics.json", "report.md", "evaluation.png")


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="python -m mine_o3d.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", required=True, help="dataset directory written by mine_o3d.walk (its annotations/ "
                                                    "and panoptic/ are the ground truth)")
    p.add_argument("--predictions", required=True,
                   help="COCO results JSON: a list of {image_id, category_id, segmentation (RLE or polygons), "
                        "score}; entries with bbox and no segmentation get box metrics only")
    p.add_argument("--out", required=True, help="directory for metrics.json, report.md and evaluation.png "
                                                "(created; those three files are replaced)")
    p.add_argument("--images", default=None,
                   help="score only these images: a file of image ids or scene names (one a line), or scene "
                        "names separated by commas (default: every image)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    return p


def check_out(out: Path) -> None:
    """Refuse an --out that cannot become a directory before anything is computed."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: --out exists and is not a directory; name a directory")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{out}: a part of the path is a file ({parent}); name a directory")
            break


def write_outputs(out: Path, metrics: dict, curves: dict, dataset: Path, predictions: Path) -> None:
    """The three files, made in a temporary folder beside ``out`` and moved in (replacing older ones)."""
    from ..dataset.writers.files import write_json
    from ..evaluation.report import chart, report_md

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    try:
        write_json(tmp / "metrics.json", metrics, indent=2)
        (tmp / "report.md").write_text(report_md(metrics, str(dataset), str(predictions)), encoding="utf-8")
        chart(tmp / "evaluation.png", metrics, curves)
        out.mkdir(exist_ok=True)
        for name in FILES:
            os.replace(tmp / name, out / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run(dataset: Path, predictions: Path, out: Path | None = None, images: str | None = None) -> dict:
    """Score ``predictions`` on ``dataset`` (restricted to ``images``); write into ``out`` when given.

    The library entry point of ``python -m mine_o3d.evaluate``; returns metrics.json's content.
    Bad input raises a MineO3DError before anything is written."""
    from ..evaluation.predictions import load_predictions
    from ..evaluation.score import evaluate, load_ground_truth, select_images

    if out is not None:
        check_out(Path(out))
    gt = load_ground_truth(Path(dataset))
    image_ids = select_images(gt, images)
    preds = load_predictions(Path(predictions), gt.sizes(), set(gt.things))
    metrics, curves = evaluate(gt, preds, image_ids)
    if out is not None:
        write_outputs(Path(out), metrics, curves, Path(dataset), Path(predictions))
    return metrics


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        from ..evaluation.report import pct

        if not args.out.strip():
            raise OutputError("--out is empty; name a directory for the evaluation")
        m = run(Path(args.dataset), Path(args.predictions), Path(args.out), args.images)
        if not args.quiet:
            print(f"mask AP {pct(m['segm_ap'])}  box AP {pct(m['bbox_ap'])}  PQ {pct(m['pq'])}  "
                  f"instance IoU {pct(m['instance_iou'])}  Dice {pct(m['dice'])}  semantic mIoU "
                  f"{pct(m['semantic_miou'])}  ({m['images']} images)")
            print(f"wrote {Path(args.out) / 'metrics.json'}, report.md, evaluation.png")
        return 0

    return one_line_errors(body)


if __name__ == "__main__":
    sys.exit(main())

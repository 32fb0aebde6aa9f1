"""CLI: ``python -m mine_o3d.evaluate --dataset OUT --predictions FILE --out DIR [--images SPLIT]``.

Scores any model's predictions (COCO results: image_id, category_id,
segmentation as RLE or polygons, score) against the dataset's own ground
truth and writes DIR/metrics.json, DIR/report.md and DIR/evaluation.png.
Exit status: 0 on success, 2 on bad input (one line naming the file and
entry), with nothing written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..core.errors import OutputError
from ..evaluation.run import run
from .common import OneLineParser, one_line_errors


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

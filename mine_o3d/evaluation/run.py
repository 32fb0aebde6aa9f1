"""Scoring a model's predictions on a dataset and writing the evaluation:
the library entry point of ``python -m mine_o3d.evaluate``."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from ..core.errors import OutputError

FILES = ("metrics.json", "report.md", "evaluation.png")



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
    from .report import chart, report_md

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
    from .predictions import load_predictions
    from .score import evaluate, load_ground_truth, select_images

    if out is not None:
        check_out(Path(out))
    gt = load_ground_truth(Path(dataset))
    image_ids = select_images(gt, images)
    preds = load_predictions(Path(predictions), gt.sizes(), set(gt.things))
    metrics, curves = evaluate(gt, preds, image_ids)
    if out is not None:
        write_outputs(Path(out), metrics, curves, Path(dataset), Path(predictions))
    return metrics

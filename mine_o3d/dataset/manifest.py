"""The files a run writes once every frame is committed: the COCO files
(merged from the frame records, ids in frame order) and ``dataset.json``.

``dataset.json`` stays small whatever the frame count: it names its list of
files, ``files.sha256`` (mine_o3d.dataset.records), instead of holding it."""

from __future__ import annotations

import platform
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from .. import __version__
from ..config import Config, resolved_dict
from ..core.classes import class_table
from .records import FILE_LIST, read_record
from .writers.coco import CocoStreamWriter
from .writers.files import write_json


def merge_annotations(tmp: Path, cfg: Config, scenes: list[str]) -> tuple[Counter, dict[str, str]]:
    """Write ``annotations/`` from the records of every frame of ``scenes``,
    one record at a time (memory stays flat). Returns the annotations per
    class name and every file the records name (relative to ``tmp``) with its sha256."""
    o = cfg.outputs
    table = class_table(cfg)
    coco = CocoStreamWriter(tmp / "annotations", __version__, cfg.seed, instances=o.coco, panoptic=o.panoptic,
                            classes=table)
    per_class: Counter = Counter()
    files: dict[str, str] = {}
    for name in scenes:
        bop = []
        for f in range(cfg.trajectory.frames):  # every walk has exactly this many
            rec = read_record(tmp, name, f)
            files.update(rec["sha256"])  # of the bytes written (or verified on --resume)
            if "image" in rec:
                for a in coco.add_frame(rec):
                    per_class[table.by_id[a["category_id"]].name] += 1
            if o.bop:
                bop.append(rec["bop"])
        if o.bop:  # the scene's BOP files from its frames' entries
            from ..products.bop import write_scene_files
            from .records import file_digest

            files.update({rel: file_digest(tmp / rel) for rel in write_scene_files(tmp, name, bop)})
    coco.close()
    return per_class, files


def versions() -> dict:
    """The versions that decide a dataset's bytes besides mine_o3d's own."""
    import open3d

    return {"python": platform.python_version(), "numpy": np.__version__, "open3d": open3d.__version__,
            "platform": sys.platform}


def write_manifest(tmp: Path, cfg: Config, config_path: str | None, counts: dict, seconds: dict) -> None:
    """``dataset.json``: what made the dataset (version, config, seed, classes),
    its counts, the seconds per stage and the name of the list of every
    other file it holds (``files.sha256``: what ``--overwrite`` may replace)."""
    manifest = {
        "mine_o3d": __version__,
        "config_file": config_path,
        "config": resolved_dict(cfg),
        "seed": cfg.seed,
        "classes": class_table(cfg).manifest(),
        **({"assets": cfg.library.manifest()} if cfg.library is not None and cfg.library.assets else {}),
        "counts": counts,
        "seconds_per_stage": seconds,
        "versions": versions(),
        "files": FILE_LIST,
    }
    write_json(tmp / "dataset.json", manifest, indent=2)

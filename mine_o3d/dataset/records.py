"""Per-frame records: the commit of one frame's files, and what a resume reads.

A frame's record is written last, atomically, under ``<staging>/records/``; it
names every file of the frame with its sha256, so a frame is done exactly when
its record and all its files verify.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

RECORD_VERSION = 1


def record_path(tmp: Path, scene: str, f: int) -> Path:
    return Path(tmp) / "records" / scene / f"{f:06d}.json"


def read_record(tmp: Path, scene: str, f: int) -> dict:
    return json.loads(record_path(tmp, scene, f).read_text(encoding="utf-8"))


def frame_done(tmp: Path, scene: str, f: int, key: str) -> bool:
    """Whether frame ``f``'s record (of the run ``key``) and every file it lists are intact."""
    try:
        rec = read_record(tmp, scene, f)
        if rec.get("version") != RECORD_VERSION or rec.get("config_hash") != key:
            return False
        return all(hashlib.sha256((Path(tmp) / rel).read_bytes()).hexdigest() == digest
                   for rel, digest in rec["sha256"].items())
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False

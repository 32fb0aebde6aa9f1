"""Per-frame records: the commit of one frame's files, and what a resume reads.

A frame's record is written last, atomically, under ``<staging>/records/``; it
names every file of the frame with its sha256, so a frame is done exactly when
its record and all its files verify.

A finished dataset's own record is ``files.sha256`` at its root: every file
but itself and ``dataset.json`` (which holds the seconds per stage), one line
each, ``<sha256>  <path>`` sorted by path, the format ``sha256sum -c`` reads.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

RECORD_VERSION = 1
FILE_LIST = "files.sha256"  # at the dataset's root
_LINE = re.compile(r"([0-9a-f]{64})  ([^\\\n]+)")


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


def file_digest(path: Path) -> str:
    """The sha256 (hex) of the file at ``path``, read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_file_list(root: Path, digests: dict[str, str]) -> None:
    """``root/files.sha256`` of ``digests`` (relative POSIX path → sha256), sorted by path; written whole
    beside it, then put in place."""
    lines = []
    for rel in sorted(digests):
        if "\n" in rel or "\\" in rel:  # sha256sum would escape it; no name of a dataset holds one
            raise ValueError(f"{rel!r}: a file name with a newline or backslash cannot be listed")
        lines.append(f"{digests[rel]}  {rel}\n")
    part = Path(root) / (FILE_LIST + ".part")
    part.write_text("".join(lines), encoding="utf-8")
    os.replace(part, Path(root) / FILE_LIST)


def read_file_list(root: Path) -> dict[str, str] | None:
    """``root/files.sha256`` as {relative path: sha256}, or None where it is missing or is not such a list
    (a line that is not ``<64 hex>  <path>``, a path that is absolute or climbs out, a path listed twice)."""
    try:
        text = (Path(root) / FILE_LIST).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    out: dict[str, str] = {}
    for line in text.splitlines():
        m = _LINE.fullmatch(line)
        if m is None or m[2].startswith("/") or ".." in m[2].split("/") or m[2] in out:
            return None
        out[m[2]] = m[1]
    return out

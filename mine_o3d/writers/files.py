"""The output directory: staged in a temporary sibling, renamed into place.

An interrupted or failed run leaves nothing under OUT: everything is written
to ``<parent>/.<name>.partial-XXXX`` and renamed to OUT only at the end.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from ..errors import OutputError


def check_target(out: Path, overwrite: bool) -> None:
    """Refuse a non-empty OUT unless ``overwrite``; refuse a file in its place."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a directory; choose another --out")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise OutputError(f"{out}: directory is not empty; pass --overwrite to replace it or choose another --out")


class StagedDir:
    """Context manager: yields the staging directory ``<parent>/.<name>.partial``
    beside ``out``; on success it replaces ``out``. On an error it is removed;
    on Ctrl-C (or a kill) it stays, for ``resume``. Without ``resume`` a stale
    one from an earlier run is cleared first."""

    def __init__(self, out: Path, overwrite: bool, resume: bool = False):
        self.out = Path(out).absolute()
        self.overwrite = overwrite
        self.resume = resume
        self.path = self.out.with_name(f".{self.out.name}.partial")

    def __enter__(self) -> Path:
        check_target(self.out, self.overwrite)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists() and not self.resume:
            shutil.rmtree(self.path)
        self.path.mkdir(exist_ok=True)
        return self.path

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            if not issubclass(exc_type, KeyboardInterrupt):
                shutil.rmtree(self.path, ignore_errors=True)
            return False
        if self.out.exists():
            old = self.out.with_name(f".{self.out.name}.old-{os.getpid()}")
            os.rename(self.out, old)
            os.rename(self.path, self.out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(self.path, self.out)
        return False


def write_json(path: Path, obj, *, indent: int | None = None) -> None:
    """Deterministic JSON: sorted keys, no NaN/Inf (they raise), UTF-8."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(obj, sort_keys=True, indent=indent, allow_nan=False, separators=(",", ":") if indent is None else None)
    path.write_text(text + "\n", encoding="utf-8")

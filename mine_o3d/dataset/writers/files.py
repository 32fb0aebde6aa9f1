"""Small file writers shared by the dataset's parts."""

from __future__ import annotations

import json
from pathlib import Path


def write_json(path: Path, obj, *, indent: int | None = None) -> None:
    """Deterministic JSON: sorted keys, no NaN/Inf (they raise), UTF-8."""
    path.parent.mkdir(parents=True, exist_ok=True)
    seps = (",", ":") if indent is None else None
    text = json.dumps(obj, sort_keys=True, indent=indent, allow_nan=False, separators=seps)
    try:
        path.write_text(text + "\n", encoding="utf-8")
    except OSError as e:  # a full disk fails in write or close, which name no file
        if e.filename is not None:
            raise
        raise OSError(e.errno, e.strerror, str(path)) from None

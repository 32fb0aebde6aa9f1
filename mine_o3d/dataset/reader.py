"""Reading a mine_o3d dataset back: the one module that stats, evaluation,
mapping and training read its files with. A missing, unreadable or corrupt
file is an OutputError that names it."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from ..core.classes import BUILTIN, table_from_manifest
from ..core.errors import OutputError


def read_json(path: Path):
    """The JSON in ``path``; a missing, unreadable or corrupt file is an OutputError naming it."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        why = getattr(err, "strerror", None) or str(err).splitlines()[0][:120]
        raise OutputError(f"{path}: cannot be read as JSON ({why}); re-run the walk into a fresh --out") from None


def read_png(path: Path) -> np.ndarray:
    """The pixels of the PNG at ``path`` as stored; a corrupt file is an OutputError naming it."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise OutputError(f"{path}: cannot be decoded as a PNG; re-run the walk into a fresh --out")
    return img


def fail(path: Path, what: str) -> OutputError:
    return OutputError(f"{path}: {what}; re-run the walk into a fresh --out")


def class_table(out: Path):
    """The classes the dataset was written with (its dataset.json's), or the built-in ones."""
    manifest = out / "dataset.json"
    if not manifest.is_file():
        return BUILTIN
    data = read_json(manifest)
    try:
        return table_from_manifest(data["classes"])
    except (TypeError, KeyError, ValueError, AttributeError):
        raise fail(manifest, "its classes are not a list of {id, name, isthing, color}") from None


def grid_of(camera_file: Path) -> tuple[int, int, float]:
    """(cols, rows, depth_scale) of a scene's camera.json, which every label and depth map must match."""
    cam = read_json(camera_file)
    grid = cam.get("grid") if isinstance(cam, dict) else None
    try:
        cols, rows, scale = int(grid["cols"]), int(grid["rows"]), float(cam["depth_scale"])
    except (TypeError, KeyError, ValueError):
        raise fail(camera_file, "not a camera.json (grid cols/rows and depth_scale)") from None
    if not (cols >= 1 and rows >= 1 and scale > 0):
        raise fail(camera_file, "not a camera.json (grid cols/rows and depth_scale)")
    return cols, rows, scale


def read_map(path: Path, cols: int, rows: int) -> np.ndarray:
    """A label or depth map, which must be one channel at the ray grid's size."""
    img = read_png(path)
    if img.shape != (rows, cols):
        got = "×".join(str(n) for n in (img.shape[1], img.shape[0], *img.shape[2:]))
        raise fail(path, f"{got} pixels, but camera.json's grid is {cols}×{rows} (one channel)")
    return img

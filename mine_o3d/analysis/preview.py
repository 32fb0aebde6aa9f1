"""Looking at labels: class-coloured overlays with outlines and names, and
the contact sheet of the first frames (OUT/previews/)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..core.classes import BUILTIN, ClassTable, table_from_manifest
from ..core.errors import OutputError
from ..dataset.writers.png import write_bytes


def palette(classes: ClassTable) -> np.ndarray:
    """(256, 3) float32 RGB of each class id (0 = black)."""
    pal = np.zeros((256, 3), np.float32)
    for c in classes.classes:
        pal[c.id] = c.color
    return pal


def shaded_depth(depth_m: np.ndarray, far_m: float = 40.0) -> np.ndarray:
    """(H, W) z-depth in metres (0 or inf = none) → (H, W, 3) uint8 RGB, near bright."""
    d = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, far_m)
    g = (255 * np.clip(1 - np.log1p(d) / np.log1p(far_m), 0, 1)).astype(np.uint8)
    return cv2.cvtColor(cv2.applyColorMap(g, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB)


def overlay(rgb: np.ndarray, instance: np.ndarray, class_id: np.ndarray, min_px: int = 150,
            classes: ClassTable = BUILTIN) -> np.ndarray:
    """RGB (H, W, 3) with things (of ``classes``) tinted by class, outlined and named. Label maps
    at another resolution are mapped to the image by nearest pixel centres."""
    from ..dataset.annotate import upsample_nearest

    h, w = rgb.shape[:2]
    instance = upsample_nearest(instance, w, h)
    class_id = upsample_nearest(class_id, w, h)
    things = np.zeros(256, bool)
    things[[c.id for c in classes.classes if c.isthing]] = True
    thing = things[class_id]
    out = rgb.astype(np.float32)
    out[thing] = 0.45 * out[thing] + 0.55 * palette(classes)[class_id[thing]]
    out = np.clip(out, 0, 255).astype(np.uint8)
    for i in np.unique(instance[thing]):
        m = (instance == i).astype(np.uint8)
        if m.sum() < min_px:
            continue
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, (255, 255, 255), 1)
        x, y = _label_anchor(max(contours, key=cv2.contourArea))  # name the largest piece
        name = classes.by_id[int(class_id[instance == i][0])].name
        cv2.putText(out, name, (x, max(10, y - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def _label_anchor(contour: np.ndarray) -> tuple[int, int]:
    """Where a name goes: the outline point nearest the piece's centroid."""
    m = cv2.moments(contour)
    pts = contour[:, 0, :]
    if m["m00"] == 0:
        return int(pts[0, 0]), int(pts[0, 1])
    c = np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])
    p = pts[np.argmin(np.sum((pts - c) ** 2, axis=1))]
    return int(p[0]), int(p[1])


def _sheet_frames(scenes: list[Path], frames: int) -> list[tuple[Path, Path]]:
    """(scene folder, label file) of the tiles: the first ``frames`` frames of a single scene, or with K scenes
    the first frames of each in turn (up to ``frames`` tiles, every scene shown while there is room), so that
    the sheet of a K-variation dataset shows how its variations differ."""
    per_scene = [sorted((s / "labels").glob("*.png"))[:frames] if (s / "labels").is_dir() else [] for s in scenes]
    out, k = [], 0
    while len(out) < frames and any(k < len(p) for p in per_scene):
        out += [(s, p[k]) for s, p in zip(scenes, per_scene) if k < len(p)][: frames - len(out)]
        k += 1
    return out


def contact_sheet(out: Path, frames: int = 12, columns: int = 4, tile_width: int = 320) -> Path | None:
    """OUT/previews/contact_sheet.png from the first ``frames`` frames (of
    every scene variation in turn, when there are several): RGB where it
    exists, else shaded depth, with label overlays; each tile names its
    scene and frame."""
    import json

    scenes = sorted((out / "scenes").iterdir()) if (out / "scenes").is_dir() else []
    if not scenes or not (scenes[0] / "labels").is_dir():
        return None
    manifest = out / "dataset.json"
    classes = table_from_manifest(json.loads(manifest.read_text())["classes"]) if manifest.is_file() else BUILTIN
    tiles = []
    for s, lp in _sheet_frames(scenes, frames):
        cam = json.loads((s / "camera.json").read_text())
        inst = cv2.imread(str(lp), cv2.IMREAD_UNCHANGED)
        cls = cv2.imread(str(s / "classes" / lp.name), cv2.IMREAD_UNCHANGED)
        rgb_path, depth_path = s / "rgb" / lp.name, s / "depth" / lp.name
        if not rgb_path.is_file():
            rgb_path = rgb_path.with_suffix(".jpg")  # outputs.jpeg_quality
        if rgb_path.is_file():
            base = cv2.cvtColor(cv2.imread(str(rgb_path)), cv2.COLOR_BGR2RGB)
        elif depth_path.is_file():
            d = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED).astype(np.float64) / cam["depth_scale"]
            base = cv2.resize(shaded_depth(d), (cam["width"], cam["height"]), interpolation=cv2.INTER_NEAREST)
        else:
            base = np.full((cam["height"], cam["width"], 3), 40, np.uint8)
        tile = overlay(base, inst, cls, classes=classes)
        th = int(round(tile.shape[0] * tile_width / tile.shape[1]))
        tile = cv2.resize(tile, (tile_width, th), interpolation=cv2.INTER_AREA)
        name = lp.stem if len(scenes) == 1 else f"{s.name} {lp.stem}"
        cv2.putText(tile, name, (4, th - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    if not tiles:
        return None
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    sheet = np.vstack([np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)])
    path = out / "previews" / "contact_sheet.png"
    path.parent.mkdir(exist_ok=True)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))  # the bytes cv2.imwrite writes
    if not ok:
        raise OutputError(f"{path}: OpenCV could not encode the contact sheet")
    write_bytes(path, buf.tobytes())  # a full disk is an OSError naming the file, never a silent short file
    return path

"""One scene of a mine_o3d dataset, read back for mapping: the grid camera,
poses, per-frame depth/RGB/class maps and the ground-truth meshes, all in the
scene's local frame (world − ``local_origin``, so Open3D's float32 stays exact)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d

from ..core.errors import OutputError
from ..dataset.reader import read_json, read_png
from .poses import read_tum


@dataclass(frozen=True)
class SceneData:
    """``K``: (3, 3) float64 of the depth grid, +0.5 pixel centres; ``poses``:
    (n, 4, 4) world_from_camera in the local frame; ``origin``: local_origin."""

    root: Path
    name: str
    K: np.ndarray
    width: int
    height: int
    depth_scale: float
    max_depth_m: float
    origin: np.ndarray
    times: np.ndarray
    poses: np.ndarray
    has_rgb: bool
    has_classes: bool
    image_K: np.ndarray  # (3, 3) of the RGB image size, +0.5 pixel centres
    image_size: tuple[int, int]  # (width, height) of the RGB image

    def depth(self, f: int, ideal: bool = False) -> np.ndarray:
        """(rows, cols) float32 z-depth in metres, 0 = none: the dataset's depth sensor's (``depth/``) or, with
        ``ideal``, the raycast depth (``depth_gt/`` where the walk modelled a sensor, else ``depth/``)."""
        folder = "depth_gt" if ideal and (self.root / "depth_gt").is_dir() else "depth"
        return read_png(self.root / folder / f"{f:06d}.png").astype(np.float32) / np.float32(self.depth_scale)

    def rgb(self, f: int) -> np.ndarray | None:
        """(rows, cols, 3) uint8 RGB at the depth grid's size, or None without RGB."""
        if not self.has_rgb:
            return None
        import cv2

        img = read_png(self.root / self.rgb_name(f))[..., ::-1]
        if img.shape[:2] != (self.height, self.width):
            img = cv2.resize(img, (self.width, self.height), interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(img)

    def rgb_name(self, f: int) -> str:
        """Frame ``f``'s RGB file relative to the scene: ``rgb/<frame>.png``, or ``.jpg`` where the walk wrote
        JPEG frames (outputs.jpeg_quality)."""
        jpg = f"rgb/{f:06d}.jpg"
        return jpg if (self.root / jpg).is_file() else f"rgb/{f:06d}.png"

    def classes(self, f: int) -> np.ndarray:
        """(rows, cols) uint8 category ids, 0 = none."""
        return read_png(self.root / "classes" / f"{f:06d}.png")

    def labels(self, f: int) -> np.ndarray:
        """(rows, cols) uint16 instance ids, 0 = none."""
        return read_png(self.root / "labels" / f"{f:06d}.png")

    def meshes(self) -> list[tuple[dict, o3d.geometry.TriangleMesh]]:
        """(index entry, mesh in the local frame) for every exported instance."""
        return read_meshes(self.root, self.origin)


def read_meshes(root: Path, origin: np.ndarray) -> list[tuple[dict, o3d.geometry.TriangleMesh]]:
    """(index entry, mesh moved by −``origin`` into the local frame) for every instance scene ``root`` exports."""
    index = read_json(root / "meshes" / "instances.json")
    out = []
    for rec in index["instances"]:
        m = o3d.io.read_triangle_mesh(str(root / rec["file"]))
        if len(m.triangles) == 0:
            raise OutputError(f"{root / rec['file']}: holds no triangles; re-run the walk")
        out.append((rec, m.translate(-origin)))
    return out


def scene_names(out: Path) -> list[str]:
    """The scenes of dataset ``out``, in order."""
    return sorted(p.name for p in (Path(out) / "scenes").glob("scene_*") if p.is_dir())


def load_scene(out: Path, name: str) -> SceneData:
    """Scene ``name`` of dataset ``out``; one that lacks depth or meshes is an OutputError saying what to enable."""
    root = Path(out) / "scenes" / name
    if not (root / "camera.json").is_file():
        have = ", ".join(scene_names(out)) or "none"
        raise OutputError(f"{root}: no such scene in a mine_o3d dataset (scenes: {have}); pass --scene NAME")
    for need, key in (("depth", "outputs.depth"), ("meshes/instances.json", "outputs.meshes")):
        if not (root / need).exists():
            raise OutputError(f"{root / need}: missing; mapping needs {key}: true in the walk's YAML")
    cam = read_json(root / "camera.json")
    if cam.get("distortion"):
        raise OutputError(f"{root / 'camera.json'}: distortion {cam['distortion']}: mapping fuses and exports pinhole "
                          "depth and poses; make the dataset with camera.distortion: null")
    origin = np.array(cam["local_origin"], dtype=np.float64)
    times, poses = read_tum(root / "groundtruth.txt")
    poses = poses.copy()
    poses[:, :3, 3] -= origin
    grid = cam["grid"]
    return SceneData(root, name, np.array(grid["K"], dtype=np.float64), int(grid["cols"]), int(grid["rows"]),
                     float(cam["depth_scale"]), float(cam["max_depth_m"]), origin, times, poses,
                     (root / "rgb").is_dir(), (root / "classes").is_dir(), np.array(cam["K"], dtype=np.float64),
                     (int(cam["width"]), int(cam["height"])))

"""Regenerate the example images in docs/images/ from the bundled trajectory:

    python docs/make_examples.py

rgb.png (rendered frames), overlay.png (RGB with class-coloured masks, outlines
and names from the raycast labels of the same pose), depth.png (z-depth, near
bright): four frames in a 2×2 grid, each at half the image size. camera.png:
before and after, two frames of the same walk — the top row without rock
(tunnel.rock), randomisation (randomise) or camera model (camera.sensor,
camera.haze, outputs.jpeg_quality): a clean pinhole render of the smooth design
tunnel; the bottom row as the bundled trajectory records them.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mine_o3d import build_variation
from mine_o3d.analysis.preview import overlay, shaded_depth
from mine_o3d.config import load_config
from mine_o3d.sensors.camera import CameraFx, camera_frame
from mine_o3d.sensors.raycast import Labeller
from mine_o3d.sensors.render import renderer_for

PLAIN = {"tunnel.rock": {}, "randomise": {}, "camera.sensor": {}, "camera.haze": {}, "outputs.jpeg_quality": 0}
FRAMES = (5, 30, 40, 50)  # between them: every class large in view
HERE = Path(__file__).resolve().parent


def main() -> None:
    cfg = load_config(HERE.parent / "trajectories" / "tunnel.yaml")
    plain = before(cfg)
    var = build_variation(cfg)
    scene, traj, intr = var.scene, var.walk, var.intrinsics
    r = renderer_for(cfg, scene)
    lab = Labeller(scene, intr, cfg.grid)
    rows = {"rgb": [], "overlay": [], "depth": [], "camera": []}
    fx = CameraFx(cfg.camera.sensor, cfg.camera.haze, intr)
    for f in FRAMES:
        pose = traj.world_from_camera[f]
        rgb = r.render(intr, pose)
        labels = lab.cast(pose)
        rows["rgb"].append(rgb)
        seen = camera_frame(fx, rgb, labels.depth, traj, f, cfg.seed, var.index)
        if cfg.outputs.jpeg_quality:
            ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(seen, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, cfg.outputs.jpeg_quality])
            seen = cv2.cvtColor(cv2.imdecode(jpg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        rows["camera"].append(seen)
        rows["overlay"].append(overlay(rgb, labels.instance, labels.class_id, classes=scene.classes))
        rows["depth"].append(shaded_depth(labels.depth))
    out = HERE / "images"
    out.mkdir(exist_ok=True)
    for name, imgs in rows.items():
        small = [cv2.resize(i, (intr.width // 2, intr.height // 2), interpolation=cv2.INTER_AREA) for i in imgs]
        if name == "camera":  # before above, after below
            clean = [cv2.resize(i, (intr.width // 2, intr.height // 2), interpolation=cv2.INTER_AREA)
                     for i in plain]
            small = clean + small[1:3]
        grid = np.vstack([np.hstack(small[:2]), np.hstack(small[2:])])
        cv2.imwrite(str(out / f"{name}.png"), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
        print(out / f"{name}.png")


def before(cfg) -> list:
    """Frames FRAMES[1:3] of the bundled walk with PLAIN's keys: the smooth design tunnel, its
    looks not randomised, rendered through a clean pinhole (the equipment and the walk are the
    same: rock and randomisation draw from streams of their own). The one renderer of this
    process is left holding that scene; main() loads the bundled one after it."""
    plain_cfg = load_config(HERE.parent / "trajectories" / "tunnel.yaml", PLAIN)
    var = build_variation(plain_cfg)
    r = renderer_for(plain_cfg, var.scene)
    return [r.render(var.intrinsics, var.walk.world_from_camera[f]) for f in FRAMES[1:3]]


if __name__ == "__main__":
    main()

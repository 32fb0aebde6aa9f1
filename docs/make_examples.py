"""Regenerate the example images in docs/images/ from the bundled trajectory:

    python docs/make_examples.py

rgb.png (rendered frames), overlay.png (RGB with class-coloured masks, outlines
and names from the raycast labels of the same pose), depth.png (z-depth, near
bright): four frames in a 2×2 grid, each at half the image size. camera.png:
two frames as rendered (a pinhole, top) and as the trajectory's camera.sensor,
camera.haze and outputs.jpeg_quality record them (bottom).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mine_o3d import build_variation
from mine_o3d.camera_model import CameraFx, camera_frame
from mine_o3d.config import load_config
from mine_o3d.label import Labeller
from mine_o3d.preview import overlay, shaded_depth
from mine_o3d.render import renderer_for

FRAMES = (5, 30, 40, 50)  # between them: every class large in view
HERE = Path(__file__).resolve().parent


def main() -> None:
    cfg = load_config(HERE.parent / "trajectories" / "tunnel.yaml")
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
        if name == "camera":  # the pinhole above, the camera below
            clean = [cv2.resize(i, (intr.width // 2, intr.height // 2), interpolation=cv2.INTER_AREA)
                     for i in rows["rgb"]]
            small = clean[1:3] + small[1:3]
        grid = np.vstack([np.hstack(small[:2]), np.hstack(small[2:])])
        cv2.imwrite(str(out / f"{name}.png"), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
        print(out / f"{name}.png")


if __name__ == "__main__":
    main()

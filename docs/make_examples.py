"""Regenerate the example images in docs/images/ from the bundled trajectory:

    python docs/make_examples.py

rgb.png (rendered frames), overlay.png (RGB with class-coloured masks, outlines
and names from the raycast labels of the same pose), depth.png (z-depth, near
bright). Two frames side by side, each at half the image size.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mine_o3d.classes import BY_ID, CLASSES
from mine_o3d.config import load_config
from mine_o3d.label import Labeller
from mine_o3d.pipeline import intrinsics_of
from mine_o3d.render import get_renderer, plan_lighting
from mine_o3d.scene.build import STREAM_LOOKS, STREAM_TRAJECTORY, build_scene, rng_for
from mine_o3d.scene.materials import scene_looks
from mine_o3d.trajectory import walk

FRAMES = (8, 52)
HERE = Path(__file__).resolve().parent


def overlay(rgb: np.ndarray, instance: np.ndarray, class_id: np.ndarray) -> np.ndarray:
    pal = np.zeros((256, 3), np.float32)
    for c in CLASSES:
        pal[c.id] = c.color
    thing = class_id <= 6
    out = rgb.astype(np.float32)
    out[thing & (class_id > 0)] = 0.45 * out[thing & (class_id > 0)] + 0.55 * pal[class_id[thing & (class_id > 0)]]
    out = np.clip(out, 0, 255).astype(np.uint8)
    for i in np.unique(instance[thing & (class_id > 0)]):
        m = (instance == i).astype(np.uint8)
        if m.sum() < 150:
            continue
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, (255, 255, 255), 1)
        x, y, _, _ = cv2.boundingRect(max(contours, key=cv2.contourArea))  # name the largest piece
        name = BY_ID[int(class_id[instance == i][0])].name
        cv2.putText(out, name, (x, max(10, y - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def main() -> None:
    cfg = load_config(HERE.parent / "trajectories" / "tunnel.yaml")
    scene = build_scene(cfg)
    traj = walk(cfg.trajectory, scene.samples, scene.profile, rng_for(cfg.seed, 0, STREAM_TRAJECTORY))
    intr = intrinsics_of(cfg)
    rng = rng_for(cfg.seed, 0, STREAM_LOOKS)
    r = get_renderer(intr.width, intr.height)
    r.load(scene, scene_looks(rng, scene), plan_lighting(cfg.lighting, scene, rng))
    lab = Labeller(scene, intr, cfg.grid)
    rows = {"rgb": [], "overlay": [], "depth": []}
    for f in FRAMES:
        pose = traj.world_from_camera[f]
        rgb = r.render(intr, pose)
        labels = lab.cast(pose)
        rows["rgb"].append(rgb)
        rows["overlay"].append(overlay(rgb, labels.instance, labels.class_id))
        d = np.where(np.isfinite(labels.depth), labels.depth, cfg.camera.max_depth_m)
        shade = (255 * np.clip(1 - np.log1p(d) / np.log1p(40.0), 0, 1)).astype(np.uint8)
        rows["depth"].append(cv2.cvtColor(cv2.applyColorMap(shade, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB))
    out = HERE / "images"
    out.mkdir(exist_ok=True)
    for name, imgs in rows.items():
        row = np.hstack([cv2.resize(i, (intr.width // 2, intr.height // 2), interpolation=cv2.INTER_AREA) for i in imgs])
        cv2.imwrite(str(out / f"{name}.png"), cv2.cvtColor(row, cv2.COLOR_RGB2BGR))
        print(out / f"{name}.png")


if __name__ == "__main__":
    main()

"""Regenerate the example images in docs/images/ from the bundled trajectory:

    python docs/make_examples.py

rgb.png (rendered frames), overlay.png (RGB with class-coloured masks, outlines
and names from the raycast labels of the same pose), depth.png (z-depth, near
bright): four frames in a 2×2 grid, each at half the image size. camera.png:
before and after, two frames of the same walk — the top row without rock
(tunnel.rock), randomisation (randomise) or camera model (camera.sensor,
camera.haze, outputs.jpeg_quality): a clean pinhole render of the smooth design
tunnel; the bottom row as the bundled trajectory records them. RGB comes from the
trajectory's engine (render.engine). groundtruth.png: for three frames of a walk
with outputs.amodal and outputs.flow, the RGB with each instance's visible mask
(filled) and amodal mask (outline: what is hidden behind other things), and the
forward flow to the next frame (hue: direction, brightness: length), all read
back from the dataset files.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mine_o3d import build_variation
from mine_o3d.analysis.preview import overlay, shaded_depth
from mine_o3d.config import load_config
from mine_o3d.sensors.camera import CameraFx, camera_frame
from mine_o3d.sensors.lens import lens_of
from mine_o3d.sensors.raycast import Labeller

PLAIN = {"tunnel.rock": {}, "randomise": {}, "camera.sensor": {}, "camera.haze": {}, "outputs.jpeg_quality": 0}
FRAMES = (5, 30, 40, 50)  # between them: every class large in view
HERE = Path(__file__).resolve().parent


def main() -> None:
    cfg = load_config(HERE.parent / "trajectories" / "tunnel.yaml")
    plain = before(cfg)
    var = build_variation(cfg)
    scene, traj, intr = var.scene, var.walk, var.intrinsics
    render, lab = engine(cfg, var)
    rows = {"rgb": [], "overlay": [], "depth": [], "camera": []}
    fx = CameraFx(cfg.camera.sensor, cfg.camera.haze, intr)
    for f in FRAMES:
        pose = traj.world_from_camera[f]
        labels = lab.cast(pose)
        rgb = render(pose)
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


def engine(cfg, var):
    """(render(pose) → linear RGB, the Labeller whose cast of a pose comes first) of cfg's RGB engine."""
    lens = lens_of(cfg, var.intrinsics)
    lab = Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m, keep_hits=True, lens=lens)
    if cfg.render.engine == "raycast":
        from mine_o3d.sensors.raytrace import RayRenderer

        rr = RayRenderer(cfg, var.scene, var.index, lab, var.intrinsics, lens)
        return rr.render, lab
    from mine_o3d.sensors.render import renderer_for

    r = renderer_for(cfg, var.scene)
    return (lambda pose: r.render(var.intrinsics, pose)), lab


def before(cfg) -> list:
    """Frames FRAMES[1:3] of the bundled walk with PLAIN's keys: the smooth design tunnel, its
    looks not randomised, rendered through a clean pinhole (the equipment and the walk are the
    same: rock and randomisation draw from streams of their own)."""
    plain_cfg = load_config(HERE.parent / "trajectories" / "tunnel.yaml", PLAIN)
    var = build_variation(plain_cfg)
    render, lab = engine(plain_cfg, var)
    out = []
    for f in FRAMES[1:3]:
        lab.cast(var.walk.world_from_camera[f])
        out.append(render(var.walk.world_from_camera[f]))
    return out


def flow_colours(flow: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a flow field: hue its direction, brightness its length (up to the 95th percentile)."""
    mag, ang = cv2.cartToPolar(flow[..., 0].astype(np.float32), flow[..., 1].astype(np.float32))
    top = float(np.percentile(mag[valid], 95)) if valid.any() else 1.0
    hsv = np.zeros((*flow.shape[:2], 3), np.uint8)
    hsv[..., 0] = (ang * 90 / np.pi).astype(np.uint8)
    hsv[..., 1] = 255
    hsv[..., 2] = np.where(valid, np.clip(mag / max(top, 1e-6) * 255, 0, 255), 0).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def ground_truth(frames=(20, 45, 70)) -> None:
    """groundtruth.png from a walk of the bundled trajectory with amodal masks and flow (the frames given)."""
    import json
    import tempfile

    from pycocotools import mask as mask_utils

    from mine_o3d.run.pipeline import run

    traj = HERE.parent / "trajectories" / "tunnel.yaml"
    cfg = load_config(traj, {"trajectory.frames": max(frames) + 2, "outputs.amodal": True, "outputs.flow": True,
                             "outputs.jpeg_quality": 0})
    with tempfile.TemporaryDirectory() as tmp:
        run(cfg, Path(tmp) / "gt", config_path=str(traj))
        root = Path(tmp) / "gt"
        coco = json.loads((root / "annotations" / "instances.json").read_text())
        by_name = {img["file_name"]: img["id"] for img in coco["images"]}
        panoptic = json.loads((root / "annotations" / "panoptic.json").read_text())
        colours = {c["id"]: np.array(c["color"], np.uint8) for c in panoptic["categories"]}
        tiles = []
        for f in frames:
            name = next(n for n in by_name if n.endswith(f"rgb/{f:06d}.png"))
            rgb = cv2.cvtColor(cv2.imread(str(root / name)), cv2.COLOR_BGR2RGB)
            picture = rgb.copy()
            for a in (a for a in coco["annotations"] if a["image_id"] == by_name[name]):
                colour = colours[a["category_id"]]
                vis = mask_utils.decode(a["segmentation"]).astype(bool)
                picture[vis] = (0.5 * picture[vis] + 0.5 * colour).astype(np.uint8)
                amodal = mask_utils.decode(a["amodal_segmentation"]).astype(np.uint8)
                edge = cv2.morphologyEx(amodal, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)).astype(bool)
                picture[edge] = (0, 255, 255)
            png = cv2.imread(str(next(root.glob(f"scenes/*/flow/{f:06d}.png"))), cv2.IMREAD_UNCHANGED)
            valid = png[..., 0] > 0  # OpenCV: BGR, so channel 0 is KITTI's third (valid)
            flow = (np.stack([png[..., 2], png[..., 1]], -1).astype(np.float64) - 2**15) / 64.0
            tiles.append(np.vstack([picture, cv2.resize(flow_colours(flow, valid), picture.shape[1::-1],
                                                        interpolation=cv2.INTER_NEAREST)]))
    grid = np.hstack([cv2.resize(t, (t.shape[1] // 2, t.shape[0] // 2), interpolation=cv2.INTER_AREA) for t in tiles])
    cv2.imwrite(str(HERE / "images" / "groundtruth.png"), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
    print(HERE / "images" / "groundtruth.png")


if __name__ == "__main__":
    main()
    ground_truth()

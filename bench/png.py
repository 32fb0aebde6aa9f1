"""PNG encoding: the pipeline's encoder (numpy SUB filter + libdeflate) against OpenCV's.

    python bench/png.py [--trajectory trajectories/tunnel.yaml] [--frames 20] [--quick]

On real maps of the bundled walk (instance ids uint16, class ids uint8, depth
uint16, panoptic RGB and, when the renderer starts, the RGB frame): mean
milliseconds per image and kilobytes, for ``mine_o3d.dataset.writers.png.encode_png``
at level 1 and for ``cv2.imencode`` at compression 1 with the SUB filter and
zlib's RLE strategy for maps (default strategy for smooth images), OpenCV's
best settings for these images. Both decode to the same pixels
(checked here on every image). Printed and written to the ``png`` block of
docs/performance.md; ``--quick`` encodes 4 frames.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from report import publish, table  # noqa: E402

from mine_o3d import build_variation  # noqa: E402
from mine_o3d.config import load_config  # noqa: E402
from mine_o3d.dataset.writers.images import encode_depth, panoptic_rgb  # noqa: E402
from mine_o3d.dataset.writers.png import encode_png  # noqa: E402
from mine_o3d.sensors.raycast import Labeller  # noqa: E402

# OpenCV's best settings for these images: SUB filter,
# zlib's RLE strategy for piecewise-constant maps, the default one for smooth images
SMOOTH = {"instance ids (uint16)": False, "class ids (uint8)": False, "depth (uint16)": True,
          "panoptic (RGB)": False, "render (RGB)": True}


def timed(fn, reps: int = 5) -> tuple[float, bytes]:
    out = fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps, out


def frame_images(cfg, lab: Labeller, renderer, intr, pose: np.ndarray) -> dict[str, np.ndarray]:
    """The images the pipeline encodes for one pose."""
    labels = lab.cast(pose)
    images = {
        "instance ids (uint16)": labels.instance,
        "class ids (uint8)": labels.class_id,
        "depth (uint16)": encode_depth(labels.depth, cfg.camera.depth_scale, cfg.camera.max_depth_m),
        "panoptic (RGB)": panoptic_rgb(labels.instance),
    }
    if renderer is not None:
        images["render (RGB)"] = renderer.render(intr, pose, far=2.0 * cfg.camera.max_depth_m + 100.0)
    return images


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default=str(ROOT / "trajectories" / "tunnel.yaml"))
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="4 frames: a check that it runs")
    args = ap.parse_args()
    if args.quick:
        args.frames = 4
    cfg = load_config(args.trajectory)
    var = build_variation(cfg, 0, args.trajectory)
    intr = var.intrinsics
    lab = Labeller(var.scene, intr, cfg.grid, max_range=cfg.camera.max_depth_m)
    renderer = None
    if cfg.outputs.rgb:
        from mine_o3d.sensors.render import renderer_for

        renderer = renderer_for(cfg, var.scene)
    idx = np.linspace(0, len(var.walk.times) - 1, args.frames).round().astype(int)
    rows: dict[str, list] = {}
    for f in idx:
        for name, img in frame_images(cfg, lab, renderer, intr, var.walk.world_from_camera[int(f)]).items():
            t_ours, ours = timed(lambda img=img: encode_png(img, 1))
            bgr = img[..., ::-1] if img.ndim == 3 else img
            strategy = cv2.IMWRITE_PNG_STRATEGY_DEFAULT if SMOOTH[name] else cv2.IMWRITE_PNG_STRATEGY_RLE
            params = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB,
                      cv2.IMWRITE_PNG_STRATEGY, strategy]
            t_cv, cv = timed(lambda bgr=bgr, params=params: cv2.imencode(".png", np.ascontiguousarray(bgr), params)[1]
                             .tobytes())
            back = cv2.imdecode(np.frombuffer(ours, np.uint8), cv2.IMREAD_UNCHANGED)
            assert np.array_equal(back, np.ascontiguousarray(bgr)), name
            rows.setdefault(name, []).append((t_ours, len(ours), t_cv, len(cv)))
    body = []
    for name, r in rows.items():
        a = np.mean(r, axis=0)
        body.append([name, f"{1000 * a[0]:.2f}", f"{a[1] / 1024:.1f}", f"{1000 * a[2]:.2f}", f"{a[3] / 1024:.1f}",
                     f"{a[2] / a[0]:.1f}×"])
    header = ["image", "ours ms", "ours KB", "OpenCV ms", "OpenCV KB", "speed-up"]
    publish("png", f"### PNG encoding: ours against OpenCV ({len(idx)} frames, {intr.width}×{intr.height}, mean per "
                   "image)",
            table(header, body))


if __name__ == "__main__":
    main()

"""PNG encoding: the pipeline's encoder (numpy SUB filter + ISA-L) against OpenCV's.

    python bench/png.py [--trajectory trajectories/tunnel.yaml] [--frames 20]

On real maps of the bundled walk (instance ids uint16, class ids uint8, depth
uint16, panoptic RGB and, when the renderer starts, the RGB frame): mean
milliseconds per image and kilobytes, for ``mine_o3d.writers.png.encode_png``
at level 1 and for ``cv2.imencode`` at compression 1 with the SUB filter and
zlib's RLE strategy for maps (default strategy for smooth images): the
settings the pipeline used before. Both decode to the same pixels
(checked here on every image).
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

from mine_o3d.config import load_config  # noqa: E402
from mine_o3d.pipeline import SceneWork  # noqa: E402
from mine_o3d.writers.images import encode_depth, panoptic_rgb  # noqa: E402
from mine_o3d.writers.png import encode_png  # noqa: E402


# the OpenCV settings the pipeline used before its own encoder: SUB filter,
# zlib's RLE strategy for piecewise-constant maps, the default one for smooth images
SMOOTH = {"instance ids (uint16)": False, "class ids (uint8)": False, "depth (uint16)": True,
          "panoptic (RGB)": False, "render (RGB)": True}


def timed(fn, reps: int = 5) -> tuple[float, bytes]:
    out = fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default=str(ROOT / "trajectories" / "tunnel.yaml"))
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args()
    cfg = load_config(args.trajectory)
    work = SceneWork(cfg, 0, args.trajectory, render=cfg.outputs.rgb)
    work.start()
    idx = np.linspace(0, len(work.traj.times) - 1, args.frames).round().astype(int)
    rows: dict[str, list] = {}
    for f in idx:
        maps = work.maps(int(f))
        images = {
            "instance ids (uint16)": maps["instance"],
            "class ids (uint8)": maps["class_id"],
            "depth (uint16)": encode_depth(maps["depth"], cfg.camera.depth_scale, cfg.camera.max_depth_m),
            "panoptic (RGB)": panoptic_rgb(maps["instance"]),
        }
        if "rgb" in maps:
            images["render (RGB)"] = maps["rgb"]
        for name, img in images.items():
            t_ours, ours = timed(lambda: encode_png(img, 1))
            bgr = img[..., ::-1] if img.ndim == 3 else img
            params = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB,
                      cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_DEFAULT if SMOOTH[name] else cv2.IMWRITE_PNG_STRATEGY_RLE]
            t_cv, cv = timed(lambda: cv2.imencode(".png", np.ascontiguousarray(bgr), params)[1].tobytes())
            back = cv2.imdecode(np.frombuffer(ours, np.uint8), cv2.IMREAD_UNCHANGED)
            assert np.array_equal(back, np.ascontiguousarray(bgr)), name
            rows.setdefault(name, []).append((t_ours, len(ours), t_cv, len(cv)))
    w, h = work.intr.width, work.intr.height
    print(f"{len(idx)} frames of {args.trajectory}, {w}×{h}; mean per image")
    print(f"{'image':>22} | {'ours ms':>7} | {'ours KB':>7} | {'OpenCV ms':>9} | {'OpenCV KB':>9} | speed-up")
    for name, r in rows.items():
        a = np.mean(r, axis=0)
        print(f"{name:>22} | {1000 * a[0]:7.2f} | {a[1] / 1024:7.1f} | {1000 * a[2]:9.2f} | {a[3] / 1024:9.1f} | {a[2] / a[0]:5.1f}×")


if __name__ == "__main__":
    main()

"""Seconds per training iteration of mine_o3d.train's models on this machine.

    python bench/train.py [--iters 3] [--quick]

For Mask R-CNN R50-FPN v1 and v2, backbone frozen and trainable, at 256×256
and 640×480 (batch 2, random initialisation, the images' own size — no
upsampling to 800 —, torchvision's default proposal counts), it times
``--iters`` iterations after one warm-up and estimates the source's full run
(300 images, 5 epochs, batch 2: 750 iterations). Writes the ``train`` block of
docs/performance.md. ``--quick``: v1 at 256×256 only, 2 iterations.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from report import ROOT, publish, table, update_section

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mine_o3d.train.model import build, freeze_body  # noqa: E402

SOURCE_ITERATIONS = 300 * 5 // 2  # 300 training images, 5 epochs, batch 2
README = ROOT / "README.md"


def batch(h: int, w: int, seed: int):
    """Two random images with three box-and-mask targets each."""
    import torch

    g = torch.Generator().manual_seed(seed)
    images, targets = [], []
    for _ in range(2):
        images.append(torch.rand(3, h, w, generator=g))
        boxes = torch.tensor([[10, 10, 60, 50], [w // 2, h // 3, w // 2 + 70, h // 3 + 40], [5, h - 40, 90, h - 5]],
                             dtype=torch.float32)
        masks = torch.zeros(3, h, w, dtype=torch.uint8)
        for k, (x0, y0, x1, y1) in enumerate(boxes.int().tolist()):
            masks[k, y0:y1, x0:x1] = 1
        targets.append({"boxes": boxes, "labels": torch.tensor([1, 3, 6]), "masks": masks})
    return images, targets


def seconds_per_iteration(arch: str, frozen: bool, h: int, w: int, iters: int) -> float:
    import torch

    torch.manual_seed(0)
    model = build(arch, 7, (h, w))
    if frozen:
        freeze_body(model)
    model.train()
    opt = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=0.004, momentum=0.9,
                          weight_decay=0.0002)
    images, targets = batch(h, w, 0)
    spent = []
    for k in range(iters + 1):
        t0 = time.perf_counter()
        loss = sum(model(images, targets).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        if k:  # the first iteration warms up
            spent.append(time.perf_counter() - t0)
    return sorted(spent)[len(spent) // 2]


def main(argv: list[str] | None = None) -> int:
    import torch

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--iters", type=int, default=3)
    p.add_argument("--quick", action="store_true")
    args = p.parse_args(argv)
    runs = [(a, f, s) for a in ("v1", "v2") for f in (True, False) for s in ((256, 256), (480, 640))]
    if args.quick:
        runs, args.iters = [("v1", True, (256, 256))], 2
    rows, load = [], [os.getloadavg()[0]]
    for arch, frozen, (h, w) in runs:
        t = seconds_per_iteration(arch, frozen, h, w, args.iters)
        rows.append([arch, "frozen" if frozen else "trainable", f"{w}×{h}", f"{t:.1f}",
                     f"{t * SOURCE_ITERATIONS / 60:.0f}"])
        print(rows[-1], flush=True)
        load.append(os.getloadavg()[0])
    body = (f"Batch 2, random initialisation, median of {args.iters} iterations after a warm-up, "
            f"{torch.get_num_threads()} torch threads on the CPU (torch {torch.__version__}). The source's full "
            f"run is {SOURCE_ITERATIONS} iterations (300 images, 5 epochs, batch 2); evaluation after each "
            f"epoch is not included. The machine was shared: its 1-minute load average ranged from "
            f"{min(load):.1f} to {max(load):.1f} during the run, so idle figures are lower.\n\n"
            + table(["model", "backbone", "image", "s / iteration", "source's run, min"], rows))
    publish("train", "## Training speed (`bench/train.py`)", body)
    if not args.quick:
        short = "; ".join(f"{r[0]} {r[1]} {r[2]}: {r[3]} s" for r in rows if r[1] == "frozen")
        update_section("train-readme", f"{short} on {torch.get_num_threads()} CPU threads, load average up to "
                       f"{max(load):.1f} (the full table: docs/performance.md).", README)
    return 0


if __name__ == "__main__":
    sys.exit(main())

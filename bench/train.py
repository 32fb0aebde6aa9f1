"""Seconds per training iteration of mine_o3d.train's models on this machine.

    python bench/train.py [--iters 3] [--models v1,v2,r18] [--sizes 256x256,640x480] [--profile] [--quick]

For Mask R-CNN R50-FPN v1 and v2 (batch 2, backbone frozen and trainable) and
the light r18 model (batch 4, trainable, the from-scratch target: ≤ 1.0 s per
iteration at 256×256), random initialisation, the images' own size — no
upsampling to 800 —, it times ``--iters`` iterations after one warm-up
(median and fastest) on 2 torch threads and estimates Kilian et al.'s full run
(300 images, 5 epochs, batch 2: 750 iterations). ``--profile`` splits the r18
iteration at 256×256 into its parts: forward GFLOP per module (torch's
FlopCounterMode: the same on any machine) and the fastest seconds of the
iteration cut after the body + FPN, the RPN, the box head and the mask head
(the cuts timed in turn), and gives the GFLOP of the variants tried. Writes
the ``train`` block of docs/performance.md. ``--quick``: v1 frozen and r18 at
256×256, 2 iterations.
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

PAPER_ITERATIONS = 300 * 5 // 2  # 300 training images, 5 epochs, batch 2
README = ROOT / "README.md"


def batch(h: int, w: int, seed: int, n: int = 2):
    """``n`` random images with three box-and-mask targets each."""
    import torch

    g = torch.Generator().manual_seed(seed)
    images, targets = [], []
    for _ in range(n):
        images.append(torch.rand(3, h, w, generator=g))
        boxes = torch.tensor([[10, 10, 60, 50], [w // 2, h // 3, w // 2 + 70, h // 3 + 40], [5, h - 40, 90, h - 5]],
                             dtype=torch.float32)
        masks = torch.zeros(3, h, w, dtype=torch.uint8)
        for k, (x0, y0, x1, y1) in enumerate(boxes.int().tolist()):
            masks[k, y0:y1, x0:x1] = 1
        targets.append({"boxes": boxes, "labels": torch.tensor([1, 3, 6]), "masks": masks})
    return images, targets


BATCH = {"v1": 2, "v2": 2, "r18": 4}


def timed(step, iters: int) -> list[float]:
    """Seconds of ``iters`` calls of ``step`` after one warm-up call."""
    spent = []
    for k in range(iters + 1):
        t0 = time.perf_counter()
        step()
        if k:  # the first iteration warms up
            spent.append(time.perf_counter() - t0)
    return spent


def trainer(arch: str, frozen: bool, h: int, w: int, part: str = "all"):
    """(model, one SGD step) for ``arch``; ``part``: all, or the loss of 'body' (body + FPN), 'rpn' (+ RPN) or
    'box' (+ box head, no mask head) alone."""
    import torch

    torch.manual_seed(0)
    model = build(arch, 7, (h, w))
    if frozen:
        freeze_body(model)
    model.train()
    opt = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=0.004, momentum=0.9,
                          weight_decay=0.0002)
    images, targets = batch(h, w, 0, BATCH[arch])
    if part == "box":
        model.roi_heads.mask_roi_pool = None  # torchvision then skips the mask branch

    def loss():
        if part in ("all", "box"):
            return sum(model(images, targets).values())
        il, tg = model.transform(images, targets)
        feats = model.backbone(il.tensors)
        if part == "body":
            return sum(f.mean() for f in feats.values())
        return sum(model.rpn(il, feats, tg)[1].values())

    def step():
        value = loss()
        opt.zero_grad()
        value.backward()
        opt.step()

    return model, step


VARIANTS = {  # what was tried on the way to r18's defaults (mine_o3d/train/light.py), batch 4 at 256×256
    "R50-FPN v1 (FPN 256, box head 1024, mask head 4 × 256)": None,
    "ResNet-18, FPN 128, mask head 2 × 128": {"fpn": 128, "mask": (128, 128)},
    "ResNet-18, FPN 64, mask head 2 × 64 (r18)": {},
    "ResNet-10 (1 block a stage), FPN 64, mask head 2 × 64": {"blocks": (1, 1, 1, 1)},
}


def flops(arch: str, h: int, w: int, variant: dict | None = None, n: int | None = None) -> dict[str, float]:
    """Forward GFLOP of one training iteration per part (FlopCounterMode; torchvision's RoIAlign and NMS
    are not counted); ``variant``: keyword arguments of light.build_r18 instead of ``arch``."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from mine_o3d.train.light import build_r18

    torch.manual_seed(0)
    model = build_r18(7, (h, w), **variant) if variant is not None else trainer(arch, False, h, w)[0]
    model.train()
    images, targets = batch(h, w, 0, n or BATCH[arch])
    counter = FlopCounterMode(display=False, depth=4)
    with counter, torch.no_grad():
        model(images, targets)
    counts = {k: sum(v.values()) / 1e9 for k, v in counter.get_flop_counts().items()}
    parts = {"body": ("backbone.body",), "FPN": ("backbone.fpn",), "RPN": ("rpn",),
             "box head": ("roi_heads.box_head", "roi_heads.box_predictor"),
             "mask head": ("roi_heads.mask_head", "roi_heads.mask_predictor")}
    return {name: sum(counts.get(f"MaskRCNN.{m}", 0.0) for m in mods) for name, mods in parts.items()}


def profile(iters: int) -> str:
    """The r18 iteration at 256×256 split into its parts: GFLOP, and the fastest seconds of the iteration cut
    after each part, the cuts timed in turn, iteration by iteration, so that a change of load hits all alike."""
    g = flops("r18", 256, 256)
    cuts = ("body", "rpn", "box", "all")
    steps = {part: trainer("r18", False, 256, 256, part)[1] for part in cuts}
    spent = {part: [] for part in cuts}
    for k in range(iters + 1):
        for part in cuts:
            t0 = time.perf_counter()
            steps[part]()
            if k:  # the first round warms up
                spent[part].append(time.perf_counter() - t0)
    fastest = {part: min(v) for part, v in spent.items()}
    total_g = sum(g.values())
    rows = [[name, f"{gf:.1f}", f"{100 * gf / total_g:.0f}", f"{fastest[cut]:.2f}"] for name, gf, cut in (
        ("body + FPN", g["body"] + g["FPN"], "body"), ("+ RPN", g["RPN"], "rpn"), ("+ box head", g["box head"], "box"),
        ("+ mask head (the whole iteration)", g["mask head"], "all"))]
    tried = []
    for name, kw in VARIANTS.items():
        v = flops("v1", 256, 256, n=4) if kw is None else flops("r18", 256, 256, kw)
        tried.append([name, *(f"{v[k]:.1f}" for k in ("body", "FPN", "RPN", "box head", "mask head")),
                      f"{sum(v.values()):.1f}"])
    return (table(["r18 up to (batch 4, 256×256)", "forward GFLOP of the part", "% of GFLOP",
                   "fastest s of the iteration cut there"], rows)
            + "\n\nForward GFLOP of one training iteration (batch 4, 256×256) of the models tried:\n\n"
            + table(["model", "body", "FPN", "RPN", "box head", "mask head", "all"], tried))


def main(argv: list[str] | None = None) -> int:
    import torch

    torch.set_num_threads(2)
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--iters", type=int, default=3)
    p.add_argument("--models", default="v1,v2,r18")
    p.add_argument("--sizes", default="256x256,640x480")
    p.add_argument("--profile", action="store_true")
    p.add_argument("--quick", action="store_true")
    args = p.parse_args(argv)
    sizes = [tuple(int(v) for v in s.split("x"))[::-1] for s in args.sizes.split(",")]
    runs = [(a, f, hw) for a in args.models.split(",") for f in ((False,) if a == "r18" else (True, False))
            for hw in sizes]
    if args.quick:
        runs, args.iters = [("v1", True, (256, 256)), ("r18", False, (256, 256))], 2
    rows, load = [], [os.getloadavg()[0]]
    for arch, frozen, (h, w) in runs:
        spent = timed(trainer(arch, frozen, h, w)[1], args.iters)
        t = sorted(spent)[len(spent) // 2]
        rows.append([arch, BATCH[arch], "frozen" if frozen else "trainable", f"{w}×{h}", f"{t:.2f}",
                     f"{min(spent):.2f}", f"{t / BATCH[arch]:.2f}",
                     f"{t * PAPER_ITERATIONS * 2 / BATCH[arch] / 60:.0f}"])
        print(rows[-1], flush=True)
        load.append(os.getloadavg()[0])
    parts = profile(args.iters) if args.profile else ""
    load.append(os.getloadavg()[0])
    body = (f"Random initialisation, median and fastest of {args.iters} iterations after a warm-up, "
            f"{torch.get_num_threads()} torch threads on the CPU (torch {torch.__version__}). Kilian et al.'s full "
            f"run is {PAPER_ITERATIONS} iterations (300 images, 5 epochs, batch 2; the r18 column counts the same "
            f"600 images' passes at batch 4); evaluation is not included. The machine was shared: its 1-minute load "
            f"average ranged from {min(load):.1f} to {max(load):.1f} during the run (on "
            f"{os.cpu_count()} cores), so idle figures are lower.\n\n"
            + table(["model", "batch", "backbone", "image", "s / iteration", "fastest s", "s / image",
                     "Kilian et al.'s run, min"], rows) + (f"\n\n{parts}" if parts else ""))
    publish("train", "## Training speed (`bench/train.py`)", body)
    if not args.quick and args.models == "v1,v2,r18":
        short = "; ".join(f"{r[0]} {r[2]} {r[3]}: {r[4]} s" for r in rows if r[2] == "frozen" or r[0] == "r18")
        update_section("train-readme", f"{short} on {torch.get_num_threads()} CPU threads, load average up to "
                       f"{max(load):.1f} (the full table: docs/performance.md).", README)
    return 0


if __name__ == "__main__":
    sys.exit(main())

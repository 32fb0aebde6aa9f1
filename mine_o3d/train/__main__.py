"""CLI: ``python -m mine_o3d.train --dataset OUT --out DIR [--weights PATH] ...`` trains
torchvision's Mask R-CNN R50-FPN on a mine_o3d dataset (by default Kilian et al.'s
recipe: COCO weights from --weights, backbone frozen, SGD lr 0.004 lowered each
epoch, weight decay 0.0002, 5 epochs, about 300/29 images held out by scene),
scoring the held-out images after every epoch into DIR/epochs.md and
DIR/epochs.csv; ``--arch r18 --schedule scratch --time-budget MIN`` trains the
light model from scratch by iterations (warm-up, cosine decay, augmentation),
scored ``--evaluations`` times; ``--predict IMAGES --weights CKPT --out DIR2`` runs a trained
model on any folder of images. Bad input: one line, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from ..cli.common import OneLineParser, fraction, one_line_errors, positive_float, positive_int, seed_int
from ..core.errors import OutputError
from .model import ARCHS


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="python -m mine_o3d.train", description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    a = p.add_argument
    a("--dataset", help="dataset written by mine_o3d.walk with outputs.rgb: true (required unless --predict)")
    a("--out", required=True, help="output directory: checkpoints/, epoch_NNN/ (predictions and their evaluation), "
                                   "epochs.md, epochs.csv, predictions.json; with --predict, predictions and overlays")
    a("--weights", type=Path, default=None,
      help="local weights file: torchvision's maskrcnn_resnet50_fpn[_v2]_coco-*.pth (heads replaced for our classes) "
           "or a checkpoint of ours; never downloaded. Without it the model trains from scratch")
    a("--arch", choices=ARCHS, default="v1",
      help="Mask R-CNN R50-FPN v1, or v2 (torchvision's 'improved'), or r18: the light ResNet-18 one for training "
           "from scratch on a CPU (docs/training.md)")
    a("--backbone", choices=("auto", "frozen", "trainable"), default="auto",
      help="the ResNet body: frozen (no gradients, frozen BatchNorm) or trainable; auto: frozen with --weights, "
           "trainable from scratch")
    a("--schedule", choices=("paper", "scratch"), default="paper",
      help="paper: Kilian et al.'s fine-tuning schedule by epochs (--lr lowered by --lr-gamma after each); scratch: "
           "by iterations, linear warm-up then cosine decay over --iterations and/or --time-budget, augmentation")
    a("--epochs", type=positive_int, default=5, help="epochs (paper schedule)")
    a("--iterations", type=positive_int, default=None, help="scratch schedule: iterations of the run")
    a("--time-budget", type=positive_float, default=None,
      help="scratch schedule: minutes of training (evaluation not counted); with --iterations, whichever ends first")
    a("--warmup", type=positive_int, default=100, help="scratch schedule: iterations of the linear warm-up")
    a("--evaluations", type=positive_int, default=5,
      help="scratch schedule: times the held-out images are scored, at even steps of the run (the learning curve)")
    a("--no-augment", action="store_true",
      help="scratch schedule: no augmentation (default: horizontal flips and a 0.8-1.25 zoom, training images only)")
    a("--batch-size", type=positive_int, default=2, help="images per iteration")
    a("--lr", type=positive_float, default=None,
      help="SGD base learning rate (default: 0.004 for the paper schedule, 0.01 for scratch)")
    a("--lr-gamma", type=fraction, default=0.5, help="paper schedule: factor applied to the rate after every epoch")
    a("--momentum", type=float, default=0.9, help="SGD momentum")
    a("--weight-decay", type=float, default=0.0002, help="SGD weight decay")
    a("--split", choices=("auto", "scene", "frame"), default="auto",
      help="how images are held out: by scene (no scene on both sides), by frame, or auto (by scene when there "
           "are several scenes)")
    a("--val-fraction", type=fraction, default=29 / 329, help="share of the images held out (Kilian et al.: 29 of 329)")
    a("--seed", type=seed_int, default=0, help="seed of the split, the initialisation and the shuffling")
    a("--device", type=device_arg, default="auto", help="torch device: auto (CUDA when present), cpu, cuda, cuda:N")
    a("--max-iters", type=positive_int, default=None, help="stop each epoch after this many iterations (quick runs)")
    a("--light", action="store_true", help="fewer proposals (200 per image, 64 boxes sampled) for quick runs on a CPU")
    a("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    a("--no-progress", action="store_true", help="no progress bar")
    a("--predict", type=Path, default=None,
      help="run the model of --weights on every PNG/JPEG of this folder instead of training: --out gets "
           "predictions.json, images.json and overlays/")
    a("--score-thr", type=fraction, default=0.5, help="--predict: the lowest score drawn on the overlays")
    return p


def device_arg(text: str) -> str:
    """--device, checked before torch is imported: auto, cpu, mps, cuda or cuda:N (whether CUDA is there is
    asked of torch later)."""
    if re.fullmatch(r"auto|cpu|mps|cuda(:\d+)?", text) is None:
        raise argparse.ArgumentTypeError(f"expected auto, cpu or cuda[:N], got {text!r}")
    return text


def run_predict(args) -> int:
    """--predict: results, the image list and overlay PNGs for a folder of images."""
    import cv2

    from .data import read_rgb
    from .infer import image_files, overlay, predict
    from .loop import resolve_device
    from .model import FORMAT, model_from, read_state

    if read_state(args.weights).get("format") != FORMAT:
        raise not_a_checkpoint(args.weights)
    files = image_files(args.predict)
    device = resolve_device(args.device)
    first = read_rgb(files[0])
    model, _ = model_from(args.arch, args.weights, 7, tuple(first.shape[1:]), args.light, False)
    model.to(device)
    out = Path(args.out)
    (out / "overlays").mkdir(parents=True, exist_ok=True)
    results = []
    for k, f in enumerate(files, start=1):
        img = read_rgb(f)
        r = predict(model, [(k, img)], device)
        cv2.imwrite(str(out / "overlays" / f"{f.stem}.png"), overlay(img, r, args.score_thr))
        results += r
    images = [{"id": k, "file_name": str(f)} for k, f in enumerate(files, start=1)]
    (out / "images.json").write_text(json.dumps(images, indent=2) + "\n", encoding="utf-8")
    (out / "predictions.json").write_text(json.dumps(results, sort_keys=True), encoding="utf-8")
    print(f"wrote {len(results)} predictions for {len(files)} images and their overlays to {out}")
    return 0


def not_a_checkpoint(weights) -> OutputError:
    return OutputError(f"--predict needs --weights: a checkpoint written by mine_o3d.train (got {weights})")


def preflight(args) -> None:
    """What can be checked without torch, before it is imported (that takes seconds): bad flags, a missing
    dataset, weights file or run to resume are one line at once."""
    from .data import read_instances
    from .loop import check_out
    from .model import check_weights_file

    if args.predict is not None:
        if args.weights is None:
            raise not_a_checkpoint(None)
    else:
        if args.dataset is None:
            raise OutputError("--dataset is required to train (or pass --predict IMAGES)")
        check_schedule_flags(args)
        check_out(Path(args.out), args.resume)
        read_instances(Path(args.dataset))
    if args.weights is not None and (args.predict is not None or not args.resume):
        check_weights_file(args.weights)  # a resumed run starts from its checkpoint, not from --weights


def check_schedule_flags(args) -> None:
    """Flags that belong to the other schedule, or a scratch run with no end, are one line."""
    given = {f: getattr(args, f.lstrip("-").replace("-", "_")) for f in
             ("--iterations", "--time-budget", "--max-iters")}
    if args.schedule == "paper":
        for flag in ("--iterations", "--time-budget"):
            if given[flag] is not None:
                raise OutputError(f"{flag}: only with --schedule scratch (the paper schedule runs --epochs)")
        if args.no_augment:
            raise OutputError("--no-augment: only with --schedule scratch (the paper schedule has no augmentation)")
        return
    if given["--max-iters"] is not None:
        raise OutputError("--max-iters: only with --schedule paper; a scratch run ends at --iterations")
    if given["--iterations"] is None and given["--time-budget"] is None:
        raise OutputError("--schedule scratch needs --iterations N or --time-budget MINUTES (or both)")
    if args.iterations is not None and args.warmup >= args.iterations:
        raise OutputError(f"--warmup {args.warmup}: must be fewer than --iterations {args.iterations}")


def run_train(args) -> int:
    from .augment import FLIP, SCALE
    from .loop import Settings, train
    from .scratch import train_scratch

    frozen = args.backbone == "frozen" or (args.backbone == "auto" and args.weights is not None)
    scratch = args.schedule == "scratch"
    lr = args.lr if args.lr is not None else 0.01 if scratch else 0.004
    s = Settings(dataset=Path(args.dataset), out=Path(args.out), weights=args.weights, arch=args.arch, frozen=frozen,
                 schedule=args.schedule, iterations=args.iterations, time_budget=args.time_budget,
                 warmup=args.warmup, evaluations=args.evaluations,
                 augment=None if args.no_augment or not scratch else (FLIP, *SCALE),
                 epochs=args.epochs, batch_size=args.batch_size, lr=lr, lr_gamma=args.lr_gamma,
                 momentum=args.momentum, weight_decay=args.weight_decay, split=args.split,
                 val_fraction=args.val_fraction, seed=args.seed, device=args.device, max_iters=args.max_iters,
                 light=args.light, resume=args.resume, progress=not args.no_progress)
    m = train_scratch(s) if s.schedule == "scratch" else train(s)
    print(f"wrote {s.out / 'epochs.md'}; last evaluation: mask AP {m.get('segm_ap')}, PQ {m.get('pq')}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        preflight(args)
        try:
            import torch  # noqa: F401
            import torchvision  # noqa: F401
        except ImportError as err:
            raise OutputError(f"training needs torch and torchvision ({err}); pip install 'mine_o3d[train]'") from None
        return run_predict(args) if args.predict is not None else run_train(args)

    return one_line_errors(body)


if __name__ == "__main__":
    sys.exit(main())

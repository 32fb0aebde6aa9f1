"""The training run: SGD over the training frames for a number of epochs, a
checkpoint after each, then the model on the held-out frames scored by
``mine_o3d.evaluate`` and one row added to DIR/epochs.csv and DIR/epochs.md
(Kilian et al.'s Table 2: epoch, loss, AP, PQ and the IoUs). ``--schedule
scratch`` runs by iterations instead (scratch.py)."""

from __future__ import annotations

import csv
import json
import math
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from ..core.errors import OutputError
from .data import VAL_FRACTION, Frames, read_instances, read_rgb, split_images, write_ids
from .schedule import compact, describe

METRICS = ("segm_ap", "segm_ap50", "segm_ap75", "bbox_ap", "pq", "sq", "rq", "instance_iou", "dice", "semantic_miou")
COLUMNS = ("epoch", "iterations", "loss", "lr", *METRICS, "seconds", "schedule")


@dataclass(frozen=True)
class Settings:
    """A training run's choices (the CLI's flags; the defaults are Kilian et al.'s recipe)."""

    dataset: Path
    out: Path
    weights: Path | None = None
    arch: str = "v1"
    frozen: bool = True
    schedule: str = "paper"
    epochs: int = 5
    iterations: int | None = None
    time_budget: float | None = None  # minutes of training (evaluation not counted)
    warmup: int = 100
    evaluations: int = 5
    augment: tuple[float, float, float] | None = None  # (flip chance, lowest zoom, highest zoom)
    batch_size: int = 2
    lr: float = 0.004
    lr_gamma: float = 0.5
    momentum: float = 0.9
    weight_decay: float = 0.0002
    split: str = "auto"
    val_fraction: float = VAL_FRACTION
    seed: int = 0
    device: str = "auto"
    max_iters: int | None = None
    light: bool = False
    resume: bool = False
    progress: bool = True

    def key(self) -> dict:
        """What a resumed run must share with the run it continues."""
        d = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(self).items()}
        for k in ("out", "resume", "progress", "device", "epochs", "max_iters"):
            d.pop(k)
        return d


def resolve_device(name: str):
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise OutputError(f"--device {name}: not a torch device; use auto, cpu or cuda[:N]") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise OutputError(f"--device {name}: CUDA is not available here; use --device cpu")
    return dev


def last_checkpoint(out: Path) -> Path | None:
    found = sorted((out / "checkpoints").glob("epoch_*.pt")) + sorted((out / "checkpoints").glob("iter_*.pt"))
    return found[-1] if found else None


def check_out(out: Path, resume: bool) -> None:
    """A fresh run needs an empty or absent --out; --resume needs a checkpoint of the same run there."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: --out exists and is not a directory")
    if not resume and out.is_dir() and any(out.iterdir()):
        raise OutputError(f"{out}: --out is not empty; pass --resume to continue a run there, or another --out")
    if resume and last_checkpoint(out) is None:
        raise OutputError(f"{out}: --resume: no checkpoints/epoch_*.pt or iter_*.pt there; start without --resume")


def collate(batch):
    return tuple(zip(*batch))


def train_epoch(model, opt, loader, device, epoch: int, s: Settings) -> tuple[float, int]:
    """One epoch of SGD; returns (mean loss, iterations). A non-finite loss stops the run."""
    from tqdm import tqdm

    model.train()
    total, n = 0.0, 0
    bar = tqdm(loader, desc=f"epoch {epoch}", disable=not s.progress, total=min(len(loader), s.max_iters or 10**9))
    for images, targets in bar:
        images = [i.to(device) for i in images]
        targets = [{k: v.to(device) for k, v in t.items()} for t in targets]
        loss = sum(model(images, targets).values())
        value = float(loss.detach())
        if not math.isfinite(value):
            raise OutputError(f"epoch {epoch}, iteration {n + 1}: the loss is {value}; lower --lr or train from "
                              "COCO weights (--weights)")
        opt.zero_grad()
        loss.backward()
        opt.step()
        total, n = total + value, n + 1
        bar.set_postfix(loss=f"{total / n:.3f}")
        if s.max_iters is not None and n >= s.max_iters:
            break
    return (total / n if n else float("nan")), n


def evaluate_epoch(model, device, data: dict, split, name: str, s: Settings) -> dict:
    """The model on the held-out frames: DIR/NAME/predictions.json (NAME: epoch_NNN or iter_NNNNNN) and its
    evaluation there."""
    from ..evaluation.run import run
    from .infer import predict

    edir = s.out / name
    edir.mkdir(parents=True, exist_ok=True)
    images = {img["id"]: img for img in data["images"]}
    results = predict(model, ((i, read_rgb(s.dataset / images[i]["file_name"])) for i in split.val), device)
    (edir / "predictions.json").write_text(json.dumps(results, sort_keys=True), encoding="utf-8")
    ids = write_ids(s.out / "heldout.txt", split.val)
    return run(s.dataset, edir / "predictions.json", edir, images=str(ids))


def write_tables(out: Path, rows: list[dict], columns: tuple[str, ...] = COLUMNS, per: str = "epoch") -> None:
    """epochs.csv and epochs.md from all rows so far (one per epoch, or per evaluation of a scratch run);
    the schedule of the last row heads epochs.md."""
    with open(out / "epochs.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    shown = [k for k in columns if k != "schedule"]

    def cell(k, v):
        if v in (None, ""):
            return "–"
        return f"{100 * float(v):.2f}" if k in METRICS else f"{float(v):.4g}" if k in ("loss", "lr", "seconds") else v

    lines = [f"# Training: one row per {per}", "", f"Schedule: `{rows[-1]['schedule']}`." if rows else "", "",
             "Figures on the held-out images, in %: mask AP is COCO AP@[.5:.95] (Kilian et al.'s \"IoU\" column, "
             "docs/evaluation.md), instance IoU the per-instance reading.", "",
             "| " + " | ".join(shown) + " |", "|" + "---|" * len(shown)]
    lines += ["| " + " | ".join(str(cell(k, r.get(k))) for k in shown) + " |" for r in rows]
    (out / "epochs.md").write_text("\n".join(lines) + "\n", encoding="utf-8")


def read_rows(out: Path) -> list[dict]:
    if not (out / "epochs.csv").is_file():
        return []
    with open(out / "epochs.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def set_up(s: Settings):
    """(model, meta, optimizer, scheduler, first epoch) for a fresh or resumed run."""
    import torch

    from .model import model_from

    data = read_instances(s.dataset)
    size = (data["images"][0]["height"], data["images"][0]["width"])
    num_classes = max(c["id"] for c in data["categories"]) + 1
    torch.manual_seed(s.seed)
    ckpt = last_checkpoint(s.out) if s.resume else None
    model, meta = model_from(s.arch, ckpt or s.weights, num_classes, size, s.light, s.frozen)
    meta = {**meta, "schedule": describe(s)}
    opt = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=s.lr, momentum=s.momentum,
                          weight_decay=s.weight_decay)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=1, gamma=s.lr_gamma)  # lowered after every epoch
    state = {}
    if ckpt is not None:
        state = torch.load(ckpt, map_location="cpu", weights_only=True)
        if state.get("settings") != s.key():
            raise OutputError(f"{ckpt}: --resume: that run had other settings; use the same flags or another --out")
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
    return data, model, meta, opt, sched, state


def train(s: Settings) -> dict:
    """The whole run of the fine-tuning schedule, epoch by epoch; returns the last epoch's metrics (empty when no
    epoch was left to run). ``--schedule scratch`` runs by iterations instead (scratch.train_scratch)."""
    import torch
    from torch.utils.data import DataLoader

    from .model import save_checkpoint

    check_out(s.out, s.resume)
    device = resolve_device(s.device)
    data, model, meta, opt, sched, state = set_up(s)
    first = state.get("epoch", 0) + 1
    split = split_images(data["images"], s.split, s.val_fraction, s.seed)
    model.to(device)
    (s.out / "checkpoints").mkdir(parents=True, exist_ok=True)
    rows, metrics = read_rows(s.out)[: first - 1], {}
    for epoch in range(first, s.epochs + 1):
        t0 = time.perf_counter()
        torch.manual_seed(s.seed * 1000 + epoch)  # every epoch seeded alone: a resumed run draws the same
        loader = DataLoader(Frames(s.dataset, data, split.train), batch_size=s.batch_size, shuffle=True,
                            collate_fn=collate, generator=torch.Generator().manual_seed(s.seed * 1000 + epoch))
        lr = opt.param_groups[0]["lr"]
        loss, iters = train_epoch(model, opt, loader, device, epoch, s)
        sched.step()
        save_checkpoint(s.out / "checkpoints" / f"epoch_{epoch:03d}.pt", model, meta,
                        {"optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "epoch": epoch,
                         "settings": s.key()})
        metrics = evaluate_epoch(model, device, data, split, f"epoch_{epoch:03d}", s)
        rows.append({"epoch": epoch, "iterations": iters, "loss": loss, "lr": lr,
                     **{k: metrics[k] for k in METRICS}, "seconds": time.perf_counter() - t0,
                     "schedule": compact(meta["schedule"])})
        write_tables(s.out, rows)
        shutil.copyfile(s.out / f"epoch_{epoch:03d}" / "predictions.json", s.out / "predictions.json")
    return metrics

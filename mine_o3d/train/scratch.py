"""``--schedule scratch``: SGD by iterations, with a linear warm-up and a cosine
decay over ``--iterations`` and/or ``--time-budget`` minutes of training
(schedule.py), training-only augmentation (augment.py), gradients clipped, and
the held-out images scored ``--evaluations`` times at even steps of the run:
one row each in DIR/epochs.csv and DIR/epochs.md (the learning curve), a
checkpoint DIR/checkpoints/iter_NNNNNN.pt at each (the older one removed).
"""

from __future__ import annotations

import math
import shutil
import time

from ..core.errors import OutputError
from .augment import augment, rng_for
from .data import Frames, split_images
from .loop import METRICS, Settings, check_out, collate, evaluate_epoch, read_rows, resolve_device, set_up, write_tables
from .schedule import CLIP_NORM, batch_ids, compact, epoch_of, lr_factor, progress

COLUMNS = ("evaluation", "iteration", "epochs", "loss", "lr", *METRICS, "seconds", "schedule")


def load_batch(frames: Frames, ids: list[int], s: Settings, iteration: int):
    """(images, targets) of the image ids of ``iteration``, augmented when ``s.augment`` is set."""
    epoch = epoch_of(iteration, len(frames), s.batch_size)
    pos = {i: k for k, i in enumerate(frames.ids)}
    items = []
    for i in ids:
        img, target = frames[pos[i]]
        if s.augment:
            flip, lo, hi = s.augment
            img, target = augment(img, target, rng_for(s.seed, epoch, i), flip, (lo, hi))
        items.append((img, target))
    return collate(items)


def step(model, opt, images, targets, device, iteration: int) -> float:
    """One SGD step with clipped gradients; returns the loss. A non-finite loss stops the run."""
    import torch

    images = [i.to(device) for i in images]
    targets = [{k: v.to(device) for k, v in t.items()} for t in targets]
    loss = sum(model(images, targets).values())
    value = float(loss.detach())
    if not math.isfinite(value):
        raise OutputError(f"iteration {iteration + 1}: the loss is {value}; lower --lr or lengthen --warmup")
    opt.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_([p for p in model.parameters() if p.requires_grad], CLIP_NORM)
    opt.step()
    return value


def save(s: Settings, model, meta, opt, sched, state: dict) -> None:
    """checkpoints/iter_NNNNNN.pt of this evaluation; the one before it is removed (disk)."""
    from .model import save_checkpoint

    ckpts = s.out / "checkpoints"
    old = sorted(ckpts.glob("iter_*.pt"))
    save_checkpoint(ckpts / f"iter_{state['iteration']:06d}.pt", model, meta,
                    {"optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "settings": s.key(), **state})
    for f in old:
        if f.name != f"iter_{state['iteration']:06d}.pt":
            f.unlink()


def train_scratch(s: Settings) -> dict:
    """The whole iteration-based run; returns the last evaluation's metrics."""
    import torch
    from tqdm import tqdm

    check_out(s.out, s.resume)
    device = resolve_device(s.device)
    data, model, meta, opt, sched, state = set_up(s)
    split = split_images(data["images"], s.split, s.val_fraction, s.seed)
    model.to(device)
    (s.out / "checkpoints").mkdir(parents=True, exist_ok=True)
    frames = Frames(s.dataset, data, split.train)
    it, spent, done = state.get("iteration", 0), state.get("seconds", 0.0), state.get("evaluation", 0)
    rows, metrics, total, n = read_rows(s.out)[:done], {}, 0.0, 0
    budget = s.time_budget * 60 if s.time_budget else None
    bar = tqdm(total=s.iterations, initial=it, disable=not s.progress, desc="iterations")
    while progress(it, spent, s.iterations, budget) < 1:
        t0 = time.perf_counter()
        model.train()
        lr = s.lr * lr_factor(it, progress(it, spent, s.iterations, budget), s.warmup)
        for g in opt.param_groups:
            g["lr"] = lr
        torch.manual_seed(s.seed * 1_000_003 + it)  # the RoI sampling of every iteration seeded alone
        images, targets = load_batch(frames, batch_ids(split.train, s.batch_size, s.seed, it), s, it)
        total, n = total + step(model, opt, images, targets, device, it), n + 1
        it, spent = it + 1, spent + time.perf_counter() - t0
        bar.update(1)
        bar.set_postfix(loss=f"{total / n:.3f}", lr=f"{lr:.2g}")
        p = progress(it, spent, s.iterations, budget)
        if p < 1 and p < (done + 1) / s.evaluations:
            continue
        done = max(done + 1, math.floor(p * s.evaluations)) if p < 1 else s.evaluations
        state = {"iteration": it, "seconds": spent, "evaluation": done}
        save(s, model, meta, opt, sched, state)
        metrics = evaluate_epoch(model, device, data, split, f"iter_{it:06d}", s)
        rows.append({"evaluation": done, "iteration": it, "epochs": round(it * s.batch_size / len(frames), 2),
                     "loss": total / n, "lr": lr, **{k: metrics[k] for k in METRICS}, "seconds": spent,
                     "schedule": compact(meta["schedule"])})
        write_tables(s.out, rows, COLUMNS, "evaluation")
        shutil.copyfile(s.out / f"iter_{it:06d}" / "predictions.json", s.out / "predictions.json")
        print(f"iteration {it} ({spent / 60:.1f} min): loss {total / n:.3f}, mask AP {metrics['segm_ap']}, "
              f"PQ {metrics['pq']}", flush=True)
        total, n = 0.0, 0
    bar.close()
    return metrics

"""The from-scratch schedule (``--schedule scratch``): a linear warm-up, then a
cosine decay over the run, measured in iterations (``--iterations``), in
training time (``--time-budget``) or both (whichever ends first), with the
held-out images scored at even steps of that progress; and the seeded batches
of an iteration-based run, so that a resumed run draws the same ones.
"""

from __future__ import annotations

import math

from ..core.seeds import STREAM_TRAIN_BATCHES, run_rng

WARMUP_FACTOR = 0.001  # the first iteration's share of the base rate (torchvision's detection reference)
FINAL_FACTOR = 0.0  # the cosine decays to this share of the base rate
CLIP_NORM = 10.0  # gradients are clipped to this global L2 norm from scratch


def lr_factor(iteration: int, progress: float, warmup: int) -> float:
    """The share of the base learning rate at 0-based ``iteration`` when ``progress`` (0 to 1) of the run
    is done: linear from WARMUP_FACTOR to 1 over the first ``warmup`` iterations, times a cosine from 1
    down to FINAL_FACTOR over the progress.

    ``lr_factor(0, 0, 100)`` is 0.001, ``lr_factor(50, 0, 100)`` 0.5005, ``lr_factor(500, 0.5, 100)`` 0.5,
    ``lr_factor(999, 1.0, 100)`` 0.0."""
    warm = 1.0 if iteration >= warmup else WARMUP_FACTOR + (1 - WARMUP_FACTOR) * iteration / warmup
    p = min(max(progress, 0.0), 1.0)
    return warm * (FINAL_FACTOR + (1 - FINAL_FACTOR) * 0.5 * (1 + math.cos(math.pi * p)))


def progress(iteration: int, seconds: float, iterations: int | None, budget_s: float | None) -> float:
    """The share of the run done after ``iteration`` iterations and ``seconds`` of training: the larger of
    the two shares where both an iteration count and a time budget are set."""
    shares = [iteration / iterations] if iterations else []
    shares += [seconds / budget_s] if budget_s else []
    return max(shares)


def describe(s) -> dict:
    """The schedule of the Settings ``s`` and its parameters, as recorded in checkpoints and epochs.csv."""
    if s.schedule == "paper":
        return {"name": "paper", "lr": s.lr, "lr_gamma": s.lr_gamma, "epochs": s.epochs, "batch_size": s.batch_size}
    return {"name": "scratch", "lr": s.lr, "warmup": s.warmup, "warmup_factor": WARMUP_FACTOR, "decay": "cosine",
            "final_factor": FINAL_FACTOR, "iterations": s.iterations, "time_budget_min": s.time_budget,
            "evaluations": s.evaluations, "batch_size": s.batch_size, "clip_norm": CLIP_NORM,
            "augment": list(s.augment) if s.augment else None}


def compact(schedule: dict) -> str:
    """``describe``'s dict on one line: 'scratch lr=0.01 warmup=100 ...'."""
    return " ".join([schedule["name"]] + [f"{k}={v}" for k, v in schedule.items() if k != "name" and v is not None])


def batch_ids(image_ids: tuple[int, ...], batch_size: int, seed: int, iteration: int) -> list[int]:
    """The image ids of 0-based ``iteration``: epochs of seeded permutations cut into full batches (the
    last, short one dropped: BatchNorm from scratch dislikes tiny batches)."""
    per_epoch = max(1, len(image_ids) // batch_size)
    epoch, k = divmod(iteration, per_epoch)
    order = run_rng(seed, STREAM_TRAIN_BATCHES, epoch).permutation(len(image_ids))
    chosen = order[k * batch_size:(k + 1) * batch_size]
    return [image_ids[i] for i in chosen]


def epoch_of(iteration: int, n_images: int, batch_size: int) -> int:
    """The 0-based epoch of ``iteration`` (what augmentation seeds are drawn with)."""
    return iteration // max(1, n_images // batch_size)

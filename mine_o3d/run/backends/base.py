"""The interface between a run and the processes that make its frames.

A run cuts its frames into units of work ``(variation, [frames])`` and hands
them to a backend, which yields one result dict per unit as it is known:
``{"frames": n, "seconds": {stage: s}, "pid": maker}``. Every frame is
committed by its own record (mine_o3d.dataset.records) and ids are given at the merge,
so the output does not depend on the backend or on who made which frame.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from ...config import Config
from ...core.errors import OutputError

Unit = tuple[int, list[int]]  # (variation, frames)


@dataclass(frozen=True)
class Job:
    """What every process making frames of one run needs to know.

    data : the resolved config as plain data (sent to other processes, which
    validate it again); tmp : the staging directory; key : the run's config
    hash, stored in every record; lock_fd : the open descriptor that holds the
    staging directory's lock (a helper process holds it too, so no other run
    can take the directory while any of them still writes); products : the
    run's products besides the built-in ones, as ``module:qualname``
    references (mine_o3d.products.reference) every process imports."""

    cfg: Config
    data: dict
    tmp: Path
    config_path: str | None
    key: str
    lock_fd: int | None = None
    products: tuple[str, ...] = ()

    def extra(self) -> tuple:
        """The product classes ``products`` names."""
        from ...products import resolve

        return resolve(self.products)


class Backend(Protocol):
    processes: int  # processes (or tasks in flight) that make frames
    # optional, False when absent: this process makes frames too, so the run keeps the builds it staged the
    # variations with (within a memory budget) and passes them as ``built`` (else an empty dict)
    keeps_builds: bool

    def check(self, cfg: Config) -> None:
        """Fail early (before anything is written) if this backend cannot make these frames."""

    def make(self, job: Job, units: list[Unit], on_frames: Callable[[int], None], built=None) -> Iterator[dict]:
        """Make ``units``; yield each unit's result; call ``on_frames(n)`` as
        frames are committed. ``built``: {variation: SceneWork} the run has
        built already (with ``keeps_builds``), passed as the fourth argument
        and the backend's from then on: it may use them, and should let each
        go (del built[v]) once it is done with it."""


def usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


PROCESSES_PER_CORE = 4  # the bound on explicit --workers: more processes than this per core only compete
MEMORY_PER_PROCESS = 512 << 20  # bytes a process making frames needs at least (Python, Open3D, a scene)


def available_memory() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def max_processes() -> int:
    """The most processes that may make frames here: PROCESSES_PER_CORE per
    core, and MEMORY_PER_PROCESS of available memory each."""
    limit = PROCESSES_PER_CORE * usable_cores()
    mem = available_memory()
    if mem is not None:
        limit = min(limit, max(1, mem // MEMORY_PER_PROCESS))
    return max(1, limit)


def positive_workers(workers) -> int | str:
    """``workers`` checked: an int ≥ 1 or ``"auto"``."""
    if workers == "auto":
        return workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise OutputError(f"workers must be an integer ≥ 1 or 'auto', got {workers!r}")
    return workers


def split_units(todo_by_variation: list[Unit], size: int) -> list[Unit]:
    """[(variation, frames)] → units of at most ``size`` frames, in order."""
    return [(v, fs[i : i + size]) for v, fs in todo_by_variation for i in range(0, len(fs), size)]

"""Frames made on this machine: in this process, or by this process and
helper processes.

Why more than one process: Open3D's ``cast_rays`` holds the GIL for the whole
cast and uses every core it is given, while the rest of a frame (map files,
RLE, panoptic, record) is single-threaded, so one process leaves all but one
core idle between casts. ``n`` processes with ``cores // n`` raycast threads
each can keep every core busy, one writing its frame while another casts
(``python bench/labels.py`` measures whether it pays).

This process makes frames itself, so a helper that is still starting costs
only its start-up: units of a few frames are taken in order from one shared
counter by whoever is free. While no helper is ready this process casts on
every core; each ready helper takes its threads from it. Helpers die with this
process (a parent-death signal, and they stop when it is gone) and hold the
staging directory's lock while they live.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import time
from multiprocessing import reduction

from ...core.errors import OutputError, RunStopped
from ..work import WorkCache
from ._helper import claim
from ._start import helper
from .base import (
    MEMORY_PER_PROCESS,
    PROCESSES_PER_CORE,
    Job,
    Unit,
    max_processes,
    positive_workers,
    split_units,
    usable_cores,
)

UNIT_FRAMES = 4  # frames per unit: small, so that the last units finish together
POLL_S = 0.05
# "auto" starts helpers once this process alone would need more than this many
# seconds for the frames left: a helper's start-up (Python, Open3D, its scene
# and BVH) must pay for itself
HELPER_PAYOFF_S = 10.0
AUTO_MAX_PROCESSES = 8  # "auto": at most this many processes (each holds its scene and BVH)


def create(workers, *, rgb: bool, wait_for_helpers: bool = False) -> LocalBackend:
    """``workers``: processes, or ``"auto"`` = one per core (at most
    AUTO_MAX_PROCESSES) for labels, helpers started only when the frames left
    are worth their start-up; one process with RGB (``rgb``: Open3D's renderer
    and the ray-shaded engine's kernels already use every core; ``python
    bench/rgb.py walk`` measures a second process slower on two cores).
    ``wait_for_helpers``: start making frames only once every helper is ready
    (steady-state measurements; the set-up is reported as the stage
    ``team_setup``)."""
    workers = positive_workers(workers)
    if workers == "auto":
        return LocalBackend(1 if rgb else min(usable_cores(), AUTO_MAX_PROCESSES, max_processes()), adaptive=True)
    if workers > max_processes():
        raise OutputError(
            f"--workers {workers}: at most {max_processes()} processes can make frames here ({usable_cores()} cores, "
            f"{PROCESSES_PER_CORE} per core and {MEMORY_PER_PROCESS >> 20} MiB of available memory each); "
            "use --workers auto or a smaller number")
    return LocalBackend(workers, wait_for_helpers=wait_for_helpers)


def worth_helpers(frames_left: int, seconds_per_frame: float) -> bool:
    """Whether the frames left, made here alone, would take longer than HELPER_PAYOFF_S."""
    return frames_left * seconds_per_frame > HELPER_PAYOFF_S


class LocalBackend:
    keeps_builds = True  # this process makes frames: the run keeps its staging builds for them (pipeline)

    def __init__(self, processes: int, *, adaptive: bool = False, wait_for_helpers: bool = False):
        self.processes, self.adaptive, self.wait_for_helpers = processes, adaptive, wait_for_helpers

    def check(self, cfg) -> None:
        if cfg.filament:  # the renderer starts here: fails early, with the fix in the message
            from ...sensors.render import get_renderer, render_size

            get_renderer(*render_size(cfg))

    def make(self, job: Job, todo: list[Unit], on_frames, built=None):
        cache = WorkCache(job.cfg, job.config_path, extra=job.extra())
        cache.keep(built)  # this process's units take their variation's build from these where it is there
        units = split_units(todo, UNIT_FRAMES)
        if self.processes == 1:
            for v, frames in units:
                yield cache.get(v).make_frames(job.tmp, frames, job.key, on_frame=lambda: on_frames(1))
            return
        yield from Team(job, units, self.processes, cache, on_frames, self.adaptive, self.wait_for_helpers).run()


class _Inherited:
    """An open descriptor that a spawned helper keeps (multiprocessing passes it on)."""

    def __init__(self, fd: int):
        self.fd = fd

    def __reduce__(self):
        return (_detach, (reduction.DupFd(self.fd),))


def _detach(dup) -> int:
    return dup.detach()


class Team:
    """This process and ``processes - 1`` spawned helpers making ``units``.
    :meth:`run` yields each unit's result as it is known and raises the first
    error any process meets. ``adaptive``: start the helpers only after this
    process's first unit, and only if :func:`worth_helpers` says so."""

    def __init__(self, job: Job, units: list[Unit], processes: int, cache: WorkCache, on_frames, adaptive: bool,
                 wait_for_helpers: bool):
        self.job, self.units, self.processes, self.cache, self.on_frames = job, units, processes, cache, on_frames
        self.adaptive, self.wait_for_helpers = adaptive, wait_for_helpers
        self.cores = usable_cores()
        self.threads = max(1, self.cores // processes)  # raycast threads of each helper
        self.ctx = mp.get_context("spawn")  # forking while a renderer is alive hangs the child
        self.counter, self.ready, self.results = self.ctx.Value("i", 0), self.ctx.Value("i", 0), self.ctx.Queue()
        self.helpers: dict[int, mp.Process] = {}
        self.done = 0  # units finished, by anyone
        self.left = 0  # helpers that ended
        self.gone_since: dict[int, float] = {}

    def run(self):
        try:
            if not self.adaptive:
                self.spawn(self.processes - 1)
            if self.wait_for_helpers and self.units and not self.adaptive:
                yield from self._wait_for_helpers()
            yield from self._make_here()
            while self.done < len(self.units):
                res = self.drain(block=True)
                if res is not None:
                    yield res
                    continue
                self.reap()
                if not self.helpers and self.done < len(self.units):
                    raise RunStopped("helper processes ended with units of work unfinished; "
                                     "run again with --resume (or with --workers 1)")
        finally:
            self.close()

    def spawn(self, n: int) -> None:
        j = self.job
        lock = _Inherited(j.lock_fd) if j.lock_fd is not None else None
        for _ in range(n):
            p = self.ctx.Process(target=helper, daemon=True, args=(
                os.getpid(), j.data, str(j.tmp), j.config_path, j.key, j.products, self.units, self.threads,
                self.counter, self.ready, self.results, lock))
            p.start()
            self.helpers[p.pid] = p

    def drain(self, block: bool) -> dict | None:
        """The next unit result a helper sent, if any (None also for a goodbye)."""
        try:
            kind, who, payload = self.results.get(timeout=POLL_S) if block else self.results.get_nowait()
        except queue.Empty:
            return None
        if kind == "error":
            raise payload
        if kind == "exit":
            p = self.helpers.pop(who, None)  # None: reap() gave up waiting for this message
            if p is not None:
                p.join()
                self.left += 1
            if self.counter.value < len(self.units):  # retired early with work left: a fresh one takes over
                self.spawn(1)
            return None
        self.done += 1
        self.on_frames(payload["frames"])
        return payload

    def reap(self) -> None:
        """Fail fast on a helper that died; forget one that ended without
        saying so (interrupted) once its last message had time to arrive."""
        for pid, p in list(self.helpers.items()):
            if p.exitcode is None:
                continue
            if p.exitcode != 0:
                raise RunStopped(f"a helper process making frames died (exit code {p.exitcode}); "
                                 "run again with --resume (or with --workers 1)")
            if time.monotonic() - self.gone_since.setdefault(pid, time.monotonic()) > 2.0:
                self.helpers.pop(pid)
                self.left += 1

    def _wait_for_helpers(self):
        """Set up this process's first scene, then wait until every helper is ready."""
        t0 = time.perf_counter()
        v, frames = self.units[0]
        self.cache.get(v).prepare(frames[0])
        while self.ready.value < self.processes - 1 and self.counter.value < len(self.units):
            if (res := self.drain(block=True)) is not None:
                yield res
            self.reap()
            if not self.helpers and self.ready.value < self.processes - 1:
                raise RunStopped("a helper process ended before it was ready; run again, or with --workers 1")
        yield {"frames": 0, "seconds": {"team_setup": time.perf_counter() - t0}, "pid": os.getpid()}

    def _make_here(self):
        """Take units in this process until none are left, yielding helpers' results meanwhile."""
        while True:
            active = self.ready.value - self.left  # helpers ready and not yet ended
            self.cache.set_threads(0 if active <= 0 else max(1, self.cores - active * self.threads))
            while (res := self.drain(block=False)) is not None:
                yield res
            self.reap()
            i = claim(self.counter)
            if i >= len(self.units):
                return
            v, frames = self.units[i]
            work = self.cache.get(v)
            res = work.make_frames(self.job.tmp, frames, self.job.key, on_frame=lambda: self.on_frames(1))
            self.done += 1
            yield res
            if self.adaptive:  # once: from the per-frame time of this first unit, set-up left out
                self.adaptive = False
                work_s = sum(sec for stage, sec in res["seconds"].items() if not stage.endswith("_setup"))
                left = sum(len(fs) for _, fs in self.units[self.counter.value :])
                if worth_helpers(left, work_s / max(res["frames"], 1)):
                    self.spawn(self.processes - 1)

    def close(self) -> None:
        self.cache.set_threads(0)
        for p in self.helpers.values():
            if p.is_alive():
                p.terminate()
            p.join(timeout=5)
        self.results.close()
        self.results.join_thread()

"""Frames made by this process and helper processes on one machine.

Why more than one process: Open3D's ``cast_rays`` holds the GIL for the whole
cast and uses every core it is given, while the rest of a frame (map files,
RLE, panoptic, record) is single-threaded. One process therefore leaves all but
one core idle between casts. ``n`` processes with ``cores // n`` raycast
threads each keep every core busy: one writes its frame while another casts.

This process makes frames itself, so a helper that is still starting (Python,
Open3D, the scene and its BVH: ~3 s here) costs nothing but its start-up:
the units of work (a few frames of one variation) are taken in order from one
shared counter by whoever is free. While no helper is ready this process casts
on every core; each ready helper takes its threads from it.

Output does not depend on who made which frame: every frame is committed by its
own record and ids are given in frame order at the merge.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import queue
import time
import traceback
from pathlib import Path

from .errors import OutputError

UNIT_FRAMES = 4  # frames per unit: small, so that the last units finish together
HELPER_FRAMES = 5000  # a helper retires after this many frames and a fresh one takes over (renderer long-run limits)
POLL_S = 0.05
# "auto": helpers are started once this process, alone, would need more than this
# many seconds for the frames left (a helper takes ~3 s to start, on a core this
# process was using, and then adds 10-30 % to the labels-only rate on 2 cores:
# bench/labels.py)
HELPER_PAYOFF_S = 10.0
# Start making frames only once every helper is ready (tests, and bench/labels.py's
# steady-state figures); the set-up time is reported as the stage "team_setup".
WAIT_FOR_HELPERS = False


def usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def split_units(todo_by_variation: list[tuple[int, list[int]]], size: int = UNIT_FRAMES) -> list[tuple[int, list[int]]]:
    """[(variation, frames)] → units of at most ``size`` frames, in order."""
    return [(v, fs[i : i + size]) for v, fs in todo_by_variation for i in range(0, len(fs), size)]


def _claim(counter) -> int:
    with counter.get_lock():
        i = counter.value
        counter.value = i + 1
    return i


def _portable(err: BaseException) -> BaseException:
    """The error itself if it survives pickling (ours do), else an OutputError
    carrying its text and the helper's traceback."""
    try:
        pickle.loads(pickle.dumps(err))
        return err
    except Exception:
        return OutputError(f"a helper process failed: {err!r}\n{traceback.format_exc()}")


def _helper(data: dict, tmp: str, config_path, key: str, units, threads: int, counter, ready, results) -> None:
    """A helper process: set up the scene of the next unit, say so, then take
    units until none are left (or it has made HELPER_FRAMES frames)."""
    try:
        from . import label
        from .config import parse_config
        from .pipeline import cached_work, process_frames

        label.CAST_THREADS = threads
        cfg = parse_config(data, config_path or "<config>")
        nxt = counter.value
        if nxt < len(units):  # set up the scene the next unit needs before taking any
            v, frames = units[nxt]
            cached_work(cfg, v, config_path, key).prepare(frames[0])
        with ready.get_lock():  # helpers that ever got ready (the parent counts those that left)
            ready.value += 1
        made = 0
        while made < HELPER_FRAMES:
            i = _claim(counter)
            if i >= len(units):
                break
            v, frames = units[i]
            res = process_frames(cfg, Path(tmp), v, frames, config_path, key)
            made += res["frames"]
            results.put(("unit", i, res))
        results.put(("exit", os.getpid(), None))
    except KeyboardInterrupt:
        pass  # the parent got it too and stops the run
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which raises it
        results.put(("error", os.getpid(), _portable(err)))


def worth_helpers(frames_left: int, seconds_per_frame: float) -> bool:
    """Whether the frames left, made here alone, would take longer than HELPER_PAYOFF_S."""
    return frames_left * seconds_per_frame > HELPER_PAYOFF_S


def run_team(units, cfg, data: dict, tmp: Path, config_path, key: str, processes: int, on_frames=None,
             adaptive: bool = False):
    """Make ``units`` [(variation, frames)] with this process and
    ``processes - 1`` spawned helpers. Yields each unit's result dict
    (``frames``, ``seconds``) as it is known; ``on_frames(n)`` is called as
    frames are committed. Raises the first error any process meets.
    ``adaptive``: start the helpers only after this process's first unit, and
    only if :func:`worth_helpers` says the frames left are worth it."""
    from . import label
    from .pipeline import cached_work, process_frames

    cores = usable_cores()
    threads = max(1, cores // processes)  # raycast threads of each helper
    ctx = mp.get_context("spawn")  # forking while a renderer is alive hangs the child
    counter, ready, results = ctx.Value("i", 0), ctx.Value("i", 0), ctx.Queue()
    helpers: dict[int, mp.Process] = {}
    done = 0  # units finished, by anyone
    left = 0  # helpers that ended

    def spawn() -> None:
        p = ctx.Process(target=_helper, args=(data, str(tmp), config_path, key, units, threads, counter, ready, results),
                        daemon=True)
        p.start()
        helpers[p.pid] = p

    def drain(block: bool):
        nonlocal done, left
        try:
            kind, who, payload = results.get(timeout=POLL_S) if block else results.get_nowait()
        except queue.Empty:
            return None
        if kind == "error":
            raise payload
        if kind == "exit":
            p = helpers.pop(who, None)  # None: reap() gave up waiting for this message
            if p is not None:
                p.join()
                left += 1
            if counter.value < len(units):  # retired early with work left: a fresh one takes over
                spawn()
            return None
        done += 1
        if on_frames is not None:
            on_frames(payload["frames"])
        return payload

    gone_since: dict[int, float] = {}

    def reap() -> None:
        """Fail fast on a helper that died; forget one that ended without
        saying so (interrupted) once its last message had time to arrive."""
        nonlocal left
        for pid, p in list(helpers.items()):
            if p.exitcode is None:
                continue
            if p.exitcode != 0:
                raise OutputError(f"a helper process making frames died (exit code {p.exitcode}); "
                                  "run again, or with --workers 1")
            if time.monotonic() - gone_since.setdefault(pid, time.monotonic()) > 2.0:
                helpers.pop(pid)
                left += 1

    saved = label.CAST_THREADS
    try:
        if not adaptive:
            for _ in range(processes - 1):
                spawn()
        if WAIT_FOR_HELPERS and units and not adaptive:
            t0 = time.perf_counter()
            v, frames = units[0]
            cached_work(cfg, v, config_path, key).prepare(frames[0])  # this process's set-up, meanwhile
            while ready.value < processes - 1 and counter.value < len(units):
                if (res := drain(block=True)) is not None:
                    yield res
                reap()
                if not helpers and ready.value < processes - 1:
                    raise OutputError("a helper process ended before it was ready; run again, or with --workers 1")
            yield {"frames": 0, "seconds": {"team_setup": time.perf_counter() - t0}}
        while True:
            # every core while no helper is ready; each ready helper takes its threads
            active = ready.value - left  # helpers ready and not yet ended
            label.CAST_THREADS = 0 if active <= 0 else max(1, cores - active * threads)
            while (res := drain(block=False)) is not None:
                yield res
            reap()
            i = _claim(counter)
            if i >= len(units):
                break
            v, frames = units[i]
            res = process_frames(cfg, tmp, v, frames, config_path, key,
                                 on_frame=(lambda: on_frames(1)) if on_frames is not None else None)
            done += 1
            yield res
            if adaptive:  # once: from the per-frame time of this first unit, set-up left out
                adaptive = False
                work_s = sum(sec for stage, sec in res["seconds"].items() if not stage.endswith("_setup"))
                if worth_helpers(sum(len(fs) for _, fs in units[counter.value :]), work_s / max(res["frames"], 1)):
                    for _ in range(processes - 1):
                        spawn()
        while done < len(units):
            res = drain(block=True)
            if res is not None:
                yield res
                continue
            reap()
            if not helpers and done < len(units):
                raise OutputError("helper processes ended with units of work unfinished; run again, or with --workers 1")
    finally:
        label.CAST_THREADS = saved
        for p in helpers.values():
            if p.is_alive():
                p.terminate()
            p.join(timeout=5)
        results.close()
        results.join_thread()

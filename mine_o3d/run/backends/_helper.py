"""What a helper process does once it is tied to its parent (mine_o3d.run.backends._start):
take units of work from the shared counter and make their frames."""

from __future__ import annotations

import os
import pickle
import traceback
from pathlib import Path

from ...core.errors import RunStopped
from ..work import WorkCache

HELPER_FRAMES = 5000  # a helper retires after this many frames and a fresh one takes over (renderer long-run limits)


def _portable(err: BaseException, tmp: str) -> BaseException:
    """The error itself if it survives pickling (ours do), else a one-line
    RunStopped naming the file (in the staging directory) that holds the
    helper's traceback."""
    try:
        pickle.loads(pickle.dumps(err))
        return err
    except Exception:
        path = Path(tmp) / "errors" / f"helper-{os.getpid()}.txt"
        try:
            path.parent.mkdir(exist_ok=True)
            path.write_text(traceback.format_exc(), encoding="utf-8")
        except OSError:
            path = None
        where = f" (traceback in {path})" if path else ""
        text = " ".join(str(err).split())[:200]
        return RunStopped(f"a helper process failed: {type(err).__name__}: {text}{where}; run again with --resume")


def helper_loop(parent, data, tmp, config_path, key, products, units, threads, counter, ready, results,
                lock_fd) -> None:
    """A helper process (started by mine_o3d.run.backends._start.helper): set up
    the scene of the next unit, say so, then take units until none are left
    (or it has made HELPER_FRAMES frames, or its parent is gone).
    ``lock_fd`` (the staging directory's lock) is held until it exits."""
    try:
        from ...config import parse_config
        from ...products import resolve

        cache = WorkCache(parse_config(data, config_path or "<config>"), config_path, threads=threads,
                          extra=resolve(products))
        nxt = counter.value
        if nxt < len(units):  # set up the scene the next unit needs before taking any
            v, frames = units[nxt]
            cache.get(v).prepare(frames[0])
        with ready.get_lock():  # helpers that ever got ready (the parent counts those that left)
            ready.value += 1
        made = 0
        while made < HELPER_FRAMES and os.getppid() == parent:
            i = claim(counter)
            if i >= len(units):
                break
            v, frames = units[i]
            res = cache.get(v).make_frames(Path(tmp), frames, key)
            made += res["frames"]
            results.put(("unit", i, res))
        results.put(("exit", os.getpid(), None))
    except KeyboardInterrupt:
        pass  # the parent got it too and stops the run
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which raises it
        results.put(("error", os.getpid(), _portable(err, tmp)))


def claim(counter) -> int:
    with counter.get_lock():
        i = counter.value
        counter.value = i + 1
    return i

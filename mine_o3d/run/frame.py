"""Turning one frame's maps into its files and its record.

This runs in the thread that raycasts, between casts: Open3D's ``cast_rays``
holds the GIL for the whole cast while it uses every core, so a writer thread
cannot run beside it; what can overlap writing with casting is whole frames
made by several processes with fewer raycast threads each (mine_o3d.run.backends.local;
``python bench/labels.py`` compares one process with several). Within a
frame, its PNGs are encoded in threads of their own while the other products
write (mine_o3d/dataset/writers/png.py), and the record waits for them. It
needs no Open3D, only the maps.
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import Future, wait
from pathlib import Path

from ..dataset.records import RECORD_VERSION, record_path
from ..dataset.writers.png import write_bytes
from ..products import Frame


def wait_all(futures) -> None:
    """Wait until every one of ``futures`` is done, even through a KeyboardInterrupt (Ctrl-C) or another exception
    raised meanwhile (a signal handler's): that is raised once they are, so that no file is left half-written
    behind the interrupted run (the PNG threads would go on writing while it unwinds). A second one is raised at
    once (a write that hangs stops nobody)."""
    try:
        wait(futures)
    except BaseException:
        for f in futures:  # a wait interrupted while it took the futures' locks one by one leaves some held
            owned = getattr(f._condition, "_is_owned", None)
            while owned is not None and owned():
                f._condition.release()
        wait(futures)
        raise


def finish_frame(products, key: str, frame: Frame, timer) -> None:
    """Write ``frame``'s files, product by product (each timed in its stage through ``timer.add(stage, t0)``),
    then its record, which commits the frame: what the products put in it (COCO entries without ids, given in
    frame order at the merge) and the sha256 of every file."""
    info = frame.info
    frame.record.update({"version": RECORD_VERSION, "scene": info.scene, "variation": info.variation,
                         "frame": frame.index})
    digests: dict = {}  # file → sha256 (or the future of a PNG's), in the order written
    t0 = time.perf_counter()
    try:
        for p in products:
            digests.update(p.write(frame))
            t0 = timer.add(p.stage, t0)
    finally:  # no file of the frame is still being written once this returns or raises
        wait_all(frame.pending)
        t0 = timer.add("write_maps", t0)
    frame.record["sha256"] = {rel: d.result() if isinstance(d, Future) else d for rel, d in digests.items()}
    frame.record["config_hash"] = key
    path = record_path(Path(info.tmp), info.scene, frame.index)  # its folder is made with the scene's products
    part = path.with_suffix(".part")
    write_bytes(part, json.dumps(frame.record, allow_nan=False, separators=(",", ":")).encode())
    os.replace(part, path)  # the record last: it commits the frame
    timer.add("commit", t0)

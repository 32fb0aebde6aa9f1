"""What amodal masks, optical flow and the BOP folder add to the label time of the bundled walk.

    python bench/groundtruth.py [--trajectory trajectories/tunnel.yaml] [--frames N] [--rounds 1]

Runs the walk labels-only (``outputs.rgb`` off, as bench/labels.py runs it), then with ``outputs.amodal``
on, then with ``outputs.flow`` on, then with ``outputs.amodal`` and ``outputs.bop`` on, in one process
raycasting on every core, and prints the label time of each — the frame loop less its one-time raycasting
set-up, per frame — with the stages the products add (``amodal``: the casts against each instance alone
and the masks' RLE; ``flow``: the occlusion cast and the projection; ``bop``: its masks, depth and
entries), and those stages against the rest of the same run's frame time: a figure that a busy machine
moves less than the ratio of two runs; and, timed around its calls, flow's occlusion query. With
``--rounds`` above 1 the runs alternate and the medians are
kept. The table goes to the ``groundtruth`` block of docs/performance.md. Targets: amodal ≤ 1.3× the
label time, flow ≤ +25 %.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from report import publish, table

from mine_o3d.config import load_config
from mine_o3d.run.pipeline import run
from mine_o3d.sensors.raycast import Labeller

RUNS = (("labels only", {}), ("amodal on", {"outputs.amodal": True}), ("flow on", {"outputs.flow": True}),
        ("amodal + BOP on", {"outputs.amodal": True, "outputs.bop": True}))
STAGES = ("raycast", "amodal", "flow", "bop", "write_maps", "annotate", "panoptic")


def label_time(cfg) -> tuple[float, dict, int]:
    """(ms per frame of the frame loop less its one-time set-up, ms per frame per stage, annotations); the
    stages include ``occlusion``: the time spent in Labeller.occluded (flow's occlusion query), timed around
    each of its calls."""
    spent = [0.0]
    query = Labeller.occluded

    def timed_query(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return query(self, *args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - t0

    Labeller.occluded = timed_query
    try:
        with tempfile.TemporaryDirectory() as tmp:
            s = run(cfg, Path(tmp) / "out", workers=1)
    finally:
        Labeller.occluded = query
    sec = {**s.seconds, "occlusion": spent[0]}
    loop = sec["frame_loop"] - sec.get("raycast_setup", 0.0)
    return 1000 * loop / s.frames, {k: 1000 * sec.get(k, 0.0) / s.frames for k in (*STAGES, "occlusion")}, \
        sum(s.annotations_per_class.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    ap.add_argument("--frames", type=int, default=None, help="frames of the walk (default: the file's)")
    ap.add_argument("--rounds", type=int, default=1)
    args = ap.parse_args()
    over = {"outputs.rgb": False}
    if args.frames is not None:
        over["trajectory.frames"] = args.frames
    got = {name: [] for name, _ in RUNS}
    load = []
    for _ in range(args.rounds):
        for name, extra in RUNS:
            got[name].append(label_time(load_config(args.trajectory, {**over, **extra})))
            load.append(os.getloadavg()[0])
    base = float(np.median([g[0] for g in got["labels only"]]))
    rows = []
    for name, _ in RUNS:
        ms = float(np.median([g[0] for g in got[name]]))
        mid = got[name][int(np.argsort([g[0] for g in got[name]])[len(got[name]) // 2])]
        own = mid[1]["amodal"] + mid[1]["flow"] + mid[1]["bop"]  # the products' own stages, against the rest
        rows.append([name, f"{ms:.1f}", f"{ms / base:.2f}×", f"{100 * own / (mid[0] - own):+.0f} %",
                     " / ".join(f"{mid[1][k]:.1f}" for k in STAGES), str(mid[2])])
        print(" | ".join(rows[-1]), flush=True)
    flow = got["flow on"][int(np.argsort([g[0] for g in got["flow on"]])[len(got["flow on"]) // 2])][1]
    occlusion = (f" In the flow run the occlusion query (Labeller.occluded, Open3D's test_occlusions) took "
                 f"{flow['occlusion']:.1f} ms/frame, {100 * flow['occlusion'] / base:.0f} % of the labels-only label "
                 f"time, and the rest of the flow stage {flow['flow'] - flow['occlusion']:.1f} ms/frame.")
    cfg = load_config(args.trajectory, over)
    rounds = "one run each" if args.rounds == 1 else f"medians of {args.rounds} rounds"
    body = table(["outputs", "label time ms/frame", "against labels only", "its stage against the rest of the frame",
                  "ms/frame: " + " / ".join(STAGES), "annotations"], rows)
    body += (f"\n\n{cfg.trajectory.frames} frames at {cfg.camera.width}×{cfg.camera.height}, one process; "
             f"targets: amodal ≤ 1.30×, flow ≤ +25 %. Load average (1 min) after each run: "
             + ", ".join(f"{v:.1f}" for v in load) + "." + occlusion)
    publish("groundtruth", f"### Amodal masks, optical flow and BOP against the label time ({rounds})", body)


if __name__ == "__main__":
    main()

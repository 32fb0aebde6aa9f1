"""CLI: ``python -m mine_o3d.walk --trajectory FILE [--out DIR] [--frames N] [--seed S]``.

Parses arguments, runs the pipeline, prints a summary. Exit status: 0 on
success, 2 on bad input (config, output directory, impossible geometry) and
on a run the machine stopped (a full disk, a helper that died: the frames made
so far are kept, and the line says to run again with --resume).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..core.errors import MineO3DError
from ..run import backends
from .common import OneLineParser, one_line_errors, positive_int, seed_int, workers_arg


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="python -m mine_o3d.walk", description=__doc__.split("\n\n")[0])
    p.add_argument("--trajectory", required=True, help="scene + walk YAML (e.g. trajectories/tunnel.yaml)")
    p.add_argument("--out", default=None, help="output directory (default: out/<trajectory name>)")
    p.add_argument("--frames", type=positive_int, default=None, help="override trajectory.frames")
    p.add_argument("--seed", type=seed_int, default=None, help="override seed")
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty output directory")
    p.add_argument("--workers", type=workers_arg, default="auto",
                   help="processes making frames: N, or auto (one per core, at most 8, helpers started only when "
                        "the frames left would take this process over 10 s; with RGB: 1, its engine already uses every "
                        "core); the output is identical for any N")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run into the same --out")
    p.add_argument("--backend", choices=backends.names(), default="local",
                   help="where units of work run: local processes, or Ray tasks (pip install ray)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-stats", action="store_true", help="skip OUT/stats/ and OUT/previews/ (python -m "
                                                           "mine_o3d.stats OUT writes them later)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return one_line_errors(lambda: walk(args))


def walk(args: argparse.Namespace) -> int:
    """Load, run, write the stats, print the summary (bad input raises a MineO3DError)."""
    from ..config import load_config
    from ..run.pipeline import run

    overrides = {}
    if args.frames is not None:
        overrides["trajectory.frames"] = args.frames
    if args.seed is not None:
        overrides["seed"] = args.seed
    out = args.out if args.out is not None else Path("out") / Path(args.trajectory).stem  # "" is refused by run
    cfg = load_config(args.trajectory, overrides)  # bad input: one line, exit 2 (one_line_errors)
    try:
        summary = run(cfg, out, overwrite=args.overwrite, progress=not args.no_progress, config_path=args.trajectory,
                      workers=args.workers, resume=args.resume, backend=args.backend, stats=not args.no_stats)
    except OSError as err:  # the machine, not the input, outside the staged writes (those stop as RunStopped)
        where = f"{err.filename}: " if err.filename else ""
        print(f"error: {where}{err.strerror or err}{_kept(out)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted{_kept(out) or ': nothing was written'}", file=sys.stderr)
        return 130
    print(f"wrote {summary.frames} frames to {summary.out}")
    print("instances (scene) / annotations (frames) per class:")
    for name in sorted(set(summary.instances_per_class) | set(summary.annotations_per_class)):
        print(f"  {name:18s} {summary.instances_per_class.get(name, 0):5d} "
              f"{summary.annotations_per_class.get(name, 0):7d}")
    print("seconds per stage: " + ", ".join(f"{k} {v:.2f}" for k, v in summary.seconds.items()))
    return 0


def _kept(out) -> str:
    """The hint to resume, where an interrupted run left its staging directory."""
    from ..dataset.outdir import resolve_out, staging_path

    try:
        kept = staging_path(resolve_out(out)).is_dir()
    except (MineO3DError, OSError):
        kept = False
    return "; the frames made so far are kept: run again with --resume" if kept else ""


if __name__ == "__main__":
    sys.exit(main())

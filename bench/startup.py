"""Start-up: what a process of mine_o3d spends before its first frame, with Open3D-ML deferred and without.

    python bench/startup.py [--rounds 5] [--trajectory trajectories/tunnel.yaml]

Every walk, helper process, Ray actor and command imports Open3D, and ``import open3d`` imports its
machine-learning package (Open3D-ML, with scikit-learn, SciPy's statistics and pandas), which mine_o3d
does not use; importing mine_o3d first defers that package to its first use
(mine_o3d/core/open3d_ml.py). Each figure is a fresh interpreter's, the fastest of ``--rounds``
interleaved rounds: ``import open3d`` alone, as Open3D does it and after ``import mine_o3d``; and the whole
command ``python -m mine_o3d.walk`` for two frames of the trajectory (labels only, into a temporary
folder), as it is and with ``MINE_O3D_EAGER_OPEN3D_ML=1`` (Open3D-ML loaded by Open3D, in the walk's
process and in its asset reader process). It writes the ``startup`` block of docs/performance.md.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from report import fresh_python, publish, table

ROOT = Path(__file__).resolve().parents[1]
IMPORT = ("import sys, time\nt = time.perf_counter()\n{first}import open3d\n"
          "print(time.perf_counter() - t, 'sklearn' in sys.modules)")


def _python(code: str, *args: str, eager: bool = False) -> subprocess.CompletedProcess:
    # Open3D prints a line of its own when OPEN3D_ML_ROOT is set
    return fresh_python(code, *args, env={"MINE_O3D_EAGER_OPEN3D_ML": "1" if eager else None, "OPEN3D_ML_ROOT": None})


def import_s(first: str) -> tuple[float, bool]:
    """Seconds ``import open3d`` takes in a fresh interpreter after ``first``; whether scikit-learn came in."""
    out = _python(IMPORT.format(first=first)).stdout.split()
    return float(out[0]), out[1] == "True"


def walk_s(eager: bool, traj: str, tmp: Path) -> float:
    """Seconds the whole ``python -m mine_o3d.walk`` process takes for two frames, labels only."""
    cfg = tmp / "walk.yaml"
    if not cfg.exists():
        import yaml

        data = yaml.safe_load((ROOT / traj).read_text(encoding="utf-8"))
        data.setdefault("outputs", {})["rgb"] = False
        cfg.write_text(yaml.safe_dump(data), encoding="utf-8")
    t0 = time.perf_counter()
    _python("", "-m", "mine_o3d.walk", "--trajectory", str(cfg), "--out", str(tmp / "out"), "--frames", "2",
            "--overwrite", "--no-progress", "--no-stats", eager=eager)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--trajectory", default="trajectories/tunnel.yaml")
    args = ap.parse_args()
    cases = {"Open3D's own": "", "after import mine_o3d": "import mine_o3d\n"}
    walk_cases = {"MINE_O3D_EAGER_OPEN3D_ML=1": True, "as it is": False}
    imp, sk, walks = {k: [] for k in cases}, {}, {k: [] for k in walk_cases}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for name, first in cases.items():
                s, sk[name] = import_s(first)
                imp[name].append(s)
            for name, eager in walk_cases.items():
                walks[name].append(walk_s(eager, args.trajectory, Path(tmp)))
    rows = [[f"`import open3d`, {name}", f"{min(v):.2f}", "yes" if sk[name] else "no"] for name, v in imp.items()]
    rows += [[f"`python -m mine_o3d.walk`, 2 frames, labels only, {name}", f"{min(v):.2f}", ""]
             for name, v in walks.items()]
    for r in rows:
        print(" | ".join(r))
    note = (f"Fresh interpreters, the fastest of {args.rounds} interleaved rounds; the walk is `{args.trajectory}` "
            "with `outputs.rgb: false`, the whole process (interpreter, imports, scene, BVH, two frames, files).")
    publish("startup", "### Start-up", note + "\n\n" + table(["what", "seconds", "scikit-learn imported"], rows))


if __name__ == "__main__":
    sys.exit(main())

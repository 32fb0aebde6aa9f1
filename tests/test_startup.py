"""Open3D-ML, which mine_o3d does not use, is loaded on first use (mine_o3d/core/open3d_ml.py): a process
of mine_o3d imports Open3D without scikit-learn, and ``open3d.ml`` is still all there when asked for; a
process that imported Open3D first, or that sets MINE_O3D_EAGER_OPEN3D_ML=1, is left as it is; the asset
reader process defers it too."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, **env: str) -> list[str]:
    environ = {k: v for k, v in os.environ.items() if k not in ("MINE_O3D_EAGER_OPEN3D_ML", "OPEN3D_ML_ROOT")} | env
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=environ,
                       check=True)
    return r.stdout.split()


def test_mine_o3d_imports_open3d_without_open3d_ml_which_loads_when_first_used():
    got = _python(
        "import sys, mine_o3d.sensors.raycast, open3d\n"
        "print('sklearn' in sys.modules, type(open3d.ml).__name__)\n"
        "print(open3d.ml.datasets.SemanticKITTI.__name__, 'sklearn' in sys.modules, type(open3d.ml).__name__)\n"
        "import open3d.ml.contrib\n"
        "print(callable(open3d.ml.contrib.subsample))")
    assert got == ["False", "_Deferred", "SemanticKITTI", "True", "module", "True"], got


def test_threads_that_touch_open3d_ml_at_once_all_see_it_whole():
    """Four threads read open3d.ml at the same moment: one runs its code, the others wait for it (the standard
    library's LazyLoader shows the others a half-made module before Python 3.12.3)."""
    got = _python(
        "import sys, threading, mine_o3d, open3d\n"
        "errors, start = [], threading.Barrier(4)\n"
        "def touch():\n"
        "    start.wait()\n"
        "    try:\n"
        "        open3d.ml.datasets.SemanticKITTI\n"
        "    except BaseException as err:\n"
        "        errors.append(type(err).__name__)\n"
        "threads = [threading.Thread(target=touch) for _ in range(4)]\n"
        "[t.start() for t in threads]\n"
        "[t.join() for t in threads]\n"
        "print(len(errors), 'sklearn' in sys.modules)")
    assert got == ["0", "True"], got


@pytest.mark.parametrize("order, env", [("open3d, mine_o3d", {}),
                                        ("mine_o3d, open3d", {"MINE_O3D_EAGER_OPEN3D_ML": "1"})],
                         ids=["open3d-first", "eager"])
def test_open3d_ml_loads_with_open3d_after_open3d_or_with_the_eager_setting(order, env):
    got = _python(f"import sys, {order}\nprint('sklearn' in sys.modules, type(open3d.ml).__name__, "
                  "any(type(f).__name__ == '_LazyFinder' for f in sys.meta_path))", **env)
    assert got == ["True", "module", "False"], got


def test_the_asset_reader_process_defers_open3d_ml_too(tmp_path):
    """The reader (mine_o3d/library/_child.py) reads a mesh file with Open3D, and scikit-learn never loads."""
    import numpy as np

    ply = tmp_path / "tri.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                   "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
                   encoding="utf-8")
    request = json.dumps({"path": str(ply), "out": str(tmp_path / "m.npz")}) + "\n"
    code = ("import io, runpy, sys\n"
            "child, seen, sys.stdin = sys.argv[1], sys.argv[2], io.StringIO(sys.argv[3])\n"
            "runpy.run_path(child, run_name='__main__')\n"
            "open(seen, 'w').write(f\"{'sklearn' in sys.modules} {'open3d' in sys.modules}\")")
    r = subprocess.run([sys.executable, "-c", code, str(ROOT / "mine_o3d/library/_child.py"), str(tmp_path / "seen"),
                        request], capture_output=True, text=True, cwd=tmp_path, check=True)
    assert json.loads(r.stdout)["read"], r.stdout
    assert (tmp_path / "seen").read_text(encoding="utf-8").split() == ["False", "True"]
    with np.load(tmp_path / "m.npz") as z:
        assert z["triangles"].tolist() == [[0, 1, 2]]

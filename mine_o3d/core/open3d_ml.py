"""Open3D-ML, Open3D's machine-learning package, loaded on first use: mine_o3d does not use it, and
``import open3d`` would import it, with scikit-learn, SciPy's statistics and pandas, in every process
mine_o3d starts.

That is more than half of the time ``import open3d`` takes (``python bench/startup.py``), paid by a walk,
each helper process and Ray actor, the asset reader and each command. :func:`defer_open3d_ml`, called
when mine_o3d is imported and before Open3D is, makes ``open3d.ml`` a module that is executed when one of
its attributes is first read (the standard library's ``importlib.util.LazyLoader``): ``open3d.ml`` and
everything in it stay as Open3D makes them, only later. With the environment variable
``MINE_O3D_EAGER_OPEN3D_ML=1`` Open3D loads it itself, as without mine_o3d (the processes a run starts
inherit the setting).
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import sys

NAME = "open3d.ml"
EAGER = "MINE_O3D_EAGER_OPEN3D_ML"


class _LazyFinder(importlib.abc.MetaPathFinder):
    """Finds ``open3d.ml`` once, as the import system would, and hands it to a LazyLoader."""

    def find_spec(self, fullname, path, target=None):
        if fullname != NAME:
            return None
        sys.meta_path.remove(self)  # once: the real finders from here on (and within find_spec below)
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return None
        spec.loader = importlib.util.LazyLoader(spec.loader)
        return spec


def defer_open3d_ml() -> None:
    """Load ``open3d.ml`` on first use, unless Open3D is imported already or ``MINE_O3D_EAGER_OPEN3D_ML`` is
    1 (then nothing changes)."""
    if os.environ.get(EAGER) == "1" or "open3d" in sys.modules or NAME in sys.modules:
        return
    if any(isinstance(f, _LazyFinder) for f in sys.meta_path):
        return
    sys.meta_path.insert(0, _LazyFinder())

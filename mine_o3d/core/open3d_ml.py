"""Open3D-ML, Open3D's machine-learning package, loaded on first use: mine_o3d does not use it, and
``import open3d`` would import it, with scikit-learn, SciPy's statistics and pandas, in every process
mine_o3d starts.

That is more than half of the time ``import open3d`` takes (``python bench/startup.py``), paid by a walk,
each helper process and Ray actor, the asset reader and each command. :func:`defer_open3d_ml`, called
when mine_o3d is imported and before Open3D is, makes ``open3d.ml`` a module whose code runs when one of
its attributes is first read: once, whichever thread reads first, while the others wait for it (the
standard library's ``importlib.util.LazyLoader`` lets a second thread see the module half made before
Python 3.12.3); a failed load raises its own error again at the next read. Then ``open3d.ml`` is what
Open3D makes of it, but for one detail: ``open3d.ml.contrib`` is Open3D's compiled module itself, which
the Python package of that name only re-exports. Reading the attributes of every module (``inspect``'s
``getmodule``, as pytest's tracebacks use it) loads it too.

With the environment variable ``MINE_O3D_EAGER_OPEN3D_ML=1`` Open3D loads it itself, as without
mine_o3d (the processes a run starts inherit the setting).
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import sys
import threading
import types

NAME = "open3d.ml"
EAGER = "MINE_O3D_EAGER_OPEN3D_ML"
_PENDING = "__mine_o3d_deferred__"  # in a deferred module's namespace until its code has run


class _Deferred(types.ModuleType):
    """A module whose code runs when one of its attributes is first read (see the module docstring)."""

    def __getattribute__(self, name):
        namespace = object.__getattribute__(self, "__dict__")
        pending = namespace.get(_PENDING)
        if pending is not None:
            lock, loader, running = pending
            with lock:  # re-entrant: the thread running the module's code reads it as it is
                if _PENDING in namespace and not running:
                    running.append(True)
                    try:
                        loader.exec_module(self)
                        del namespace[_PENDING]
                        object.__setattr__(self, "__class__", types.ModuleType)
                    finally:
                        running.clear()
        return object.__getattribute__(self, name)


class _DeferredLoader(importlib.abc.Loader):
    """Makes the module as ``loader`` would and leaves its code for the first read of an attribute."""

    def __init__(self, loader):
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        module.__spec__.loader = module.__loader__ = self.loader
        module.__dict__[_PENDING] = (threading.RLock(), self.loader, [])
        module.__class__ = _Deferred


class _Finder(importlib.abc.MetaPathFinder):
    """Finds ``open3d.ml`` once, as the import system would, and hands it to a _DeferredLoader."""

    def find_spec(self, fullname, path, target=None):
        if fullname != NAME:
            return None
        sys.meta_path.remove(self)  # once: the real finders from here on (and within find_spec below)
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return None
        spec.loader = _DeferredLoader(spec.loader)
        return spec


def defer_open3d_ml() -> None:
    """Load ``open3d.ml`` on first use, unless Open3D is imported already or ``MINE_O3D_EAGER_OPEN3D_ML`` is
    1 (then nothing changes)."""
    if os.environ.get(EAGER) == "1" or "open3d" in sys.modules or NAME in sys.modules:
        return
    if any(isinstance(f, _Finder) for f in sys.meta_path):
        return
    sys.meta_path.insert(0, _Finder())

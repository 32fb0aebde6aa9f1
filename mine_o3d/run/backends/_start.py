"""The first code a helper process runs: it ties the helper's life to its
parent's before anything slow (numpy, Open3D, the scene) is imported, so a
parent killed while a helper starts leaves no orphan behind."""

from __future__ import annotations

import ctypes
import os
import signal
import sys


def die_with_parent(parent: int) -> None:
    """Ask the kernel to kill this process when its parent dies (Linux), and
    stop at once if the parent is already gone."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:
        os._exit(1)


def helper(parent: int, *args) -> None:
    """A helper process's target: watch the parent, then make frames (mine_o3d.run.backends._helper)."""
    die_with_parent(parent)
    from ._helper import helper_loop

    helper_loop(parent, *args)

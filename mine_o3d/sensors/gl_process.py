"""What the offscreen renderer needs from its process: a private runtime
directory for Mesa, and its C++ chatter kept off our stdout and stderr."""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import sys
import tempfile

from ..core.errors import MineO3DError


def ensure_runtime_dir() -> str | None:
    """Mesa complains on stderr without XDG_RUNTIME_DIR: give it a private one.
    Returns the directory made (to remove at exit), or None."""
    if os.environ.get("XDG_RUNTIME_DIR"):
        return None
    path = tempfile.mkdtemp(prefix="mine_o3d-xdg-")
    os.environ["XDG_RUNTIME_DIR"] = path
    atexit.register(shutil.rmtree, path, True)
    return path


@contextlib.contextmanager
def quiet_fds():
    """Send the process's stdout/stderr file descriptors to a temporary file
    (C++ code writes there directly); yields that file for error messages."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile(mode="w+") as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield sink
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            sink.seek(0)


class RenderUnavailable(MineO3DError):
    """Open3D's offscreen renderer could not start here."""

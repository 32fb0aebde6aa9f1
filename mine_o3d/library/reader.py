"""Asset files are read in a reader process of their own (mine_o3d/library/_child.py),
so that a malformed file cannot take the run down with it.

Open3D's C++ readers can crash on a malformed file (a PLY face naming a vertex
that does not exist is a segmentation fault, in the process that called the
reader). Here such a file is one line naming the file and the catalogue key,
and exit 2, like any other bad asset. The reader process starts on the first
asset read (Open3D's import: a second or two, once per mine_o3d process) and
reads every later file too; it is replaced after a file it could not read
cleanly, and it is stopped at exit. Nothing is executed: the reader runs a
fixed script (no shell) with the file's path as data, and its arrays come
back as a ``.npz`` read without pickle.
"""

from __future__ import annotations

import atexit
import functools
import json
import os
import select
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..core.errors import ConfigError

CHILD = Path(__file__).with_name("_child.py")
READ_TIMEOUT_S = 600.0  # one file (a 5 M-triangle mesh reads in well under a minute)


class ReaderProcess:
    """The process asset files are read in (see the module docstring)."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        atexit.register(self.close)

    def _started(self) -> subprocess.Popen:
        if self._proc is None or self._proc.poll() is not None:
            self._proc = subprocess.Popen([sys.executable, str(CHILD)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                          stderr=subprocess.DEVNULL, text=True, encoding="utf-8", close_fds=True)
            import open3d  # noqa: F401 - a run needs it here too: imported while the reader imports its own
        return self._proc

    def read(self, path: Path, where: str, textures=(), timeout_s: float = READ_TIMEOUT_S) -> tuple[dict | None, str,
                                                                                                   list[str]]:
        """(the file's arrays (see _child.py) or None when it holds no triangles Open3D can read, what Open3D
        said, the image files among ``textures`` (paths the file names) that Open3D cannot read). Raises
        ConfigError naming ``where`` when the reader crashes or hangs on the file."""
        proc = self._started()
        with tempfile.TemporaryDirectory(prefix="mine_o3d-asset-") as folder:
            out = os.path.join(folder, "mesh.npz")
            answered, line = True, ""
            try:
                proc.stdin.write(json.dumps({"path": str(path), "out": out, "textures": [str(t) for t in textures]})
                                 + "\n")
                proc.stdin.flush()
                answered = bool(select.select([proc.stdout], [], [], timeout_s)[0])
                line = proc.stdout.readline() if answered else ""
            except OSError:  # BrokenPipeError: it was gone already
                pass
            if not line:
                raise ConfigError(f"{where}: {self._failed(answered, timeout_s)}; the file is malformed or "
                                  "truncated: export it again") from None
            reply = json.loads(line)
            if not reply["healthy"]:
                self.close()
            if not reply["read"]:
                return None, reply["said"], reply["unreadable"]
            with np.load(out, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}, reply["said"], reply["unreadable"]

    def _failed(self, answered: bool, timeout_s: float) -> str:
        """What happened to a reader that gave no reply (it is gone afterwards)."""
        proc, self._proc = self._proc, None
        if not answered:
            proc.kill()
            proc.wait()
            return f"Open3D's reader took over {timeout_s:g} s on this file and was stopped"
        code = proc.wait()
        try:
            name = signal.Signals(-code).name if code < 0 else f"exit status {code}"
        except ValueError:
            name = f"signal {-code}"
        return f"Open3D's reader crashed on this file ({name})"

    def close(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.stdin.close()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@functools.lru_cache(maxsize=1)
def reader() -> ReaderProcess:
    """This process's asset reader (started on its first read)."""
    return ReaderProcess()

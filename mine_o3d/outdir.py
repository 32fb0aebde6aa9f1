"""The output directory: what may be replaced, and the staging beside it.

A run writes into ``<parent>/.<name>.partial`` and renames it to OUT at the
end, so an interrupted run leaves no half dataset under OUT. The staging
directory is locked (an OS file lock, held by every process of the run) and
marked with the run it belongs to (``run.json``), so a second run on the same
OUT refuses at once and ``--resume`` continues only the same run.

``--overwrite`` replaces only a mine_o3d dataset: a directory whose
``dataset.json`` says so and that holds nothing the dataset layout does not
name. Nothing else is ever deleted.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import re
import shutil
from pathlib import Path

from .errors import MineO3DError, OutputError, RunStopped

# Every path a dataset may hold, relative to OUT (POSIX): what a run, the
# stats and the previews write.
_NAME = r"[A-Za-z0-9_.\-]+"
LAYOUT = re.compile("|".join([
    r"dataset\.json",
    r"annotations(/(instances|panoptic)\.json)?",
    rf"panoptic(/{_NAME}_\d{{6}}\.png)?",
    rf"scenes(/{_NAME}(/(camera\.json|groundtruth\.txt|trajectory\.json|depth\.txt|rgb\.txt))?)?",
    rf"scenes/{_NAME}/(labels|classes|depth|depth_gt|rgb|coverage)(/\d{{6}}\.png)?",
    rf"scenes/{_NAME}/normals(/\d{{6}}\.npy)?",
    rf"scenes/{_NAME}/meshes(/(instances\.json|\d{{4}}_{_NAME}\.ply))?",
    rf"scenes/{_NAME}/transforms\.json",  # python -m mine_o3d.map --formats transforms
    rf"scenes/{_NAME}/colmap(/(cameras|images|points3D)\.txt)?",  # --formats colmap
    rf"stats(/{_NAME}\.(json|md|png))?",
    rf"previews(/{_NAME}\.png)?",
]))
RUN_FILE = "run.json"  # in the staging directory only: which run it belongs to


def foreign_entries(out: Path, limit: int = 3) -> list[str]:
    """Up to ``limit`` entries under ``out`` that a mine_o3d dataset does not
    hold (a link counts as foreign: the tool writes none)."""
    found: list[str] = []
    for root, dirs, files in os.walk(out, followlinks=False):
        for name in sorted(dirs) + sorted(files):
            path = Path(root, name)
            rel = path.relative_to(out).as_posix()
            if path.is_symlink() or not LAYOUT.fullmatch(rel):
                found.append(rel + ("/" if name in dirs and not path.is_symlink() else ""))
                if len(found) >= limit:
                    return found
        dirs[:] = [d for d in dirs if not Path(root, d).is_symlink()
                   and LAYOUT.fullmatch(Path(root, d).relative_to(out).as_posix())]
    return found


def is_dataset(out: Path) -> bool:
    try:
        return "mine_o3d" in json.loads((out / "dataset.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, TypeError):
        return False


def _protected(out: Path, keep: tuple[Path, ...]) -> str | None:
    """Why ``out`` must never be replaced, if it must not."""
    cwd = Path.cwd().resolve()
    if out == Path(out.anchor):
        return "is the root directory"
    if out == Path.home().resolve():
        return "is the home directory"
    if out == cwd or out in cwd.parents:
        return "is the current directory or one of its parents"
    for p in keep:
        if out in p.parents:
            return f"holds {p}"
    return None


def check_target(out: Path, overwrite: bool, keep: tuple[Path, ...] = ()) -> None:
    """Refuse what may not become (or be replaced by) a dataset: a file, a
    protected directory, a non-empty directory without ``overwrite``, and
    with it anything that is not a mine_o3d dataset."""
    why = _protected(out, keep)
    if why:
        raise OutputError(f"{out}: {why}; mine_o3d never writes over it: choose a new directory such as out/tunnel")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a directory; choose another --out")
    if not out.is_dir() or not any(out.iterdir()):
        return
    if not overwrite:
        raise OutputError(f"{out}: directory is not empty; pass --overwrite to replace it or choose another --out")
    if not is_dataset(out):
        raise OutputError(f"{out}: not replaced: it is not a mine_o3d dataset (no dataset.json written by mine_o3d); "
                          "choose another --out")
    foreign = foreign_entries(out)
    if foreign:
        raise OutputError(f"{out}: not replaced: it holds {', '.join(foreign)}, which mine_o3d did not write; "
                          "move them away or choose another --out")


def resolve_out(out: str | Path) -> Path:
    """``out`` as an absolute path with links and ``..`` resolved (a link to a
    directory stands for the directory), refusing names the system cannot hold."""
    text = os.fspath(out)
    if not text.strip():
        raise OutputError("--out is empty; pass a directory such as out/tunnel")
    try:
        path = Path(text).expanduser().resolve()
    except (OSError, RuntimeError) as err:
        raise OutputError(f"{text}: cannot be resolved ({err.strerror if isinstance(err, OSError) else err}); "
                          "choose another --out") from None
    name_max = 255
    try:
        name_max = os.pathconf(_existing_ancestor(path), "PC_NAME_MAX")
    except (OSError, ValueError):
        pass
    if path.name and len(os.fsencode(f".{path.name}.partial")) > name_max:
        raise OutputError(f"{path}: the name is too long ({len(os.fsencode(path.name))} bytes; at most "
                          f"{name_max - 9} here, for the staging directory beside it); choose a shorter --out")
    return path


def _existing_ancestor(path: Path) -> Path:
    for p in (path, *path.parents):
        if p.exists():
            return p
    return Path(path.anchor)


def os_error(path: Path, err: OSError) -> OutputError:
    """An OSError met while making ``path``, as one line with the fix."""
    fixes = {
        errno.EROFS: "the file system is read-only; choose an --out on a writable one",
        errno.EACCES: "permission denied; choose an --out you may write to",
        errno.EPERM: "permission denied; choose an --out you may write to",
        errno.ENOTDIR: "a part of the path is a file, not a directory; choose another --out",
        errno.EEXIST: "a part of the path is a file, not a directory; choose another --out",
        errno.ENAMETOOLONG: "the name is too long; choose a shorter --out",
        errno.ENOSPC: "no space left on the device; free some or choose another --out",
        errno.EDQUOT: "disk quota exceeded; free some or choose another --out",
    }
    return OutputError(f"{path}: {fixes.get(err.errno, f'cannot be written ({err.strerror})')}")


def _flat(d, prefix: str = "") -> dict:
    if not isinstance(d, dict):
        return {prefix: d}
    out = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def run_differences(old: dict, new: dict, limit: int = 4) -> str:
    """'key: old → new' for up to ``limit`` dotted keys where two run markers differ."""
    a, b = _flat(old), _flat(new)
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    shown = [f"{k}: {json.dumps(a.get(k))[:40]} → {json.dumps(b.get(k))[:40]}" for k in keys[:limit]]
    return ", ".join(shown) + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


class StagedDir:
    """Context manager: yields the locked staging directory beside ``out``
    (resolved by :func:`resolve_out`); on success it replaces ``out``. When
    the input is at fault (a MineO3DError) it is removed; when the run is
    stopped otherwise (Ctrl-C, a kill, a helper that died, a full disk) it
    stays, for ``resume``.

    run : the run's marker (version and resolved config); ``resume`` continues
    a staging directory only if its marker is the same. keep : paths whose
    directories must never be replaced (the trajectory file)."""

    def __init__(self, out: Path, overwrite: bool, *, run: dict, resume: bool = False, keep: tuple[Path, ...] = ()):
        self.out, self.overwrite, self.run, self.resume, self.keep = out, overwrite, run, resume, keep
        self.path: Path | None = None
        self.fd: int | None = None

    def __enter__(self) -> Path:
        check_target(self.out, self.overwrite, self.keep)
        self.path = self.out.with_name(f".{self.out.name}.partial")
        for d in (self.out.parent, self.path):
            try:
                d.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise os_error(d, err) from None
        if self.path.is_symlink() or not self.path.is_dir():
            raise OutputError(f"{self.path}: is not a directory mine_o3d made; move it away")
        self.fd = os.open(self.path, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            self._adopt()
        except BlockingIOError:
            self._release()
            raise OutputError(f"{self.out}: another mine_o3d run is writing it now (its staging directory "
                              f"{self.path.name} is locked); wait for it to end or choose another --out") from None
        except BaseException:
            self._release()
            raise
        return self.path

    def _adopt(self) -> None:
        """Check what the (locked) staging directory holds; clear it unless resuming; mark it as this run's."""
        marker_path = self.path / RUN_FILE
        try:
            marker = json.loads(marker_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            marker = None
        if any(self.path.iterdir()):
            if not isinstance(marker, dict):
                raise OutputError(f"{self.path}: holds files that are not a mine_o3d run in progress; "
                                  "move it away and run again")
            if self.resume and marker != self.run:
                raise OutputError(f"{self.out}: --resume: the interrupted run differs from this one "
                                  f"({run_differences(marker, self.run)}); pass the same config, seed and frames, "
                                  "or run without --resume to start again")
            if not self.resume:
                for p in self.path.iterdir():
                    shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        part = marker_path.with_suffix(".part")
        part.write_text(json.dumps(self.run, sort_keys=True) + "\n", encoding="utf-8")
        os.replace(part, marker_path)

    def keep_only(self, files: set[str]) -> None:
        """Delete every file of the staging directory that ``files`` (relative
        paths) does not name: what an earlier, interrupted attempt left."""
        for root, _, names in os.walk(self.path):
            for name in names:
                p = Path(root, name)
                if p.relative_to(self.path).as_posix() not in files and name != RUN_FILE:
                    p.unlink()

    def _release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # releases the lock (helpers holding it are gone by now)
            self.fd = None

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc_type is not None:
                if issubclass(exc_type, MineO3DError) and not issubclass(exc_type, RunStopped):
                    shutil.rmtree(self.path, ignore_errors=True)
                return False
            if self.out.exists():
                check_target(self.out, self.overwrite, self.keep)  # still only ours to replace
            (self.path / RUN_FILE).unlink()
            if self.out.exists():
                old = self.out.with_name(f".{self.out.name}.old-{os.getpid()}")
                os.rename(self.out, old)
                os.rename(self.path, self.out)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.rename(self.path, self.out)
            return False
        finally:
            self._release()

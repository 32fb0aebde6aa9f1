"""The output directory: what may be replaced, and the staging beside it.

A run writes into ``<parent>/.<name>.partial`` and renames it to OUT at the
end, so an interrupted run leaves no half dataset under OUT. The staging
directory is locked (an OS file lock, held by the run's process and its local
helpers; Ray actors, which may run elsewhere, work under the lock of the run)
and marked with the run it belongs to (``run.json``), so a second run on the
same OUT refuses at once and ``--resume`` continues only the same run.

``--overwrite`` replaces only a mine_o3d dataset: a directory whose
``dataset.json`` mine_o3d wrote and that holds nothing but the files its
``files.sha256`` lists (older datasets: the list in ``dataset.json``) and what
``mine_o3d.stats`` and ``mine_o3d.map --formats`` add. Nothing else is ever deleted.

One rule decides what happens to the staging directory when a run fails: bad
input (a MineO3DError that is not RunStopped) removes it; anything else, above
all an OSError while writing (a full disk, a quota, an I/O error), keeps it and
the run ends with one line that says how to resume.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
from pathlib import Path

from ..core.errors import MineO3DError, OutputError, RunStopped
from .records import FILE_LIST, read_file_list

RUN_FILE = "run.json"  # in the staging directory only: which run it belongs to
# what `python -m mine_o3d.stats` (and the walk, unless --no-stats) adds to a dataset
DERIVED_FILES = frozenset({"stats/stats.json", "stats/summary.md", "stats/per_class.png", "stats/distributions.png",
                           "previews/contact_sheet.png"})
# what `python -m mine_o3d.map --formats ...` adds to each scene of a dataset
DERIVED_SCENE_FILES = ("transforms.json", "colmap/cameras.txt", "colmap/images.txt", "colmap/points3D.txt")


def derived_files(files) -> set[str]:
    """What the tools that read a dataset add to it, for the dataset whose manifest lists ``files``."""
    scenes = {f.split("/")[1] for f in files if f.startswith("scenes/") and f.endswith("/camera.json")}
    return set(DERIVED_FILES) | {f"scenes/{s}/{name}" for s in scenes for name in DERIVED_SCENE_FILES}


def staging_path(out: Path) -> Path:
    """The staging directory of ``out`` (an absolute path with a name)."""
    return out.with_name(f".{out.name}.partial")


def _old_path(out: Path) -> Path:
    """Where the dataset being replaced goes for the moment of the swap (shorter than the staging name)."""
    return out.with_name(f".{out.name}.old")


def read_manifest(out: Path) -> dict | None:
    """``out/dataset.json`` if mine_o3d wrote it (a mapping with its version, config, counts and the name of
    its file list), with ``files`` every file it holds: those ``files.sha256`` lists, itself and the list
    (an older dataset's list in ``dataset.json`` as it is)."""
    try:
        m = json.loads((out / "dataset.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not (isinstance(m, dict) and isinstance(m.get("mine_o3d"), str) and isinstance(m.get("config"), dict)
            and isinstance(m.get("counts"), dict)):
        return None
    files = m.get("files")
    if files == FILE_LIST:
        listed = read_file_list(out)
        return None if listed is None else dict(m, files=sorted(listed) + ["dataset.json", FILE_LIST])
    return m if isinstance(files, list) and all(isinstance(f, str) for f in files) else None


def is_dataset(out: Path) -> bool:
    return read_manifest(out) is not None


def foreign_entries(out: Path, files, limit: int = 3) -> list[str]:
    """Up to ``limit`` entries under ``out`` that are neither in ``files``
    (relative POSIX paths) nor folders on their way; a link is always foreign."""
    allowed = set(files) | derived_files(files)
    folders = {p.as_posix() for f in allowed for p in Path(f).parents}
    found: list[str] = []
    for root, dirs, names in os.walk(out, followlinks=False):
        for name in sorted(dirs) + sorted(names):
            path = Path(root, name)
            rel = path.relative_to(out).as_posix()
            is_dir = name in dirs and not path.is_symlink()
            if path.is_symlink() or (rel not in folders if is_dir else rel not in allowed):
                found.append(rel + ("/" if is_dir else ""))
                if len(found) >= limit:
                    return found
        dirs[:] = [d for d in dirs if not Path(root, d).is_symlink() and Path(root, d).relative_to(out).as_posix()
                   in folders]
    return found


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


def replaceable(out: Path, what: str = "") -> None:
    """Refuse unless ``out`` is a mine_o3d dataset holding only its own files."""
    manifest = read_manifest(out)
    if manifest is None:
        older = ""
        try:
            m = json.loads((out / "dataset.json").read_text(encoding="utf-8"))
            if isinstance(m, dict) and isinstance(m.get("mine_o3d"), str):
                older = (f" (its {FILE_LIST} is missing or is not a sha256sum list: remove it yourself)"
                         if m.get("files") == FILE_LIST else
                         " (made by an older mine_o3d that did not list its files: remove it yourself)")
        except (OSError, ValueError, UnicodeDecodeError):
            pass
        raise OutputError(f"{out}: not replaced: {what}it is not a mine_o3d dataset (no dataset.json written by "
                          f"mine_o3d with its list of files){older}; choose another --out")
    foreign = foreign_entries(out, manifest["files"])
    if foreign:
        raise OutputError(f"{out}: not replaced: {what}it holds {', '.join(foreign)}, which mine_o3d did not write; "
                          "move them away or choose another --out")


def check_target(out: Path, overwrite: bool, keep: tuple[Path, ...] = ()) -> None:
    """Refuse what may not become (or be replaced by) a dataset: a file, a
    protected directory, a mount point, a non-empty directory without
    ``overwrite``, and with it anything that is not a mine_o3d dataset."""
    why = _protected(out, keep)
    if why:
        raise OutputError(f"{out}: {why}; mine_o3d never writes over it: choose a new directory such as out/tunnel")
    try:
        if out.exists() and not out.is_dir():
            raise OutputError(f"{out}: exists and is not a directory; choose another --out")
        if not out.is_dir() or not any(out.iterdir()):
            return
        if os.path.ismount(out):
            raise OutputError(f"{out}: is a mount point, which cannot be replaced by renaming; "
                              "choose a directory inside it")
    except OSError as err:
        raise os_error(out, err) from None
    if not overwrite:
        raise OutputError(f"{out}: directory is not empty; pass --overwrite to replace it or choose another --out")
    replaceable(out)


def resolve_out(out: str | Path) -> Path:
    """``out`` as an absolute path with links and ``..`` resolved (a link to a
    directory stands for the directory), refusing names the system cannot hold."""
    text = os.fspath(out)
    if not text.strip():
        raise OutputError("--out is empty; pass a directory such as out/tunnel")
    try:
        path = Path(text).expanduser().resolve()
        os.lstat(path)
    except FileNotFoundError:
        pass
    except (OSError, RuntimeError) as err:
        if isinstance(err, OSError) and err.errno in (errno.ENAMETOOLONG, errno.ENOTDIR, errno.EACCES, errno.ELOOP):
            raise os_error(Path(text), err) from None
        raise OutputError(f"{text}: cannot be resolved ({err.strerror if isinstance(err, OSError) else err}); "
                          "choose another --out") from None
    name_max = 255
    try:
        name_max = os.pathconf(_existing_ancestor(path), "PC_NAME_MAX")
    except (OSError, ValueError):
        pass
    if path.name and len(os.fsencode(staging_path(path).name)) > name_max:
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
        errno.EBUSY: "is busy (a mount point?); choose a directory inside it",
        errno.ELOOP: "has too many levels of symbolic links; choose another --out",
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


def stopped(err: OSError, staging: Path) -> RunStopped:
    """A write that failed in the staging directory, as one line that says how to resume."""
    where = err.filename if err.filename else staging
    why = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "disk quota exceeded",
           errno.EFBIG: "file too large for this file system or process"}.get(err.errno, err.strerror or str(err))
    free = "free some space, then " if err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG) else ""
    return RunStopped(f"{where}: {why}; the frames made so far are kept in {staging.name}: {free}"
                      "run again with --resume")


class StagedDir:
    """Context manager: yields the locked staging directory beside ``out``
    (resolved by :func:`resolve_out`); on success it replaces ``out``. When
    the input is at fault (a MineO3DError but RunStopped) it is removed; when
    the run is stopped otherwise (Ctrl-C, a kill, a helper that died, any
    OSError such as a full disk) it stays, for ``resume``, and an OSError
    becomes a RunStopped that says so.

    run : the run's marker (versions and resolved config); ``resume``
    continues a staging directory only if its marker is the same. keep :
    paths whose directories must never be replaced (the trajectory file)."""

    def __init__(self, out: Path, overwrite: bool, *, run: dict, resume: bool = False, keep: tuple[Path, ...] = ()):
        self.out, self.overwrite, self.run, self.resume, self.keep = out, overwrite, run, resume, keep
        self.path: Path | None = None
        self.fd: int | None = None

    def __enter__(self) -> Path:
        check_target(self.out, self.overwrite, self.keep)
        self.path = staging_path(self.out)
        old = _old_path(self.out)
        if old.exists() or old.is_symlink():  # left by a replacement that was cut short
            replaceable(old, "it was left by an interrupted replacement of --out, but ")
        for d in (self.out.parent, self.path):
            try:
                d.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise os_error(d, err) from None
        self._lock()
        try:
            self._adopt()
        except BaseException:
            self._release()
            raise
        return self.path

    def _lock(self) -> None:
        """Take the staging directory's lock; make sure the directory locked is the one at the path
        (another run may have renamed it into place between the open and the lock)."""
        for _ in range(5):
            if self.path.is_symlink() or not self.path.is_dir():
                raise OutputError(f"{self.path}: is not a directory mine_o3d made; move it away")
            try:
                self.fd = os.open(self.path, os.O_RDONLY | os.O_DIRECTORY)
            except OSError as err:
                raise os_error(self.path, err) from None
            try:
                fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                self._release()
                raise OutputError(f"{self.out}: another mine_o3d run is writing it now (its staging directory "
                                  f"{self.path.name} is locked); wait for it to end or choose another --out") from None
            st, now = os.fstat(self.fd), self._stat()
            if now is not None and (st.st_dev, st.st_ino) == (now.st_dev, now.st_ino):
                return
            self._release()
            self.path.mkdir(exist_ok=True)
        raise OutputError(f"{self.path}: keeps changing under this run; wait for other runs on --out to end")

    def _stat(self):
        try:
            return os.stat(self.path)
        except OSError:
            return None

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

    def _swap(self) -> None:
        """Put the staging directory in OUT's place; the dataset it replaces goes only once the new one is in."""
        if not self.out.exists():
            os.rename(self.path, self.out)
            return
        check_target(self.out, self.overwrite, self.keep)  # still only ours to replace
        old = _old_path(self.out)
        if old.exists() or old.is_symlink():
            replaceable(old, "it was left by an interrupted replacement of --out, but ")
            shutil.rmtree(old)
        os.rename(self.out, old)
        try:
            os.rename(self.path, self.out)
        except OSError:
            os.rename(old, self.out)  # put the old dataset back
            raise
        shutil.rmtree(old, ignore_errors=True)

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc_type is not None:
                if issubclass(exc_type, MineO3DError) and not issubclass(exc_type, RunStopped):
                    shutil.rmtree(self.path, ignore_errors=True)  # the input's fault: nothing to resume
                elif issubclass(exc_type, OSError):
                    raise stopped(exc, self.path) from exc
                return False
            try:
                self._swap()
            except OSError as err:
                raise os_error(self.out, err) from None
            (self.out / RUN_FILE).unlink()
            return False
        finally:
            self._release()

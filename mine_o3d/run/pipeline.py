"""run(config, out) → RunSummary: the library entry point.

Data flows one way: config → scene variations → poses → labels (+ RGB) →
annotations → files. Only the outputs the config asks for are computed and
written. The run reads top to bottom: stage the output directory, build every
variation and write its scene files, hand the frames still to make to a backend
(:mod:`mine_o3d.run.backends`), with the staging builds where this process makes
frames too (those that fit a memory budget: it builds none twice), merge the
records into the COCO files, write the manifest (and the statistics and
previews), list every file in files.sha256, rename the staging directory into
place.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..config import Config, resolved_dict
from ..dataset.manifest import merge_annotations, versions, write_manifest
from ..dataset.outdir import StagedDir, resolve_out
from ..dataset.records import FILE_LIST, file_digest, frame_done, write_file_list
from ..products import reference
from . import backends
from .work import SceneWork, Timer


@dataclass(frozen=True)
class RunSummary:
    out: Path
    frames: int
    annotations_per_class: dict
    instances_per_class: dict
    seconds: dict
    processes: int = 1  # processes that made frames (workers > 1: this one and its helpers)


def config_key(cfg: Config) -> str:
    """The run's identity: a hash of the resolved config (seed, frames and outputs included) and of the
    asset files it reads (a changed file is another run)."""
    data = resolved_dict(cfg)
    if cfg.library is not None and cfg.library.key:
        data = {"config": data, "assets": [list(k) for k in cfg.library.key]}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


KEEP_BUILDS_BYTES = 256 << 20  # scene builds kept from staging for their frames (keep_budget), besides variation 0's


@dataclass
class _Staged:
    """What the run knows once every variation's scene files are written."""

    names: list
    instances: Counter
    todo: list  # [(variation, frames still to make)]
    files: set  # files written so far, relative to the staging directory


def _stage_variation(tmp: Path, cfg: Config, config_path: str | None, key: str, resume: bool, timer: Timer, bar,
                     extra: tuple, v: int, st: _Staged) -> SceneWork:
    """Build variation ``v``, write its scene files and note in ``st`` its name, its instances and the frames
    still to make; returns its SceneWork (the raycaster not started)."""
    w = SceneWork.build(cfg, v, config_path, extra=extra)  # the raycaster starts only if frames are made
    timer.merge(w.timer.take())
    t0 = time.perf_counter()
    st.files.update(w.write_scene_files(tmp))
    timer.add("scene_files", t0)
    st.names.append(w.scene.name)
    st.instances.update(o.class_name for o in w.scene.objects if w.scene.classes.by_name[o.class_name].isthing)
    frames = [f for f in range(len(w.traj.times)) if not (resume and frame_done(tmp, w.scene.name, f, key))]
    bar.update(len(w.traj.times) - len(frames))
    st.todo.append((v, frames))
    return w


def keep_budget() -> int:
    """Bytes of scene builds (their estimated arrays, SceneWork.nbytes) a run keeps from staging for making
    their frames: KEEP_BUILDS_BYTES, at most an eighth of the memory available."""
    from .backends.base import available_memory

    mem = available_memory()
    return KEEP_BUILDS_BYTES if mem is None else min(KEEP_BUILDS_BYTES, mem // 8)


def _stage_variations(tmp: Path, cfg: Config, config_path: str | None, key: str, resume: bool, timer: Timer, bar,
                      extra: tuple, st: _Staged, budget: int | None) -> dict:
    """Stage every variation in order; returns {variation: SceneWork} of the builds kept for making frames (only
    of variations with frames still to make; none with ``budget`` None): variation 0's, and each later one that
    still fits ``budget`` with those kept before it (SceneWork.nbytes)."""
    kept, held = {}, 0
    for v in range(cfg.variations):
        w = _stage_variation(tmp, cfg, config_path, key, resume, timer, bar, extra, v, st)
        size = w.nbytes if v else 0  # variation 0's is kept whatever the budget
        if budget is not None and st.todo[-1][1] and held + size <= budget:
            kept[v] = w
            held += size
        w = None  # a build not kept goes before the next is made
    return kept


def _make_frames(maker, job: backends.Job, units: list, built: dict, timer: Timer, bar, makers: set) -> None:
    """Hand the units with frames to make to ``maker`` (none: no backend is started), with ``built``
    ({variation: SceneWork} kept from staging; the backend's from then on: it may empty it as it goes)."""
    t0 = time.perf_counter()
    todo = [u for u in units if u[1]]
    for res in maker.make(job, todo, bar.update, built) if todo else ():
        timer.merge(res["seconds"])
        makers.update([res["pid"]] if res["frames"] else [])
    timer.add("frame_loop", t0)


def _finish(tmp: Path, cfg: Config, config_path: str | None, st: _Staged, timer: Timer, stats: bool) -> tuple:
    """Merge the records into the COCO files, write dataset.json, the statistics and previews (``stats``)
    and files.sha256, all in the staging directory. Returns (annotations per class, counts, the listed files)."""
    t0 = time.perf_counter()
    ann_counts, frame_files = merge_annotations(tmp, cfg, st.names)
    timer.add("coco_files", t0)
    counts = {"scenes": cfg.variations, "frames": cfg.variations * cfg.trajectory.frames,
              "instances_per_class": dict(sorted(st.instances.items())),
              "annotations_per_class": dict(sorted(ann_counts.items()))}
    write_manifest(tmp, cfg, config_path, counts, {k: round(v, 4) for k, v in timer.seconds.items()})
    written = dict.fromkeys(st.files | {p.relative_to(tmp).as_posix() for p in (tmp / "annotations").glob("*.json")})
    if stats:  # they read the dataset's files, dataset.json's classes included
        from ..analysis.stats import write_derived

        t0 = time.perf_counter()
        written.update(dict.fromkeys(write_derived(tmp, coco=cfg.outputs.coco)))
        timer.add("stats", t0)
    digests = {**frame_files, **{rel: file_digest(tmp / rel) for rel in written}}
    write_file_list(tmp, digests)
    shutil.rmtree(tmp / "records")  # last: until here a stopped run resumes without making a frame again
    return ann_counts, counts, set(digests) | {"dataset.json", FILE_LIST}


def run(cfg: Config, out: str | Path, *, overwrite: bool = False, progress: bool = False,
        config_path: str | None = None, workers: int | str = 1, resume: bool = False,
        backend: str | backends.Backend = "local", products: tuple = (), stats: bool = False) -> RunSummary:
    """Generate the dataset described by ``cfg`` into ``out``.

    The dataset is made in ``<parent>/.<name>.partial`` (locked while the run
    lives) and renamed to ``out`` at the end. Frames are units of work
    committed one by one (a record under ``records/``), so ``resume=True``
    after a crash or a kill continues the same run where it stopped, skipping
    frames whose files verify; a partial run of another config is refused.
    ``overwrite`` replaces only a mine_o3d dataset. ``workers``: processes
    making frames (``"auto"``: see :func:`mine_o3d.run.backends.local.create`);
    ``backend``: a name from :func:`mine_o3d.run.backends.names` or a backend
    object. The output is byte-identical whatever the backend and workers.
    ``products``: product classes (mine_o3d.products.Product) to make besides
    the built-in ones; each must be importable by name in every process.
    ``stats``: also write OUT/stats/ and OUT/previews/ (mine_o3d.analysis.stats),
    before the rename, so that a dataset in place always has them.
    """
    from tqdm import tqdm

    maker = backends.create(backend, workers, rgb=cfg.outputs.rgb) if isinstance(backend, str) else backend
    out, key, timer = resolve_out(out), config_key(cfg), Timer()
    marker = {"mine_o3d": __version__, "versions": versions(), "config_key": key, "config": resolved_dict(cfg)}
    maker.check(cfg)
    keep = (Path(config_path).resolve(),) if config_path else ()  # the trajectory file's folders are never replaced
    stage = StagedDir(out, overwrite, run=marker, resume=resume, keep=keep)
    with stage as tmp:
        bar = tqdm(total=cfg.variations * cfg.trajectory.frames, unit="frame", disable=not progress, dynamic_ncols=True)
        job = backends.Job(cfg, resolved_dict(cfg), tmp, config_path, key, lock_fd=stage.fd,
                           products=tuple(map(reference, products)))
        st, makers = _Staged([], Counter(), [], set()), set()
        # every variation is built (and its scene files written) before any frame, so that one that cannot be
        # built fails the run at once; where this process makes frames too, the builds are kept for them within
        # keep_budget(), and the backend lets each go once done with it (the dict is its own from here)
        _make_frames(maker, job, st.todo, _stage_variations(
            tmp, cfg, config_path, key, resume, timer, bar, tuple(products), st,
            keep_budget() if getattr(maker, "keeps_builds", False) else None), timer, bar, makers)
        bar.close()
        ann_counts, counts, files = _finish(tmp, cfg, config_path, st, timer, stats)
        stage.keep_only(files)  # exactly the files of this run
    seconds = {k: round(v, 4) for k, v in timer.seconds.items()}
    return RunSummary(out, counts["frames"], dict(ann_counts), dict(st.instances), seconds, max(1, len(makers)))

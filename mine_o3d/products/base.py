"""The frame-product interface: everything a frame or a scene can produce.

A product is a class with

* ``name``, ``key`` (the config key that turns it on, or None when it is
  always on) and ``doc`` (its line in docs/dataset-format.md);
* ``needs``: the shared maps it reads, out of :data:`SHARED_MAPS` — the
  labels' raycast (``instance``, ``class_id``, ``depth``, ``normals``,
  ``coverage``) and the RGB camera (``rgb``, and ``render``: the light before
  the camera model). The frame loop asks every enabled product what it needs,
  casts and renders that once, and hands each product the frame;
* ``stage``: the timer stage its per-frame work is counted in;
* ``enabled(cfg)``: whether the config asks for it;
* made once per scene variation from ``(cfg, info)`` (:class:`SceneInfo`), it
  may hold what it needs for that scene (a sensor model, its own raycaster);
* ``folders()``: the folders its per-frame files go to (relative to the
  dataset root, made with the scene's files);
* ``scene_files(tmp, variation)``: files of the scene not tied to a frame
  (written once per variation, in the run's own process), returned relative
  to ``tmp``;
* ``prepare(work, f)``: set-up ahead of frame ``f`` kept out of the frame's
  time (a culled raycaster's window); ``capture(work, f)``: casts of its own
  for frame ``f`` (a LiDAR's rays), returned as maps added to the frame;
* ``write(frame)``: writes frame ``f``'s files, returning ``{path: sha256}``
  (paths relative to the dataset root); it may add entries to
  ``frame.record`` (COCO annotations, panoptic segments), which the merge at
  the end of the run reads.

Every hook but ``enabled`` and ``write`` has a default that does nothing. A
new per-frame output is one module in this package that sets ``PRODUCT`` (see
docs/architecture.md); :func:`products_for` also takes products defined
elsewhere (a plug-in, a test).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..dataset.writers.png import encoder, write_png

# the maps the frame loop makes for the products that need them
LABEL_MAPS = frozenset({"instance", "class_id", "depth", "normals", "coverage"})
RGB_MAPS = frozenset({"rgb", "render"})
SHARED_MAPS = LABEL_MAPS | RGB_MAPS


@dataclass(frozen=True)
class SceneInfo:
    """What a scene's products share: no scene geometry, no Open3D."""

    tmp: Path  # the staging directory (the dataset root while the run lives)
    scene: str  # the scene's folder name
    variation: int
    width: int  # image size, pixels
    height: int
    category_of: dict = field(default_factory=dict)  # instance id → category id
    thing_ids: tuple = ()  # annotated (thing) instance ids
    void_ids: tuple = ()  # instance ids void in panoptic (clutter)
    grid_k: tuple = ()  # the ray grid's K, row by row

    def scene_dir(self) -> str:
        return f"scenes/{self.scene}"


@dataclass
class Frame:
    """One frame on its way to disk: its index, time, the maps cast for it,
    the record it commits with, and values products share (``cached``)."""

    index: int
    timestamp: float
    maps: dict
    info: SceneInfo
    record: dict = field(default_factory=dict)
    _cache: dict = field(default_factory=dict)
    pending: list = field(default_factory=list)  # the PNGs being written (futures), in the order asked

    @property
    def stem(self) -> str:
        return f"{self.index:06d}"

    def cached(self, name: str, make):
        """``make()``, computed once per frame for every product that asks for ``name``."""
        if name not in self._cache:
            self._cache[name] = make()
        return self._cache[name]

    def png(self, rel: str, image: np.ndarray, level: int) -> dict:
        """Write ``image`` as PNG at ``rel`` (relative to the dataset root) in the encoding threads (the
        caller leaves ``image`` as it is until the frame is committed); returns ``{rel: future sha256}``,
        which the frame's commit waits for (``{rel: sha256}`` where the process encodes in one thread)."""
        pool = encoder()
        if pool is None:
            return {rel: write_png(self.info.tmp / rel, image, level)}
        job = pool.submit(write_png, self.info.tmp / rel, image, level)
        self.pending.append(job)
        return {rel: job}


class Product:
    """The base of every product: the hooks with nothing to do."""

    name: str = ""
    key: str | None = None
    doc: str = ""
    needs: frozenset = frozenset()
    stage: str = "write_maps"
    order: int = 50  # products write in this order (then by name): a later one may read an earlier one's record

    def __init__(self, cfg, info: SceneInfo):
        self.cfg, self.info = cfg, info

    @classmethod
    def enabled(cls, cfg) -> bool:
        raise NotImplementedError

    def folders(self) -> tuple[str, ...]:
        return ()

    def scene_files(self, tmp: Path, variation) -> list[str]:
        return []

    def prepare(self, work, f: int) -> None:
        return None

    def capture(self, work, f: int) -> dict:
        return {}

    def write(self, frame: Frame) -> dict[str, str]:
        return {}

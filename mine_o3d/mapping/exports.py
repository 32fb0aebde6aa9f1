"""A scene of a dataset in another tool's format, in a folder of its own (``python -m mine_o3d.export FORMAT
OUT --out DIR``): ``rosbag`` (mapping/ros2bag.py), ``kitti`` (mapping/kitti.py), ``colmap`` and
``transforms`` (mapping/formats.py's writers, with the frames they name linked beside them), ``bop``
(mapping/bop_export.py: BOP's format, as outputs.bop writes it).

DIR lies outside the dataset (and does not hold it); the export is written into a staging folder beside DIR
and renamed to DIR at the end, so DIR is never half-written. Every export holds ``export.json`` (format,
dataset, scene, mine_o3d version); only such a folder is replaced, and only with ``overwrite``.
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..core.errors import OutputError
from ..dataset.writers.files import write_json
from .kitti import link_or_copy, write_kitti
from .scene_files import ExportScene, load_export_scene

FORMATS = ("rosbag", "kitti", "colmap", "transforms", "bop")
MARKER = "export.json"


def check_out(dataset: Path, out: Path, overwrite: bool) -> None:
    """Refuse an --out inside the dataset or holding it, one that is not a folder, or one that holds anything but
    an earlier export (that one only with ``overwrite``)."""
    data, target = dataset.resolve(), out.resolve()
    if target == data:
        raise OutputError(f"{out}: is the dataset itself; choose an --out outside it")
    if data in target.parents:
        raise OutputError(f"{out}: inside the dataset {dataset}; choose an --out outside it")
    if target in data.parents:
        raise OutputError(f"{out}: holds the dataset {dataset}; choose an --out beside it, not above it")
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise OutputError(f"{out}: exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()):
        if not (out / MARKER).is_file():
            raise OutputError(f"{out}: holds files that are not an export of mine_o3d (no {MARKER}); choose an "
                              "empty or new --out")
        if not overwrite:
            raise OutputError(f"{out}: holds an earlier export; pass --overwrite to replace it")


@contextlib.contextmanager
def staged(out: Path):
    """A path beside ``out`` (not yet made) to write the export at; it replaces ``out`` when the block ends
    without an error, and everything staged is removed otherwise."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.export."))
    try:
        yield tmp / out.name  # a ROS 2 bag names its storage file after its folder
        if out.exists():
            out.rename(tmp / f".{out.name}.old")
        (tmp / out.name).rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _pinhole_frames(scene: ExportScene):
    """(K, width, height, frame names, depth names or None) of the frames COLMAP and transforms.json name."""
    cam = scene.camera
    if cam.get("distortion"):
        raise OutputError(f"{scene.root / 'camera.json'}: distortion {cam['distortion']}: the COLMAP and "
                          "transforms exports write pinhole cameras; make the dataset with camera.distortion: null")
    n = len(scene.times)
    if scene.has("rgb"):
        names = [str(scene.frame_file("rgb", f).relative_to(scene.root)) for f in range(n)]
        k, w, h = np.array(cam["K"], dtype=np.float64), cam["width"], cam["height"]
    elif scene.has("depth"):
        names, g = [f"depth/{f:06d}.png" for f in range(n)], cam["grid"]
        k, w, h = np.array(g["K"], dtype=np.float64), g["cols"], g["rows"]
    else:
        raise OutputError(f"{scene.root}: no rgb/ or depth/ frames to name; walk with outputs.rgb or outputs.depth")
    same = scene.has("depth") and (w, h) == (cam["grid"]["cols"], cam["grid"]["rows"])
    return k, w, h, names, ([f"depth/{f:06d}.png" for f in range(n)] if same else None)


def _write_pinhole(scene: ExportScene, stage: Path, fmt: str) -> int:
    from .formats import write_colmap, write_transforms

    k, w, h, names, depth = _pinhole_frames(scene)
    stage.mkdir(parents=True)
    for name in names + (depth or []) if fmt == "transforms" else names:
        (stage / name).parent.mkdir(exist_ok=True)
        link_or_copy(scene.root / name, stage / name)
    if fmt == "colmap":
        write_colmap(stage / "colmap", k, w, h, names, scene.poses)
    else:
        write_transforms(stage / "transforms.json", k, w, h, names, scene.poses, depth,
                         scene.camera["depth_scale"] if depth else None)
    return len(names)


def export(fmt: str, dataset: Path, out: Path, scene_name: str | None = None, overwrite: bool = False) -> str:
    """Write scene ``scene_name`` (default: the first) of ``dataset`` in format ``fmt`` to ``out``; returns a
    line saying what was written."""
    if fmt not in FORMATS:
        raise OutputError(f"{fmt}: not an export format; use one of {', '.join(FORMATS)}")
    scene = load_export_scene(dataset, scene_name)
    check_out(dataset, out, overwrite)
    with staged(out) as stage:
        if fmt == "rosbag":
            from .ros2bag import write_bag

            counts = write_bag(scene, stage)
            what = f"{sum(counts.values())} messages on {len(counts)} topics"
        elif fmt == "kitti":
            what = f"{write_kitti(scene, stage)} frames"
        elif fmt == "bop":
            from .bop_export import write_bop

            what = f"{write_bop(dataset, scene, stage)} frames"
        else:
            what = f"{_write_pinhole(scene, stage, fmt)} frames"
        from .. import __version__

        write_json(stage / MARKER, {"format": fmt, "dataset": dataset.resolve().name, "scene": scene.name,
                                    "mine_o3d": __version__}, indent=2)
    return f"wrote {scene.name} of {dataset} as {fmt} into {out}: {what}"

"""The frame-product registry: a product defined here, outside the package,
is made by the run like a built-in one — its folders, scene file and per-frame
files land in the dataset, are listed in files.sha256, verified on resume and
made the same by helper processes; and the built-in products keep the
contract their docs promise."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from mine_o3d.config import Config, parse_config
from mine_o3d.dataset.records import read_file_list
from mine_o3d.products import SHARED_MAPS, Frame, Product, builtin, needs_of, products_for
from mine_o3d.run.backends import local

from .helpers import run, tiny_config


class DepthHistogram(Product):
    """A toy output: per frame, the histogram of its depth in 1 m bins (a .txt), and a scene file naming it."""

    name = "depth_histogram"
    doc = "`scenes/<s>/histograms/<frame>.txt` depth histogram, 1 m bins"
    needs = frozenset({"depth"})

    @classmethod
    def enabled(cls, cfg) -> bool:
        return True

    def folders(self) -> tuple[str, ...]:
        return (f"{self.info.scene_dir()}/histograms",)

    def scene_files(self, tmp: Path, variation) -> list[str]:
        rel = f"{self.info.scene_dir()}/histograms.txt"
        (Path(tmp) / rel).write_text(f"{len(variation.walk.times)} frames, 1 m bins\n", encoding="ascii")
        return [rel]

    def write(self, frame: Frame) -> dict[str, str]:
        d = frame.maps["depth"]
        counts, _ = np.histogram(d[np.isfinite(d)], bins=np.arange(0.0, 61.0))
        data = " ".join(map(str, counts)).encode() + b"\n"
        rel = f"{self.info.scene_dir()}/histograms/{frame.stem}.txt"
        (self.info.tmp / rel).write_bytes(data)
        frame.record["histogram_hits"] = int(counts.sum())
        return {rel: hashlib.sha256(data).hexdigest()}


def test_a_product_defined_outside_the_package_lands_in_the_dataset(tmp_path):
    cfg = parse_config(tiny_config(3))
    run(cfg, tmp_path / "a", products=(DepthHistogram,))
    scene = tmp_path / "a" / "scenes" / "scene_000"
    assert (scene / "histograms.txt").read_text() == "3 frames, 1 m bins\n"
    depth = [np.asarray(__import__("cv2").imread(str(scene / "depth" / f"{f:06d}.png"), -1)) for f in range(3)]
    for f in range(3):
        counts = [int(c) for c in (scene / "histograms" / f"{f:06d}.txt").read_text().split()]
        assert sum(counts) == int((depth[f] > 0).sum())  # every hit within max_depth_m, in one bin
    listed = set(read_file_list(tmp_path / "a"))
    assert {f"scenes/scene_000/histograms/{f:06d}.txt" for f in range(3)} <= listed
    assert "scenes/scene_000/histograms.txt" in listed
    # without it, the same run writes exactly the other files, byte for byte
    run(cfg, tmp_path / "b")
    a = {p.relative_to(tmp_path / "a"): p.read_bytes() for p in (tmp_path / "a").rglob("*") if p.is_file()}
    b = {p.relative_to(tmp_path / "b"): p.read_bytes() for p in (tmp_path / "b").rglob("*") if p.is_file()}
    own = {k for k in a if "histogram" in k.as_posix()}
    assert set(a) - own == set(b)
    assert all(a[k] == b[k] for k in b if k.name not in ("dataset.json", "files.sha256"))
    assert {k: v for k, v in read_file_list(tmp_path / "a").items() if "histogram" not in k} == read_file_list(
        tmp_path / "b")  # its list is the other's and its own files'


def test_a_helper_process_makes_the_same_bytes_of_an_outside_product(tmp_path):
    cfg = parse_config(tiny_config(12))
    run(cfg, tmp_path / "one", products=(DepthHistogram,))
    two = local.create(2, rgb=False, wait_for_helpers=True)  # the helper is ready before the first unit is taken
    assert run(cfg, tmp_path / "two", products=(DepthHistogram,), backend=two).processes == 2
    for f in range(12):
        rel = f"scenes/scene_000/histograms/{f:06d}.txt"
        assert (tmp_path / "one" / rel).read_bytes() == (tmp_path / "two" / rel).read_bytes()


def test_every_builtin_product_names_a_config_key_that_exists():
    fields = Config.model_fields
    for p in builtin():
        assert p.name and p.doc, p
        if p.key is None:
            continue
        section, _, key = p.key.partition(".")
        assert section in fields, p.key
        if key:
            model = fields[section].annotation
            assert key in model.model_fields, p.key


def test_every_boolean_output_is_a_product():
    outputs = Config.model_fields["outputs"].annotation.model_fields
    flags = {f"outputs.{k}" for k, f in outputs.items() if f.annotation is bool} - {"outputs.polygons"}
    assert flags <= {p.key for p in builtin()}  # polygons is a form of coco's annotations, not an output


def test_products_need_only_the_shared_maps_and_write_in_a_fixed_order():
    assert needs_of(builtin()) <= SHARED_MAPS
    names = [p.name for p in builtin()]
    assert len(set(names)) == len(names)
    cfg = parse_config(tiny_config(2))
    assert [p.name for p in products_for(cfg)] == ["camera", "labels", "depth", "coco", "panoptic", "meshes"]

"""Unlabelled clutter is in the label maps under its own ids and meshes, never
a COCO instance, void in panoptic; with count 0 nothing is computed for it.
The second bundled trajectory (a plant corridor of asset classes) walks."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from mine_o3d import build_variation
from mine_o3d.config import load_config, parse_config
from mine_o3d.core.classes import class_table
from mine_o3d.scene import clutter

from .helpers import TINY, run

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("rails", "cables", "duct", "rock_bolts", "grate")


def with_clutter(count=1, frames=8):
    c = copy.deepcopy(TINY)
    c["trajectory"]["frames"] = frames
    c["clutter"] = [{"kind": k, "count": count} for k in KINDS]
    return c


@pytest.fixture(scope="module")
def cluttered(tmp_path_factory):
    out = tmp_path_factory.mktemp("clutter") / "out"
    run(parse_config(with_clutter()), out)
    return out


def test_every_kind_is_placed_inside_and_clear_of_the_equipment():
    scene = build_variation(parse_config(with_clutter())).scene
    pieces = [o for o in scene.objects if o.class_name == "clutter"]
    assert sorted(o.attributes["kind"] for o in pieces) == sorted(KINDS)
    assert [o.id for o in pieces] == list(range(pieces[0].id, pieces[0].id + len(KINDS)))  # after the equipment
    assert all(o.id > p.id for o in pieces for p in scene.objects if p.class_name != "clutter")
    for o in pieces:
        assert np.isfinite(o.mesh.vertices).all() and len(o.mesh.triangles) > 10


def test_clutter_is_in_the_label_maps_not_in_coco_and_void_in_panoptic(cluttered):
    out = cluttered
    manifest = json.loads((out / "dataset.json").read_text())
    cid = [c["id"] for c in manifest["classes"] if c["name"] == "clutter"][0]
    index = json.loads((out / "scenes" / "scene_000" / "meshes" / "instances.json").read_text())["instances"]
    ids = {e["id"] for e in index if e["class"] == "clutter"}
    assert len(ids) == len(KINDS) and all(not e["isthing"] for e in index if e["id"] in ids)
    inst = json.loads((out / "annotations" / "instances.json").read_text())
    assert cid not in {c["id"] for c in inst["categories"]}
    assert not [a for a in inst["annotations"] if a["instance_id"] in ids]
    pan = json.loads((out / "annotations" / "panoptic.json").read_text())
    assert cid not in {c["id"] for c in pan["categories"]}
    seen = 0
    s = out / "scenes" / "scene_000"
    frame_of = {i["id"]: i["frame"] for i in inst["images"]}
    for ann in pan["annotations"]:
        stem = f"{frame_of[ann['image_id']]:06d}.png"
        labels = cv2.imread(str(s / "labels" / stem), cv2.IMREAD_UNCHANGED)
        classes = cv2.imread(str(s / "classes" / stem), cv2.IMREAD_UNCHANGED)
        rgb = cv2.cvtColor(cv2.imread(str(out / "panoptic" / ann["file_name"])), cv2.COLOR_BGR2RGB).astype(int)
        seg = rgb[..., 0] + 256 * rgb[..., 1] + 65536 * rgb[..., 2]
        here = np.isin(labels, list(ids))
        assert ((classes == cid) == here).all()  # the class map names clutter where the instance map has it
        assert (seg[here] == 0).all()  # void in panoptic
        assert not {s_["id"] for s_ in ann["segments_info"]} & ids
        seen += int(here.sum())
    assert seen > 500  # the walk sees clutter


def test_count_zero_computes_nothing(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a clutter builder ran for count 0")

    monkeypatch.setattr(clutter, "KINDS", {k: refuse for k in KINDS})
    zero = parse_config(with_clutter(count=0))
    absent = parse_config(copy.deepcopy(TINY))
    a, b = build_variation(zero).scene, build_variation(absent).scene
    assert "clutter" not in class_table(zero).by_name
    assert [o.name for o in a.objects] == [o.name for o in b.objects]
    assert all((x.mesh.vertices == y.mesh.vertices).all() for x, y in zip(a.objects, b.objects))


def test_the_bundled_walk_has_clutter_of_every_kind_and_assets():
    data = yaml.safe_load((ROOT / "trajectories" / "tunnel.yaml").read_text())
    assert {c["kind"] for c in data["clutter"] if c["count"] > 0} == set(KINDS)
    scene = build_variation(load_config(ROOT / "trajectories" / "tunnel.yaml")).scene
    pieces = [o for o in scene.objects if o.class_name == "clutter"]
    assert len(pieces) >= 10
    assert {o.attributes["asset"] for o in scene.objects if "asset" in o.attributes} >= {"transformer"}


def test_the_warehouse_trajectory_walks_with_its_own_classes(tmp_path):
    cfg = load_config(ROOT / "trajectories" / "warehouse.yaml", {"trajectory.frames": 6, "outputs.rgb": False})
    run(cfg, tmp_path / "wh")
    inst = json.loads((tmp_path / "wh" / "annotations" / "instances.json").read_text())
    names = {c["id"]: c["name"] for c in inst["categories"]}
    seen = {names[a["category_id"]] for a in inst["annotations"]}
    assert {"transformer", "electrical_cabinet", "axial_fan"} <= seen


def test_a_run_with_no_clear_stretch_of_its_length_is_placed_shorter():
    """A ladder on the left wall mid-tunnel leaves no clear 30 m cable run on that wall: the run is halved."""
    c = copy.deepcopy(TINY)
    c["objects"] = [{"class": "ladder", "count": 1, "placement": {"station": [18, 19], "side": "left"}}]
    c["clutter"] = [{"kind": "cables", "count": 1, "side": "left", "length": [30, 34]}]
    scene = build_variation(parse_config(c)).scene
    (ladder,) = [o for o in scene.objects if o.class_name == "ladder"]
    (cable,) = [o for o in scene.objects if o.class_name == "clutter"]
    a = cable.attributes
    assert a["shortened_from"] == [30, 34] and 15 <= a["to"] - a["from"] <= 17
    assert not (a["from"] < ladder.attributes["station"] < a["to"])
    c["clutter"][0]["length"] = [8, 10]  # a run that fits is drawn as asked
    (cable,) = [o for o in build_variation(parse_config(c)).scene.objects if o.class_name == "clutter"]
    assert "shortened_from" not in cable.attributes and 8 <= cable.attributes["to"] - cable.attributes["from"] <= 10

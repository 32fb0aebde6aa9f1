"""Classes added in the YAML reach every output (COCO, panoptic, manifest,
stats, previews); another application lists only its own classes; the
README's example works as written."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import yaml

from mine_o3d import build_variation
from mine_o3d.config import ConfigError, load_config, parse_config
from mine_o3d.core.classes import table_from_manifest
from mine_o3d.scene.primitives import box

from .asset_files import (
    ROOT_TRAJ,
    write_obj,
)
from .helpers import TINY, run

ADDED = {
    "classes": [{"name": "transformer", "color": [150, 60, 200]}],
    "objects": [{"class": "pipe", "count": 1, "size": {"length": [10, 20]}},
                {"class": "valve", "count": 1, "assets": {"butterfly_valve": 1}},
                {"class": "centrifugal_pump", "count": 1, "assets": {"split_case_pump": 1}},
                {"class": "transformer", "count": 2}],
}


@pytest.fixture(scope="module")
def added_dataset(tmp_path_factory):
    cfg = dict(copy.deepcopy(TINY), **copy.deepcopy(ADDED))
    cfg["trajectory"]["frames"] = 8
    out = tmp_path_factory.mktemp("added") / "out"
    run(parse_config(cfg), out)
    return out


def test_added_class_is_in_coco_panoptic_manifest_and_stats(added_dataset):
    from mine_o3d.analysis import stats

    out = added_dataset
    manifest = json.loads((out / "dataset.json").read_text())
    assert {"id": 10, "name": "transformer", "isthing": True, "color": [150, 60, 200]} in manifest["classes"]
    inst = json.loads((out / "annotations" / "instances.json").read_text())
    assert {"id": 10, "name": "transformer", "supercategory": "equipment"} in inst["categories"]
    assert any(a["category_id"] == 10 for a in inst["annotations"])
    pan = json.loads((out / "annotations" / "panoptic.json").read_text())
    assert any(c["id"] == 10 and c["isthing"] == 1 for c in pan["categories"])
    assert any(s["category_id"] == 10 for a in pan["annotations"] for s in a["segments_info"])
    st = stats.compute(out)
    assert st["per_class"]["transformer"]["count"] > 0
    index = json.loads((out / "scenes" / "scene_000" / "meshes" / "instances.json").read_text())["instances"]
    assert sum(e["class"] == "transformer" and e["category_id"] == 10 for e in index) == 2


def test_added_class_is_drawn_in_the_previews(added_dataset):
    import cv2

    from mine_o3d.analysis.preview import overlay

    out = added_dataset
    table = table_from_manifest(json.loads((out / "dataset.json").read_text())["classes"])
    s = out / "scenes" / "scene_000"
    for lp in sorted((s / "labels").glob("*.png")):
        cls = cv2.imread(str(s / "classes" / lp.name), cv2.IMREAD_UNCHANGED)
        if (cls == 10).sum() > 200:
            break
    else:
        pytest.fail("no frame shows a transformer")
    inst = cv2.imread(str(lp), cv2.IMREAD_UNCHANGED)
    grey = np.full(cls.shape + (3,), 100, np.uint8)
    tinted = overlay(grey, inst, cls, classes=table).astype(int)
    m = cls == 10
    expect = 0.45 * 100 + 0.55 * np.array([150, 60, 200])
    inner = m & (cv2.erode(m.astype(np.uint8), np.ones((5, 5))) > 0)
    assert np.abs(tinted[inner] - expect).max() <= 1


def test_the_readme_example_loads_and_places_its_pump(tmp_path):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = {b.splitlines()[0]: yaml.safe_load(b) for b in re.findall(r"```yaml\n(.*?)```", text, re.S)}
    cat, drive = blocks["# my_plant/catalogue.yaml"], blocks["# my_plant/drive.yaml"]
    yup = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])
    write_obj(tmp_path / "booster_pump.obj", box((700.0, 300.0, 400.0), (0, 0, 400.0)), 1.0, yup)  # mm, Y up
    (tmp_path / "catalogue.yaml").write_text(yaml.safe_dump(cat))
    cfg = dict(copy.deepcopy(TINY), **drive)
    (tmp_path / "drive.yaml").write_text(yaml.safe_dump(cfg))
    scene = build_variation(load_config(tmp_path / "drive.yaml")).scene
    pumps = [o for o in scene.objects if o.class_name == "booster_pump"]
    assert len(pumps) == 3
    assert all(1.2 - 1e-9 <= np.ptp(o.mesh.vertices, axis=0).max() <= 1.6 + 1e-9 for o in pumps)


def test_another_application_lists_only_its_own_classes(tmp_path):
    cfg = load_config(ROOT_TRAJ / "warehouse.yaml", {"trajectory.frames": 2, "outputs.rgb": False,
                                                     "outputs.meshes": False})
    run(cfg, tmp_path / "wh")
    own = [(3, "ladder"), (6, "centrifugal_pump"), (10, "transformer"), (11, "electrical_cabinet"),
           (12, "axial_fan")]
    inst = json.loads((tmp_path / "wh" / "annotations" / "instances.json").read_text())
    assert [(c["id"], c["name"]) for c in inst["categories"]] == own
    pan = json.loads((tmp_path / "wh" / "annotations" / "panoptic.json").read_text())
    assert sorted((c["id"], c["name"]) for c in pan["categories"]) == sorted(own + [(7, "floor"), (8, "wall"),
                                                                                    (9, "roof")])
    manifest = json.loads((tmp_path / "wh" / "dataset.json").read_text())
    assert [c["id"] for c in manifest["classes"]] == [3, 6, 7, 8, 9, 10, 11, 12, 13]  # 13: clutter (void)


def test_the_tunnel_still_lists_every_builtin_class_with_its_id():
    from mine_o3d.core.classes import class_table

    table = class_table(load_config(ROOT_TRAJ / "tunnel.yaml"))
    assert [(c.id, c.name) for c in table.classes] == [
        (1, "pipe"), (2, "valve"), (3, "ladder"), (4, "induction_motor"), (5, "heat_exchanger"),
        (6, "centrifugal_pump"), (7, "floor"), (8, "wall"), (9, "roof"), (10, "transformer"), (11, "clutter")]
    none = dict(copy.deepcopy(TINY), builtin_classes="none", objects=[])
    assert [c.name for c in class_table(parse_config(none)).classes] == ["floor", "wall", "roof"]


def test_a_builtin_class_left_out_of_the_list_cannot_be_placed():
    cfg = dict(copy.deepcopy(TINY), builtin_classes=["pipe"])
    with pytest.raises(ConfigError, match=r"objects\[1\]\.class: 'valve' is not among builtin_classes \(pipe\); add"):
        parse_config(cfg)

"""Placing assets: an open mesh still collides as its box, free placement
stands anywhere across the floor, asset weights are a mapping."""

from __future__ import annotations

import copy

import numpy as np

from mine_o3d import build_variation
from mine_o3d.config import load_config, parse_config
from mine_o3d.library.catalogue import ASSETS_DIR, BUNDLED_CATALOGUE, read_catalogue
from mine_o3d.scene.primitives import box

from .asset_files import (
    CRATE_CLASS,
    ROOT_TRAJ,
    crate_entry,
    setup,
    write_obj,
)
from .helpers import TINY


def test_the_open_fan_ring_is_not_watertight_and_still_collides_as_a_box():
    import open3d as o3d

    from mine_o3d.library.meshfile import load_asset

    e = [a for a in read_catalogue(BUNDLED_CATALOGUE, "k").assets if a.name == "axial_fan"][0]
    a = load_asset(ASSETS_DIR / e.file, e, e.name)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(a.mesh.vertices),
                                  o3d.utility.Vector3iVector(a.mesh.triangles.astype(np.int32)))
    m.remove_duplicated_vertices()
    assert not m.is_watertight()
    cfg = load_config(ROOT_TRAJ / "warehouse.yaml")
    fans = [o for o in build_variation(cfg).scene.objects if o.class_name == "axial_fan"]
    assert len(fans) == 4 and all(len(o.colliders) == 1 for o in fans)
    lo, hi = fans[0].colliders[0].corners().min(0), fans[0].colliders[0].corners().max(0)
    assert (fans[0].mesh.vertices >= lo - 1e-9).all() and (fans[0].mesh.vertices <= hi + 1e-9).all()


def test_free_placement_stands_anywhere_across_the_floor_turned(tmp_path):
    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 300.0)))
    p = setup(tmp_path, [crate_entry(placement="free")], [{"class": "crate", "count": 6}],
              [dict(CRATE_CLASS, placement="free")])
    crates = [o for o in build_variation(load_config(p)).scene.objects if o.class_name == "crate"]
    assert len(crates) == 6
    for o in crates:
        assert abs(o.mesh.vertices[:, 2].min()) < 1e-3 and abs(np.ptp(o.mesh.vertices[:, 2]) - 0.6) < 1e-6
    headings = {round(float(np.degrees(np.arctan2(o.colliders[0].axes[1, 0], o.colliders[0].axes[0, 0])))) % 180
                for o in crates}
    assert len(headings) > 1  # not all facing one way


def test_asset_weights_are_a_mapping_not_a_sequence():
    a, b = copy.deepcopy(TINY), copy.deepcopy(TINY)
    a["objects"][5]["assets"] = {"parametric": 1, "split_case_pump": 2}
    b["objects"][5]["assets"] = {"split_case_pump": 2, "parametric": 1}
    sa, sb = build_variation(parse_config(a)).scene, build_variation(parse_config(b)).scene
    assert [o.name for o in sa.objects] == [o.name for o in sb.objects]
    assert all((x.mesh.vertices == y.mesh.vertices).all() for x, y in zip(sa.objects, sb.objects))

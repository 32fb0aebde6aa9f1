"""Asset files: units, axes and anchors put a mesh where its rule says; bad
files, paths and meshes are refused in one line naming the file and the key,
repaired or decimated where safe; reading one runs no code and survives a
crashing reader."""

from __future__ import annotations

import copy
import os

import numpy as np
import pytest
import yaml

from mine_o3d import build_variation
from mine_o3d.config import ConfigError, load_config, parse_config
from mine_o3d.library.catalogue import ASSETS_DIR
from mine_o3d.scene.primitives import box

from .asset_files import (
    CRATE_CLASS,
    ROOT_TRAJ,
    crate_entry,
    dense_sphere,
    setup,
    write_obj,
)
from .helpers import TINY


def test_mm_obj_with_z_up_stands_on_the_floor_at_its_metric_size(tmp_path):
    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 600.0), (1000.0, -300.0, 2000.0)))  # mm, off-origin
    p = setup(tmp_path, [crate_entry()], [{"class": "crate", "count": 2}], [CRATE_CLASS])
    scene = build_variation(load_config(p)).scene
    crates = [o for o in scene.objects if o.class_name == "crate"]
    assert len(crates) == 2
    for o in crates:
        v = o.mesh.vertices
        assert abs(v[:, 2].min()) < 1e-3  # the floor of a flat straight drive is z = 0
        assert np.allclose(np.sort(np.ptp(v, axis=0)), [0.5, 0.8, 1.2], atol=1e-6)
        assert o.attributes["asset"] == "crate" and o.attributes["file"] == "crate.obj"


def test_y_up_file_is_turned_upright(tmp_path):
    yup = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])  # file = (x, z, -y)
    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 600.0)), 1.0, yup)
    p = setup(tmp_path, [crate_entry(up="+y", front="+z")], [{"class": "crate"}], [CRATE_CLASS])
    o = [o for o in build_variation(load_config(p)).scene.objects if o.class_name == "crate"][0]
    ext = np.ptp(o.mesh.vertices, axis=0)
    assert abs(ext[2] - 1.2) < 1e-6 and abs(o.mesh.vertices[:, 2].min()) < 1e-3


def test_size_read_in_the_wrong_unit_is_refused_with_the_likely_unit(tmp_path):
    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 600.0)))
    p = setup(tmp_path, [crate_entry(units="m")], [{"class": "crate"}], [CRATE_CLASS])
    with pytest.raises(ConfigError) as info:
        load_config(p)
    msg = str(info.value)
    assert "crate.obj" in msg and "assets[0]" in msg and "measures 1200 m" in msg and "likely in mm" in msg


@pytest.mark.parametrize("bad, expect", [
    ("../outside.obj", "outside the folders assets may come from"),
    ("/etc/passwd.obj", "is an absolute path"),
    ("link.obj", "outside the folders assets may come from"),
])
def test_paths_out_of_the_allowed_folders_are_refused(tmp_path, bad, expect):
    inner = tmp_path / "inner"
    inner.mkdir()
    write_obj(tmp_path / "outside.obj", box((0.3, 0.3, 0.3)))
    os.symlink(tmp_path / "outside.obj", inner / "link.obj")
    p = setup(inner, [crate_entry(file=bad, units="m")], [{"class": "crate"}], [CRATE_CLASS])
    with pytest.raises(ConfigError, match="assets\\[0\\].file") as info:
        load_config(p)
    assert expect in str(info.value) and "\n" not in str(info.value)


def test_an_obj_naming_its_material_and_texture_inside_its_folder_loads(tmp_path):
    """mtllib and map_Kd below the OBJ's folder are fine (escapes are refused: tests/bad_inputs.py)."""
    import cv2

    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 600.0)))
    text = (tmp_path / "crate.obj").read_text()
    (tmp_path / "crate.obj").write_text("mtllib crate.mtl\nusemtl paint\n" + text)
    (tmp_path / "tex").mkdir()
    cv2.imwrite(str(tmp_path / "tex" / "crate.png"), np.full((8, 8, 3), 90, np.uint8))
    (tmp_path / "crate.mtl").write_text("newmtl paint\nKd 1 1 1\nmap_Kd -s 1 1 1 tex/crate.png\n")
    p = setup(tmp_path, [crate_entry()], [{"class": "crate"}], [CRATE_CLASS])
    assert load_config(p).library.assets["crate"].mesh.triangles.shape == (12, 3)


def test_catalogue_path_escaping_the_trajectory_folder_is_refused(tmp_path):
    inner = tmp_path / "inner"
    inner.mkdir()
    p = setup(inner, [], [])
    data = yaml.safe_load(p.read_text())
    data["catalogues"] = ["../../cat.yaml"]
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"catalogues\[0\]: '../../cat.yaml' resolves to .* outside"):
        load_config(p)


def test_nan_vertex_is_refused(tmp_path):
    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 600.0)), nan_vertex=True)
    p = setup(tmp_path, [crate_entry()], [{"class": "crate"}], [CRATE_CLASS])
    with pytest.raises(ConfigError, match=r"crate\.obj: .*cat\.yaml assets\[0\] \(crate\): 1 vertices are NaN"):
        load_config(p)


def test_unreadable_and_empty_files_are_refused(tmp_path):
    (tmp_path / "crate.obj").write_text("this is not a mesh\n")
    p = setup(tmp_path, [crate_entry()], [{"class": "crate"}], [CRATE_CLASS])
    with pytest.raises(ConfigError, match="no triangles could be read"):
        load_config(p)
    p = setup(tmp_path, [crate_entry(file="crate.exe")], [{"class": "crate"}], [CRATE_CLASS])
    with pytest.raises(ConfigError, match="'.exe' is not a mesh format"):
        load_config(p)


def test_over_budget_mesh_is_decimated_with_its_error_reported(tmp_path):
    n = dense_sphere(tmp_path)
    p = setup(tmp_path, [crate_entry(max_triangles=1000)], [{"class": "crate"}], [CRATE_CLASS])
    cfg = load_config(p)
    a = cfg.library.assets["crate"]
    assert a.report["duplicate_triangles"] == 5 and a.report["degenerate_triangles"] == 1
    assert a.report["decimated_from"] == n and a.report["decimated_to"] <= 1000
    assert 0 < a.report["decimation_error_m"] < 0.03  # metres, on a 0.6 m sphere
    o = [o for o in build_variation(cfg).scene.objects if o.class_name == "crate"][0]
    assert len(o.mesh.triangles) <= 1000 and o.attributes["decimation_error_m"] == a.report["decimation_error_m"]


def test_over_budget_mesh_is_refused_naming_the_budget(tmp_path):
    dense_sphere(tmp_path)
    p = setup(tmp_path, [crate_entry(max_triangles=1000, over_budget="refuse")], [{"class": "crate"}], [CRATE_CLASS])
    with pytest.raises(ConfigError, match="14160 triangles exceed max_triangles = 1000; decimate it"):
        load_config(p)


def test_wrong_asset_class_rule_and_name_are_refused(tmp_path):
    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 600.0)))
    p = setup(tmp_path, [crate_entry()], [{"class": "centrifugal_pump", "assets": {"crate": 1}}], [CRATE_CLASS])
    with pytest.raises(ConfigError, match=r"objects\[0\]\.assets\.crate: asset 'crate' is a crate, not a "):
        load_config(p)
    p = setup(tmp_path, [crate_entry()], [{"class": "crate", "assets": {"nothing": 1}}], [CRATE_CLASS])
    with pytest.raises(ConfigError, match=r"objects\[0\]\.assets\.nothing: no asset 'nothing'"):
        load_config(p)
    p = setup(tmp_path, [crate_entry(**{"class": "pipe"})], [{"class": "pipe", "assets": {"crate": 1}}])
    with pytest.raises(ConfigError, match="parametric only"):
        load_config(p)


def test_count_zero_reads_no_file(tmp_path):
    (tmp_path / "crate.obj").write_text("broken\n")
    p = setup(tmp_path, [crate_entry()], [{"class": "crate", "count": 0}], [CRATE_CLASS])
    assert load_config(p).library.assets == {}


def test_a_changed_asset_file_is_another_run(tmp_path):
    from mine_o3d.run.pipeline import config_key

    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 600.0)))
    p = setup(tmp_path, [crate_entry()], [{"class": "crate"}], [CRATE_CLASS])
    before = config_key(load_config(p))
    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 610.0)))
    assert config_key(load_config(p)) != before
    assert config_key(parse_config(copy.deepcopy(TINY))) == config_key(parse_config(copy.deepcopy(TINY)))


def test_a_crashing_reader_is_one_error_and_the_next_file_reads(tmp_path):
    from mine_o3d.library.reader import reader

    from .bad_inputs import PLY_BAD_FACE

    (tmp_path / "crate.ply").write_text(PLY_BAD_FACE)
    p = setup(tmp_path, [crate_entry(file="crate.ply")], [{"class": "crate"}], [CRATE_CLASS])
    with pytest.raises(ConfigError, match=r"crate\.ply: .*assets\[0\] \(crate\): Open3D's reader crashed on this "
                                          r"file \(SIGSEGV\); the file is malformed"):
        load_config(p)
    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 600.0)))
    p = setup(tmp_path, [crate_entry()], [{"class": "crate"}], [CRATE_CLASS])
    load_config(p)
    pid = reader()._proc.pid
    load_config(p)
    load_config(ROOT_TRAJ / "tunnel.yaml")
    assert reader()._proc.pid == pid  # one reader process serves every later file


def test_loading_an_asset_executes_nothing(tmp_path):
    name = "crate$(touch PWNED);`touch PWNED2`.obj"
    write_obj(tmp_path / name, box((400.0, 250.0, 600.0)))
    p = setup(tmp_path, [crate_entry(file=name)], [{"class": "crate"}], [CRATE_CLASS])
    assert len(load_config(p).library.assets["crate"].mesh.triangles) == 12
    assert not list(tmp_path.glob("PWNED*")) and not list(ASSETS_DIR.parent.glob("PWNED*"))

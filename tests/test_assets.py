"""Asset files: units, axes and anchors put a mesh where its rule says; bad
files and paths are refused in one line naming the file and the key; classes
added in the YAML reach every output."""

from __future__ import annotations

import copy
import json
import os

import numpy as np
import pytest
import yaml

from mine_o3d import build_variation
from mine_o3d.config import ConfigError, load_config, parse_config
from mine_o3d.core.classes import table_from_manifest
from mine_o3d.library.catalogue import ASSETS_DIR, BUNDLED_CATALOGUE, read_catalogue
from mine_o3d.scene.primitives import box

from .helpers import TINY, run

STRAIGHT = [[0, 0, 0], [10, 0, 0], [20, 0, 0]]
ROOT_TRAJ = ASSETS_DIR.parent / "trajectories"


def write_obj(path, mesh, scale=1.0, rows=None, nan_vertex=False):
    v = (mesh.vertices @ (np.eye(3) if rows is None else rows).T) * scale
    lines = [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in v]
    if nan_vertex:
        lines[0] = "v nan 0 0"
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.triangles]
    path.write_text("\n".join(lines) + "\n")


def setup(tmp_path, entries, objects, classes=(), centreline=STRAIGHT, name="t.yaml"):
    """A catalogue of ``entries`` and a trajectory using it, in tmp_path; returns the trajectory's path."""
    (tmp_path / "cat.yaml").write_text(yaml.safe_dump({"version": 1, "assets": entries}))
    cfg = copy.deepcopy(TINY)
    cfg["tunnel"]["centreline"] = centreline
    cfg["catalogues"] = ["cat.yaml"]
    cfg["classes"] = list(classes)
    cfg["objects"] = objects
    p = tmp_path / name
    p.write_text(yaml.safe_dump(cfg))
    return p


def crate_entry(**kw):
    return dict({"name": "crate", "file": "crate.obj", "class": "crate", "units": "mm", "up": "+z"}, **kw)


CRATE_CLASS = {"name": "crate", "color": [10, 200, 30]}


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


def _dense_sphere(tmp_path):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(radius=300.0, resolution=60)  # mm; 14160 triangles
    v, t = np.asarray(m.vertices), np.asarray(m.triangles)
    tris = np.vstack([t, t[:5], [[0, 0, 1]]])  # five duplicate triangles and a degenerate one
    (tmp_path / "crate.obj").write_text("\n".join([f"v {a} {b} {c}" for a, b, c in v]
                                                  + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in tris]) + "\n")
    return len(t)


def test_over_budget_mesh_is_decimated_with_its_error_reported(tmp_path):
    n = _dense_sphere(tmp_path)
    p = setup(tmp_path, [crate_entry(max_triangles=1000)], [{"class": "crate"}], [CRATE_CLASS])
    cfg = load_config(p)
    a = cfg.library.assets["crate"]
    assert a.report["duplicate_triangles"] == 5 and a.report["degenerate_triangles"] == 1
    assert a.report["decimated_from"] == n and a.report["decimated_to"] <= 1000
    assert 0 < a.report["decimation_error_m"] < 0.03  # metres, on a 0.6 m sphere
    o = [o for o in build_variation(cfg).scene.objects if o.class_name == "crate"][0]
    assert len(o.mesh.triangles) <= 1000 and o.attributes["decimation_error_m"] == a.report["decimation_error_m"]


def test_over_budget_mesh_is_refused_naming_the_budget(tmp_path):
    _dense_sphere(tmp_path)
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


def test_bundled_catalogue_loads_every_asset_and_its_texture():
    from mine_o3d.library.meshfile import load_asset

    cat = read_catalogue(BUNDLED_CATALOGUE, "assets/catalogue.yaml")
    formats = {e.file.rsplit(".", 1)[1] for e in cat.assets}
    assert {"obj", "ply", "stl", "off", "gltf"} <= formats
    for e in cat.assets:
        a = load_asset(ASSETS_DIR / e.file, e, e.name)
        assert len(a.mesh.triangles) > 100 and np.isfinite(a.mesh.vertices).all()
        assert (a.texture is not None) == (e.file.endswith(".gltf"))


def test_bundled_assets_are_what_the_generator_makes(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_assets", ASSETS_DIR / "make_assets.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.HERE = tmp_path
    mod.main()
    for f in tmp_path.iterdir():
        assert f.read_bytes() == (ASSETS_DIR / f.name).read_bytes(), f.name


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


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def test_textured_gltf_renders_its_texture_under_flat_light(tmp_path):
    """Under FLAT_LIGHT (unlit, white vertex colour) a pixel is its texel: Open3D uploads albedo_img as an
    sRGB texture (sampled and filtered in linear light) and the dataset's view (no post-processing) writes
    that linear value to the 8-bit image unencoded, so texel c renders as 255 · linear(c). The mean under
    the (eroded) mask matches the texture's mean in linear light within 2 levels of 255 (8-bit rounding and
    texture filtering), and a plain grey render differs."""
    import importlib.util

    import cv2

    from mine_o3d.scene.lighting import FLAT_LIGHT, scene_appearance
    from mine_o3d.scene.materials import Look
    from mine_o3d.sensors.raycast import Labeller
    from mine_o3d.sensors.render import renderer_for

    spec = importlib.util.spec_from_file_location("make_assets", ASSETS_DIR / "make_assets.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    tex = np.zeros((64, 64, 3), np.uint8)
    tex[...] = (200, 70, 40)
    tex[::2, :, 1] = 90  # a texture with structure
    cv2.imwrite(str(tmp_path / "crate.png"), cv2.cvtColor(tex, cv2.COLOR_RGB2BGR))
    mod.write_gltf(tmp_path / "crate.gltf", box((0.6, 0.6, 0.6)), "crate.png")
    p = setup(tmp_path, [crate_entry(file="crate.gltf", units="m")], [{"class": "crate", "count": 1,
                                                                       "placement": {"station": [8, 9]}}],
              [CRATE_CLASS])
    cfg = load_config(p)
    var = build_variation(cfg)
    obj = [o for o in var.scene.objects if o.class_name == "crate"][0]
    assert obj.texture is not None and obj.mesh.uvs is not None
    pose = var.walk.world_from_camera[0]
    mask = Labeller(var.scene, var.intrinsics, cfg.grid).cast(pose).instance == obj.id
    inner = cv2.erode(mask.astype(np.uint8), np.ones((3, 3))) > 0
    assert inner.sum() > 50
    r = renderer_for(cfg, var.scene)
    looks, _ = scene_appearance(cfg, var.scene, 0)
    r.load(var.scene, looks, FLAT_LIGHT)
    got = r.render(var.intrinsics, pose)[inner].astype(float).mean(0)
    want = 255 * _srgb_to_linear(tex.reshape(-1, 3)).mean(0)  # (147.3, 20.8, 5.4)
    assert np.abs(got - want).max() <= 2, (got, want)
    plain = dict(looks)
    plain[obj.id] = Look(np.full_like(tex, 128), looks[obj.id].roughness, looks[obj.id].metallic)
    r.load(var.scene, plain, FLAT_LIGHT)
    untextured = r.render(var.intrinsics, pose)[inner].astype(float).mean(0)
    assert np.abs(untextured - 255 * _srgb_to_linear(128)).max() <= 2  # 55: the same rule, another texel
    assert np.abs(got - untextured).max() > 20, (got, untextured)


def _make_assets_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_assets", ASSETS_DIR / "make_assets.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_textured_mesh_over_budget_keeps_its_uvs_and_renders_textured(tmp_path):
    import cv2
    import open3d as o3d

    from mine_o3d.core.types import Mesh
    from mine_o3d.scene.lighting import FLAT_LIGHT, scene_appearance
    from mine_o3d.sensors.raycast import Labeller
    from mine_o3d.sensors.render import renderer_for

    mod = _make_assets_module()
    dense = o3d.geometry.TriangleMesh.create_box(0.6, 0.6, 0.6).subdivide_midpoint(3)  # 768 triangles
    mesh = Mesh(np.asarray(dense.vertices, float), np.asarray(dense.triangles, np.int64))
    yy, xx = np.mgrid[0:64, 0:64]
    tex = np.stack([xx * 4, yy * 4, np.full_like(xx, 128)], -1).astype(np.uint8)  # UVs show in the colour
    cv2.imwrite(str(tmp_path / "crate.png"), cv2.cvtColor(tex, cv2.COLOR_RGB2BGR))
    mod.write_gltf(tmp_path / "crate.gltf", mesh, "crate.png")
    objects = [{"class": "crate", "count": 1, "placement": {"station": [8, 9]}}]
    means = []
    for budget in (100_000, 200):
        p = setup(tmp_path, [crate_entry(file="crate.gltf", units="m", max_triangles=budget)], objects, [CRATE_CLASS],
                  name=f"t{budget}.yaml")
        cfg = load_config(p)
        a = cfg.library.assets["crate"]
        assert a.texture is not None and a.mesh.uvs is not None
        # the UVs the file's projection gives each corner (file frame = object frame + the floor anchor's shift;
        # the reader flips v: glTF's origin is the image's top left)
        want = mod.box_uvs(Mesh(a.mesh.vertices + [0.3, 0.3, 0.0], a.mesh.triangles))[1] * [1, -1] + [0, 1]
        assert np.abs(a.mesh.uvs - want).max() < 1e-4
        var = build_variation(cfg)
        obj = [o for o in var.scene.objects if o.class_name == "crate"][0]
        pose = var.walk.world_from_camera[0]
        mask = Labeller(var.scene, var.intrinsics, cfg.grid).cast(pose).instance == obj.id
        inner = cv2.erode(mask.astype(np.uint8), np.ones((3, 3))) > 0
        r = renderer_for(cfg, var.scene)
        r.load(var.scene, scene_appearance(cfg, var.scene, 0)[0], FLAT_LIGHT)
        means.append(r.render(var.intrinsics, pose)[inner].astype(float).mean(0))
    assert a.report["decimated_from"] == 768 and a.report["decimated_to"] <= 200
    assert np.abs(means[0] - means[1]).max() <= 2, means
    assert np.abs(means[1] - means[1].mean()).max() > 5  # coloured by UV, not a flat grey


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


def test_assets_md_is_generated_and_current():
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("gen_assets_md", root / "docs" / "gen_assets_md.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    text = (root / "docs" / "assets.md").read_text(encoding="utf-8")
    assert text == mod.document()
    rows = [r for r in text.splitlines() if r.startswith("| `")]
    assert len(rows) >= 17 and all(r.rstrip().rstrip("|").split("|")[-1].strip() for r in rows)


def test_a_changed_asset_file_is_another_run(tmp_path):
    from mine_o3d.run.pipeline import config_key

    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 600.0)))
    p = setup(tmp_path, [crate_entry()], [{"class": "crate"}], [CRATE_CLASS])
    before = config_key(load_config(p))
    write_obj(tmp_path / "crate.obj", box((400.0, 250.0, 610.0)))
    assert config_key(load_config(p)) != before
    assert config_key(parse_config(copy.deepcopy(TINY))) == config_key(parse_config(copy.deepcopy(TINY)))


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


@pytest.mark.slow
def test_a_wheel_carries_the_bundled_assets_and_finds_them_installed(tmp_path):
    """``pip wheel`` of the project holds assets/ as mine_o3d/assets/; unpacked (a pure-Python wheel's
    install) and imported from there, the catalogue and its files are read from the package."""
    import shutil
    import subprocess
    import sys
    import zipfile

    root = ASSETS_DIR.parent
    src = tmp_path / "src"  # a copy: pip builds in the source tree
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md"):
        shutil.copy2(root / name, src / name)
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(root / "mine_o3d", src / "mine_o3d", ignore=skip)
    shutil.copytree(root / "assets", src / "assets", ignore=skip)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", ".", "-w",
                    str(tmp_path / "dist")], cwd=src, check=True, capture_output=True)
    wheel = next((tmp_path / "dist").glob("mine_o3d-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    bundled = {e.file for e in read_catalogue(BUNDLED_CATALOGUE, "k").assets} | {"catalogue.yaml",
                                                                                   "transformer.bin",
                                                                                   "transformer_albedo.png"}
    assert {f"mine_o3d/assets/{f}" for f in bundled} <= names
    assert "mine_o3d/library/_child.py" in names and not any(n.startswith("assets/") for n in names)
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(dict(copy.deepcopy(TINY), objects=[
        {"class": "centrifugal_pump", "count": 1, "assets": {"split_case_pump": 1}},
        {"class": "valve", "count": 0}])))
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import mine_o3d; from mine_o3d.library.catalogue import "
            "ASSETS_DIR; from mine_o3d.config import load_config; c = load_config(sys.argv[2]); "
            "print(mine_o3d.__file__, ASSETS_DIR, c.library.assets['split_case_pump'].report['triangles'])")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", code, str(site), str(tmp_path / "t.yaml")], cwd=tmp_path, env=env,
                         check=True, capture_output=True, text=True).stdout.split()
    assert out[0] == str(site / "mine_o3d" / "__init__.py") and out[1] == str(site / "mine_o3d" / "assets")
    assert int(out[2]) > 100

"""An imported model keeps its materials: each part is drawn in its own
colour, texture, roughness and metalness, and a texture the file names that
cannot be read is said once, in one line naming the file and the texture."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from mine_o3d import build_variation
from mine_o3d.config import load_config
from mine_o3d.scene.primitives import box

from .asset_files import CRATE_CLASS, crate_entry, setup

ROOT = Path(__file__).resolve().parents[1]

RED = {"baseColorFactor": [0.8, 0.04, 0.03, 1.0], "roughnessFactor": 0.9, "metallicFactor": 0.0}
BLUE = {"baseColorFactor": [0.03, 0.08, 0.8, 1.0], "roughnessFactor": 0.3, "metallicFactor": 0.6,
        "baseColorTexture": {"index": 0}}  # its image is not there: the factor alone


def write_two_material_gltf(path, texture_name="paint_missing.png", texture=None) -> None:
    """A glTF of two stacked boxes in one mesh, two primitives: the lower one red, the upper one blue with a
    base-colour texture named ``texture_name`` (written when ``texture``, (h, w, 3) uint8 RGB, is given)."""
    if texture is not None:
        cv2.imwrite(str(path.parent / texture_name), cv2.cvtColor(texture, cv2.COLOR_RGB2BGR))
    parts = [box((0.5, 0.4, 0.45), (0.0, 0.0, 0.45)), box((0.5, 0.4, 0.45), (0.0, 0.0, 1.35))]
    blob, views, accessors, prims = b"", [], [], []
    for j, m in enumerate(parts):
        arrays = [(m.vertices.astype(np.float32), 34962, "VEC3", 5126), (m.uvs.astype(np.float32), 34962, "VEC2", 5126),
                  (m.triangles.astype(np.uint32).ravel(), 34963, "SCALAR", 5125)]
        for data, target, kind, component in arrays:
            views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": data.nbytes, "target": target})
            acc = {"bufferView": len(views) - 1, "componentType": component, "count": len(data), "type": kind}
            if kind == "VEC3":
                acc.update(min=data.min(0).tolist(), max=data.max(0).tolist())
            accessors.append(acc)
            blob += data.tobytes()
        first = len(accessors) - 3
        prims.append({"attributes": {"POSITION": first, "TEXCOORD_0": first + 1}, "indices": first + 2, "material": j})
    (path.parent / "crate.bin").write_bytes(blob)
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": prims}],
           "materials": [{"pbrMetallicRoughness": RED}, {"pbrMetallicRoughness": BLUE}],
           "textures": [{"source": 0}], "images": [{"uri": texture_name}],
           "buffers": [{"uri": "crate.bin", "byteLength": len(blob)}], "bufferViews": views, "accessors": accessors}
    path.write_text(json.dumps(doc), encoding="utf-8")


def _hue(rgb: np.ndarray) -> float:
    """Hue in degrees of a mean RGB colour."""
    return float(cv2.cvtColor(np.asarray(rgb, np.float32).reshape(1, 1, 3) / 255.0, cv2.COLOR_RGB2HSV)[0, 0, 0])


def test_each_material_of_a_gltf_renders_in_its_own_colour_and_a_missing_texture_is_said_once(tmp_path, capfd):
    from mine_o3d.core.types import SceneObject
    from mine_o3d.scene.lighting import scene_appearance
    from mine_o3d.sensors.raycast import Labeller
    from mine_o3d.sensors.render import renderer_for

    write_two_material_gltf(tmp_path / "crate.gltf")
    p = setup(tmp_path, [crate_entry(file="crate.gltf", units="m")],
              [{"class": "crate", "count": 1, "placement": {"station": [6, 7]}}], [CRATE_CLASS])
    capfd.readouterr()
    cfg = load_config(p)
    load_config(p)  # loaded again (a worker process, a second run): said once all the same
    var = build_variation(cfg)
    said = [s for s in capfd.readouterr().err.splitlines() if s.strip()]
    assert len(said) == 1 and said[0].startswith("warning: ") and "crate.gltf" in said[0] \
        and "'paint_missing.png'" in said[0], said
    assert cfg.library.assets["crate"].report["unreadable_textures"] == ["paint_missing.png"]

    obj = next(o for o in var.scene.objects if o.class_name == "crate")
    looks, _ = scene_appearance(cfg, var.scene, 0)
    mats = looks[obj.id].materials
    assert np.allclose([(m.roughness, m.metallic) for m in mats], [(0.9, 0.0), (0.3, 0.6)])  # the file's own
    # the labels of each part: the object split in two by material, cast like any scene
    part_of = np.asarray(obj.texture.triangle_paint)
    assert np.bincount(part_of).tolist() == [12, 12]
    tris = obj.mesh.triangles
    halves = tuple(SceneObject(900 + j, "crate", f"part{j}", replace(obj.mesh, triangles=tris[part_of == j]))
                   for j in (0, 1))
    split = replace(var.scene, objects=tuple(o for o in var.scene.objects if o.id != obj.id) + halves)
    pose = var.walk.world_from_camera[0]
    inst = Labeller(split, var.intrinsics, cfg.grid).cast(pose).instance
    image = renderer_for(cfg, var.scene).render(var.intrinsics, pose).astype(np.float64)
    seen = []
    for j in (0, 1):
        inner = cv2.erode((inst == 900 + j).astype(np.uint8), np.ones((3, 3))) > 0
        assert inner.sum() > 60, (j, int(inner.sum()))
        seen.append(image[inner].mean(0))
    red, blue = seen
    assert red.max() > 20 and blue.max() > 20, seen  # lit, not black
    # the cap lamp saturates the near faces: the hue tells the paints apart (red 0°, blue 240°)
    assert min(_hue(red), 360 - _hue(red)) < 25 and red.argmax() == 0, red
    assert 195 < _hue(blue) < 265 and blue.argmax() == 2, blue


def test_a_decimated_model_keeps_each_triangle_in_its_material(tmp_path):
    write_two_material_gltf(tmp_path / "crate.gltf")
    p = setup(tmp_path, [crate_entry(file="crate.gltf", units="m", max_triangles=16)],
              [{"class": "crate", "count": 1, "placement": {"station": [6, 7]}}], [CRATE_CLASS])
    a = load_config(p).library.assets["crate"]
    assert a.report["decimated_from"] == 24 and a.report["decimated_to"] <= 16
    centre_z = a.mesh.vertices[a.mesh.triangles].mean(1)[:, 2]
    assert np.array_equal(a.texture.triangle_paint, (centre_z > 0.9).astype(int))  # red below, blue above


def test_randomise_repaints_every_material_and_keeps_a_texture_of_its_own_size(tmp_path):
    """Paint shift, rust and dirt reach each material of a file; a 64² texture stays 64² (the rust and dirt
    noise is drawn at 256² and resized to it)."""
    from mine_o3d.scene.lighting import scene_appearance

    yy, xx = np.mgrid[0:64, 0:64]
    tex = np.stack([xx, yy, np.full_like(xx, 200)], -1).astype(np.uint8)
    write_two_material_gltf(tmp_path / "crate.gltf", "paint.png", tex)
    objects = [{"class": "crate", "count": 1, "placement": {"station": [6, 7]}}]
    p = setup(tmp_path, [crate_entry(file="crate.gltf", units="m")], objects, [CRATE_CLASS])
    data = yaml.safe_load(p.read_text(encoding="utf-8"))
    data["randomise"] = {"paint_hue_deg": 10, "rust": [0.6, 0.6], "dirt": [0.3, 0.3]}
    q = tmp_path / "randomised.yaml"
    q.write_text(yaml.safe_dump(data), encoding="utf-8")
    plain, rough = (load_config(x) for x in (p, q))
    looks = []
    for cfg in (plain, rough):
        var = build_variation(cfg)
        obj = next(o for o in var.scene.objects if o.class_name == "crate")
        looks.append(scene_appearance(cfg, var.scene, 0)[0][obj.id].materials)
    (red, blue), (red_r, blue_r) = looks
    assert red.albedo.shape == (1, 1, 3) and blue.albedo.shape == blue_r.albedo.shape == (64, 64, 3)
    assert red_r.albedo.shape == (256, 256, 3)  # rust and dirt patterns on the plain colour
    for before, after in ((red, red_r), (blue, blue_r)):
        assert np.abs(after.albedo.astype(int).mean((0, 1)) - before.albedo.astype(int).mean((0, 1))).max() > 5


TWO_PROCESSES = """
import sys
from mine_o3d.run.backends import local
from mine_o3d.config import load_config
from tests.helpers import run
cfg = load_config(sys.argv[1])
run(cfg, sys.argv[2], backend=local.create(2, rgb=False, wait_for_helpers=True), config_path=sys.argv[1])
"""


@pytest.mark.slow  # a run with a second process (each imports Open3D): ~10-20 s
def test_a_missing_texture_is_said_once_by_a_run_of_two_processes(tmp_path):
    """The worker process reads the assets again; the run still says the missing texture once."""
    write_two_material_gltf(tmp_path / "crate.gltf")
    p = setup(tmp_path, [crate_entry(file="crate.gltf", units="m")],
              [{"class": "crate", "count": 1, "placement": {"station": [6, 7]}}], [CRATE_CLASS])
    data = yaml.safe_load(p.read_text(encoding="utf-8"))
    data["trajectory"]["frames"], data["outputs"] = 8, {"rgb": False}
    p.write_text(yaml.safe_dump(data), encoding="utf-8")
    out = subprocess.run([sys.executable, "-c", TWO_PROCESSES, str(p), str(tmp_path / "out")], capture_output=True,
                         text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    said = [s for s in out.stderr.splitlines() if s.startswith("warning: ")]
    assert len(said) == 1 and "'paint_missing.png'" in said[0], out.stderr[-2000:]

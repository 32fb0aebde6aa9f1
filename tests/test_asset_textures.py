"""Textured assets: a glTF's texture is rendered under flat light, and a
textured mesh decimated over its budget keeps its UVs and renders textured."""

from __future__ import annotations

import numpy as np

from mine_o3d import build_variation
from mine_o3d.config import load_config
from mine_o3d.scene.primitives import box

from .asset_files import (
    CRATE_CLASS,
    crate_entry,
    make_assets_module,
    setup,
    srgb_to_linear,
)


def test_textured_gltf_renders_its_texture_under_flat_light(tmp_path):
    """Under FLAT_LIGHT (unlit, white vertex colour) a pixel is its texel: Open3D uploads albedo_img as an
    sRGB texture (sampled and filtered in linear light) and the dataset's view (no post-processing) writes
    that linear value to the 8-bit image unencoded, so texel c renders as 255 · linear(c). The mean under
    the (eroded) mask matches the texture's mean in linear light within 2 levels of 255 (8-bit rounding and
    texture filtering), and a plain grey render differs."""
    import cv2

    from mine_o3d.scene.lighting import FLAT_LIGHT, scene_appearance
    from mine_o3d.scene.materials import Look
    from mine_o3d.sensors.raycast import Labeller
    from mine_o3d.sensors.render import renderer_for

    mod = make_assets_module()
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
    want = 255 * srgb_to_linear(tex.reshape(-1, 3)).mean(0)  # (147.3, 20.8, 5.4)
    assert np.abs(got - want).max() <= 2, (got, want)
    plain = dict(looks)
    plain[obj.id] = Look(np.full_like(tex, 128), looks[obj.id].roughness, looks[obj.id].metallic)
    r.load(var.scene, plain, FLAT_LIGHT)
    untextured = r.render(var.intrinsics, pose)[inner].astype(float).mean(0)
    assert np.abs(untextured - 255 * srgb_to_linear(128)).max() <= 2  # 55: the same rule, another texel
    assert np.abs(got - untextured).max() > 20, (got, untextured)


def test_a_textured_mesh_over_budget_keeps_its_uvs_and_renders_textured(tmp_path):
    import cv2
    import open3d as o3d

    from mine_o3d.core.types import Mesh
    from mine_o3d.scene.lighting import FLAT_LIGHT, scene_appearance
    from mine_o3d.sensors.raycast import Labeller
    from mine_o3d.sensors.render import renderer_for

    mod = make_assets_module()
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

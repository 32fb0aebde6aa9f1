"""Scene building: every class placed inside the tunnel without overlap, the
same scene for the same seed, and errors that name the rule or control point."""

import numpy as np
import pytest

from mine_o3d.config import parse_config
from mine_o3d.core.errors import GeometryError, PlacementError
from mine_o3d.core.types import OBB
from mine_o3d.scene.build import build_scene
from mine_o3d.scene.placement import inside_tunnel, obb_overlap


def test_all_six_classes_placed_without_overlap(tiny_dict):
    scene = build_scene(parse_config(tiny_dict))
    classes = {o.class_name for o in scene.objects}
    assert classes == {
        "floor", "wall", "roof", "pipe", "valve", "ladder", "induction_motor", "heat_exchanger", "centrifugal_pump",
    }
    things = [o for o in scene.objects if o.colliders]
    ids = [o.id for o in scene.objects]
    assert ids == list(range(1, len(ids) + 1))
    for i, a in enumerate(things):
        for b in things[i + 1 :]:
            if a.attributes.get("host") == b.id or b.attributes.get("host") == a.id:
                continue  # a valve may sit on its own pipe
            cb = np.array([o.center for o in b.colliders])
            bx = np.stack([o.axes for o in b.colliders])
            hb = np.array([o.half for o in b.colliders])
            for o in a.colliders:
                assert not obb_overlap(o, cb, bx, hb).any(), (a.name, b.name)
        assert inside_tunnel(a.colliders, scene.samples, scene.profile)
        assert np.all(np.isfinite(a.mesh.vertices))


def test_same_seed_same_scene_other_seed_other_scene(tiny_dict):
    a = build_scene(parse_config(tiny_dict))
    b = build_scene(parse_config(tiny_dict))
    for oa, ob in zip(a.objects, b.objects, strict=True):
        np.testing.assert_array_equal(oa.mesh.vertices, ob.mesh.vertices)
    tiny_dict["seed"] = 4
    c = build_scene(parse_config(tiny_dict))
    # the same objects, placed elsewhere (the first three are the tunnel's floor, wall and roof)
    pairs = zip(a.objects[3:], c.objects[3:], strict=True)
    moved = [not np.array_equal(oa.mesh.vertices, oc.mesh.vertices) for oa, oc in pairs]
    assert any(moved)


def test_variations_differ(tiny_dict):
    cfg = parse_config(tiny_dict)
    a, b = build_scene(cfg, 0), build_scene(cfg, 1)
    assert not np.array_equal(a.objects[4].mesh.vertices, b.objects[4].mesh.vertices)


def test_impossible_placement_names_the_rule(tiny_dict):
    tiny_dict["objects"] = [{"class": "heat_exchanger", "count": 30, "placement": {"max_tries": 30}}]
    with pytest.raises(PlacementError, match=r"objects\[0\] #\d+: could not place a heat_exchanger in 30 tries.*rule"):
        build_scene(parse_config(tiny_dict))


def test_bend_tighter_than_profile_names_the_control_point(tiny_dict):
    tiny_dict["tunnel"]["centreline"] = [[0, 0, 0], [10, 0, 0], [11, 1, 0], [11, 10, 0]]
    with pytest.raises(GeometryError, match=r"tunnel\.centreline\[\d\]: the bend .* radius"):
        build_scene(parse_config(tiny_dict))


def test_obb_overlap_basic():
    a = OBB(np.zeros(3), np.eye(3), np.ones(3))
    c = np.array([[1.9, 0, 0], [2.1, 0, 0], [1.5, 1.5, 0]])
    r = np.stack([np.eye(3)] * 3)
    h = np.ones((3, 3))
    # rotated 45° about z: the corner reaches sqrt(2) toward the first box
    rot = np.array([[np.cos(np.pi / 4), -np.sin(np.pi / 4), 0], [np.sin(np.pi / 4), np.cos(np.pi / 4), 0], [0, 0, 1]])
    r[2] = rot
    assert obb_overlap(a, c, r, h).tolist() == [True, False, True]
    assert obb_overlap(a, c[1:2], r[1:2], h[1:2], clearance=0.2).tolist() == [True]


def test_rectangular_profile_builds(tiny_dict):
    tiny_dict["tunnel"]["profile"] = {"shape": "rectangular", "width": 5.0, "height": 4.0}
    scene = build_scene(parse_config(tiny_dict))
    roof = [o for o in scene.objects if o.class_name == "roof"][0]
    assert np.allclose(scene.samples.to_local(roof.mesh.vertices)[:, 2], 4.0, atol=1e-6)


def test_floor_is_swept_in_narrow_strips_of_one_level_surface(tiny_dict):
    """The floor is cut across into strips at most FLOOR_STRIP_M wide (local bounding boxes for the
    raycaster's BVH), still one level surface from wall to wall with the tunnel's area."""
    from mine_o3d.scene.tunnel import FLOOR_STRIP_M

    scene = build_scene(parse_config(tiny_dict))
    floor = [o for o in scene.objects if o.class_name == "floor"][0].mesh
    wall = [o for o in scene.objects if o.class_name == "wall"][0].mesh
    local = scene.samples.to_local(floor.vertices)
    assert np.allclose(local[:, 2], 0.0, atol=1e-6)
    lateral = local[floor.triangles, 1]
    assert (lateral.max(1) - lateral.min(1)).max() <= FLOOR_STRIP_M + 1e-6
    rings = len(scene.samples.s)
    assert len(floor.triangles) == 2 * 5 * (rings - 1)  # 5 m wide: five strips
    edge = scene.samples.to_local(wall.vertices)[:, 2] < 1e-9  # the walls' bottom edges meet the floor's sides
    assert {tuple(p) for p in np.round(wall.vertices[edge], 9)} <= {tuple(p) for p in np.round(floor.vertices, 9)}
    v = floor.vertices[floor.triangles]
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1).sum()
    assert area == pytest.approx(5.0 * scene.samples.length, rel=1e-3)

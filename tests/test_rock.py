"""Rock with shape (tunnel.rock): bounds, seams, culling, contact with the
equipment, and that a config without it builds today's surface."""

import copy

import numpy as np
import open3d as o3d
import pytest

from mine_o3d.config import ConfigError, parse_config
from mine_o3d.config.checks import MAX_ROCK_TRIANGLES_PER_M, rock_triangles_per_m
from mine_o3d.scene.build import build_scene
from mine_o3d.scene.noise import fbm, gradient_noise
from mine_o3d.scene.rock import displacement, profile_ring, ring_stations
from mine_o3d.scene.segments import SegmentPlan
from mine_o3d.scene.tunnel import tunnel_meshes

from .helpers import TINY

ROCK = {"amplitude_m": 0.3, "overbreak_m": 0.1, "scale_m": 1.0, "octaves": 3, "spacing_m": 0.2,
        "floor": {"amplitude_m": 0.03, "rut_depth_m": 0.08, "loose_rock_m": 0.1, "loose_rock_density": 0.6},
        "shotcrete": {"share": 0.5, "section_m": [4, 8], "smoothing": 0.2}}


def rock_config(rock=None, **top):
    d = copy.deepcopy(TINY)
    d["tunnel"]["rock"] = copy.deepcopy(ROCK if rock is None else rock)
    d.update(top)
    return parse_config(d)


@pytest.fixture(scope="module")
def rock_scene():
    cfg = rock_config()
    return cfg, build_scene(cfg)


def test_off_builds_todays_surface_byte_for_byte():
    plain = build_scene(parse_config(copy.deepcopy(TINY)))
    zero = build_scene(rock_config({"amplitude_m": 0, "overbreak_m": 0, "floor": {"rut_depth_m": 0},
                                    "shotcrete": {"share": 0}}))
    today = tunnel_meshes(plain.samples, plain.profile, 2.0)
    for a, b in zip(plain.objects, zero.objects, strict=True):
        assert a.id == b.id and a.name == b.name
        for x, y in ((a.mesh.vertices, b.mesh.vertices), (a.mesh.triangles, b.mesh.triangles)):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes()
    for o in plain.objects[:3]:
        assert o.mesh.vertices.tobytes() == today[o.name].vertices.tobytes() and not o.attributes


def test_noise_is_a_function_of_the_point():
    pts = np.random.default_rng(0).uniform(-50, 50, (5000, 3))
    whole = fbm(pts, 1.3, 4, 99)
    parts = np.concatenate([fbm(pts[i:i + 700], 1.3, 4, 99) for i in range(0, 5000, 700)])
    assert whole.tobytes() == parts.tobytes()  # the same in any chunk: no state
    assert np.all(np.abs(whole) <= 1) and 0.15 < whole.std() < 0.4
    assert not np.array_equal(whole, fbm(pts, 1.3, 4, 100))  # the key matters
    assert np.allclose(gradient_noise(np.array([[3.0, -2.0, 7.0]]), 5), 0.0)  # zero on lattice points
    near = fbm(pts + 1e-6, 1.3, 4, 99)
    assert np.abs(near - whole).max() < 1e-4  # continuous


def test_displacement_bounds_and_chunking(rock_scene):
    cfg, scene = rock_scene
    rock = cfg.tunnel.rock
    yz, outward, arc, pieces = profile_ring(scene.profile, rock.spacing_m)
    st = ring_stations(scene.samples, rock.spacing_m)
    sections = np.array([[5.0, 12.0]])
    d = displacement(rock, st, yz, arc, pieces, 1234, sections, np.ones((len(st), len(yz))))
    floor = np.zeros(len(yz), bool)
    floor[pieces["floor"]] = True
    walls = d[:, ~floor]
    assert walls.min() >= 0 and walls.max() <= rock.overbreak_m + rock.amplitude_m
    assert walls.max() > 0.5 * (rock.overbreak_m + rock.amplitude_m)  # the amplitude is used
    f = rock.floor
    assert d[:, floor].max() <= f.amplitude_m + f.rut_depth_m + 1e-12  # down: ruts and unevenness
    assert d[:, floor].min() >= -(f.amplitude_m + f.loose_rock_m) - 1e-12  # up: loose rock
    assert d[:, floor].min() < -0.5 * f.loose_rock_m and d[:, floor].max() > 0.5 * f.rut_depth_m
    # the two floor corners do not move: the floor and wall meet there
    assert np.all(d[:, [pieces["floor"][0], pieces["floor"][-1]]] == 0)
    # any run of rings gets the displacement the whole tunnel gives them
    part = displacement(rock, st[37:91], yz, arc, pieces, 1234, sections, np.ones((54, len(yz))))
    assert part.tobytes() == d[37:91].tobytes()
    # shotcrete is smoother: less relief on the walls inside the section
    inside, outside = (st > 6) & (st < 11), (st > 14) & (st < 24)
    assert d[inside][:, ~floor].std() < 0.6 * d[outside][:, ~floor].std()


def test_walls_move_outward_only_and_surfaces_share_their_seams(rock_scene):
    cfg, scene = rock_scene
    floor, wall, roof = (o.mesh for o in scene.objects[:3])
    from matplotlib.path import Path as Polygon

    # the design opening (the profile's polygon, 1 mm in: to_local's error on a slight curve): no wall or roof
    # vertex lies inside it
    yz, outward, _, _ = profile_ring(scene.profile, cfg.tunnel.rock.spacing_m)
    opening = Polygon(yz - 1e-3 * outward)
    straight = scene.samples.s[scene.samples.s < 11.0][-1]  # nearly straight there: to_local is accurate
    for mesh in (wall, roof):
        loc = scene.samples.to_local(mesh.vertices)
        loc = loc[(loc[:, 0] > 0.5) & (loc[:, 0] < straight)]
        assert len(loc) > 1000 and not opening.contains_points(loc[:, 1:]).any()
    # shared vertices are the same numbers: floor–wall along both floor corners, wall–roof at the springlines
    rings = len(ring_stations(scene.samples, cfg.tunnel.rock.spacing_m))
    fv = floor.vertices.reshape(rings, -1, 3)
    wv = {tuple(v) for v in wall.vertices}
    rv = {tuple(v) for v in roof.vertices}
    assert all(tuple(v) in wv for v in np.vstack([fv[:, 0], fv[:, -1]]))
    rg = roof.vertices.reshape(rings, -1, 3)
    assert all(tuple(v) in wv for v in np.vstack([rg[:, 0], rg[:, -1]]))
    assert len(wv & rv) == 2 * rings
    # and one mesh's triangles share its vertices: a culled stretch has no seam of its own
    assert len(np.unique(wall.triangles)) == len(wall.vertices)


def test_budget_per_metre_and_culling_keeps_a_frame_flat():
    cfg = rock_config()
    scene = build_scene(cfg)
    stuff = sum(len(o.mesh.triangles) for o in scene.objects[:3])
    assert stuff / scene.samples.length <= rock_triangles_per_m(cfg) <= MAX_ROCK_TRIANGLES_PER_M
    plan = SegmentPlan(scene, 4.0, 6.0)
    per_window = []
    for s in np.arange(2.0, scene.samples.length - 2.0, 3.0):
        lo, hi = plan.window(None, station=s)
        _, sel = plan.select(lo, hi)
        per_window.append(sum(len(sel.get(i, ())) for i in range(3)) / ((hi - lo + 1) * plan.length))
    # a window holds the rock of its own stretches, never more than the stated budget per metre of them
    assert max(per_window) <= 1.05 * rock_triangles_per_m(cfg)


def test_budget_is_checked_at_load_time():
    d = copy.deepcopy(TINY)
    d["tunnel"]["rock"] = {"amplitude_m": 0.1, "spacing_m": 0.02}
    with pytest.raises(ConfigError, match=r"tunnel\.rock\.spacing_m: .*triangles per metre.*raise spacing_m"):
        parse_config(d)


def _floor_height(floor_mesh, origin, points, up):
    """Height of the floor under ``points`` (n, 3) along ``up`` (n, 3), by the raycaster, from 0.5 m above."""
    rs = o3d.t.geometry.RaycastingScene()
    rs.add_triangles(o3d.core.Tensor((floor_mesh.vertices - origin).astype(np.float32)),
                     o3d.core.Tensor(floor_mesh.triangles.astype(np.uint32)))
    rays = np.hstack([points - origin + 0.5 * up, -up]).astype(np.float32)
    return 0.5 - rs.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()


def test_equipment_rests_on_the_floor_and_nothing_enters_it(rock_scene):
    cfg, scene = rock_scene
    samples, origin = scene.samples, scene.local_origin
    floor = scene.objects[0].mesh
    standing = 0
    for o in scene.objects[3:]:
        loc = samples.to_local(o.mesh.vertices)
        feet = loc[:, 2] < 0.005  # vertices on the design floor: the object stands there
        if feet.sum() >= 3:
            standing += 1
            _, _, _, b = samples.frame_at(loc[feet, 0])
            h = _floor_height(floor, origin, o.mesh.vertices[feet], b)
            assert np.all(np.isfinite(h)) and np.abs(h - loc[feet, 2]).max() < 0.005, o.name
    assert standing >= 3  # motors, pumps, exchangers, ladders
    # no vertex of the rock lies inside an object's box (1 mm in): nothing intersects the displaced surface
    verts = np.vstack([s.mesh.vertices for s in scene.objects[:3]])
    for o in scene.objects[3:]:
        for box in o.colliders:
            if box.pass_through:
                continue
            rel = (verts - box.center) @ box.axes
            inside = np.all(np.abs(rel) < box.half - 0.001, axis=1)
            assert not inside.any(), o.name


def test_shotcrete_sections_flag_walls_and_roof_only(rock_scene):
    cfg, scene = rock_scene
    floor, wall, roof = scene.objects[:3]
    assert "shotcrete" not in floor.attributes
    for o in (wall, roof):
        flags = o.attributes["shotcrete"]
        assert flags.shape == (len(o.mesh.triangles),) and 0.1 < flags.mean() < 0.9
    again = build_scene(cfg)  # seeded: the same sections and surface again
    assert again.objects[1].mesh.vertices.tobytes() == wall.mesh.vertices.tobytes()
    other = build_scene(cfg, variation=1)
    assert other.objects[1].mesh.vertices.tobytes() != wall.mesh.vertices.tobytes()

"""The Open3D boundary: one conversion from our types to Open3D's, lighting and
segment plans on the scene side (no Open3D), and the pose viewer's overview
drawn by the process's one offscreen renderer."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mine_o3d import build_variation, parse_config
from mine_o3d.core.o3d_convert import legacy_lines, legacy_mesh, pinhole_intrinsic
from mine_o3d.core.seeds import STREAM_LOOKS, rng_for
from mine_o3d.core.types import Intrinsics, Mesh
from mine_o3d.scene.lighting import plan_lighting, scene_appearance
from mine_o3d.scene.materials import scene_looks
from mine_o3d.scene.segments import SegmentPlan

from .helpers import tiny_config

ROOT = Path(__file__).resolve().parents[1]

# A unit square in z = 0 far from the origin, as two triangles, with UVs.
SQUARE = Mesh(
    vertices=np.array([[1000.0, 2000.0, 5.0], [1001.0, 2000.0, 5.0], [1001.0, 2001.0, 5.0], [1000.0, 2001.0, 5.0]]),
    triangles=np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64),
    uvs=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
)


def test_legacy_mesh_is_the_mesh_in_the_local_frame():
    origin = np.array([1000.0, 2000.0, 0.0])
    m = legacy_mesh(SQUARE, origin, uvs=True)
    assert np.array_equal(np.asarray(m.vertices), [[0, 0, 5], [1, 0, 5], [1, 1, 5], [0, 1, 5]])
    assert np.array_equal(np.asarray(m.triangles), SQUARE.triangles)
    # one UV per triangle corner, in triangle order
    assert np.array_equal(np.asarray(m.triangle_uvs), [[0, 0], [1, 0], [1, 1], [0, 0], [1, 1], [0, 1]])
    world = legacy_mesh(SQUARE)
    assert np.array_equal(np.asarray(world.vertices), SQUARE.vertices)
    assert not world.has_triangle_uvs() and not world.has_vertex_colors()


def test_legacy_mesh_part_keeps_only_its_vertices_normals_and_uvs():
    normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.6, 0.8], [0.6, 0.0, 0.8], [0.0, -0.6, 0.8]])
    part = legacy_mesh(SQUARE, np.zeros(3), triangles=np.array([1]), vertex_normals=normals, uvs=True,
                       color=(0.25, 0.5, 1.0))
    # triangle (0, 2, 3) uses vertices 0, 2, 3: renumbered 0, 1, 2
    assert np.array_equal(np.asarray(part.vertices), SQUARE.vertices[[0, 2, 3]])
    assert np.array_equal(np.asarray(part.triangles), [[0, 1, 2]])
    assert np.array_equal(np.asarray(part.vertex_normals), normals[[0, 2, 3]])
    assert np.array_equal(np.asarray(part.triangle_uvs), [[0, 0], [1, 1], [0, 1]])
    assert np.array_equal(np.asarray(part.vertex_colors), np.tile([0.25, 0.5, 1.0], (3, 1)))


def test_legacy_lines_and_pinhole_intrinsic():
    lines = legacy_lines(np.eye(3), np.array([[0, 1], [1, 2]]), (1.0, 0.0, 0.0))
    assert np.array_equal(np.asarray(lines.lines), [[0, 1], [1, 2]])
    assert np.array_equal(np.asarray(lines.colors), [[1, 0, 0], [1, 0, 0]])
    intr = Intrinsics(640, 480, 500.0, 510.0, 320.0, 240.0)
    k = pinhole_intrinsic(intr)
    # Open3D's pinhole intrinsics put pixel centres at integers (OpenCV)
    assert np.array_equal(k.intrinsic_matrix, intr.opencv_matrix)
    assert (k.width, k.height) == (640, 480)


def test_only_o3d_convert_makes_open3d_geometry_from_our_types():
    makers = {"TriangleMesh", "LineSet", "PinholeCameraIntrinsic"}
    found = []
    for path in sorted((ROOT / "mine_o3d").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in makers:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.func.attr}")
    assert found and all(f.startswith("mine_o3d/core/o3d_convert.py:") for f in found), found


def test_only_render_py_makes_an_offscreen_renderer():
    users = [p.relative_to(ROOT).as_posix() for p in sorted((ROOT / "mine_o3d").rglob("*.py"))
             if "OffscreenRenderer(" in p.read_text(encoding="utf-8")]
    assert users == ["mine_o3d/sensors/render.py"]


def test_scene_plans_need_no_open3d():
    code = (
        "import sys; from mine_o3d import build_variation, parse_config; "
        "from mine_o3d.scene.lighting import scene_appearance; from mine_o3d.scene.segments import SegmentPlan; "
        f"cfg = parse_config({tiny_config(1)!r}); v = build_variation(cfg); "
        "looks, lighting = scene_appearance(cfg, v.scene); plan = SegmentPlan(v.scene, 4.0, 30.0); "
        "print(len(lighting.lamps) > 0, plan.n > 1, 'open3d' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120,
                         check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True", "False"]


@pytest.fixture(scope="module")
def tiny():
    cfg = parse_config(tiny_config(2))
    return cfg, build_variation(cfg).scene


def test_scene_appearance_draws_looks_then_lighting_from_the_looks_stream(tiny):
    cfg, scene = tiny
    looks, lighting = scene_appearance(cfg, scene, 0)
    rng = rng_for(cfg.seed, 0, STREAM_LOOKS)
    want_looks = scene_looks(rng, scene)
    want = plan_lighting(cfg.lighting, scene, rng)
    assert lighting.cap_lamp_intensity == want.cap_lamp_intensity and lighting.ambient == want.ambient
    assert [(lamp.station, lamp.intensity, lamp.color) for lamp in lighting.lamps] == \
        [(lamp.station, lamp.intensity, lamp.color) for lamp in want.lamps]
    assert all(np.array_equal(looks[i].albedo, want_looks[i].albedo) for i in want_looks)
    other = scene_appearance(cfg, scene, 1)[1]
    assert other.ambient != lighting.ambient  # each variation has its own stream


def test_lamps_between_and_segment_stations(tiny):
    cfg, scene = tiny
    _, lighting = scene_appearance(cfg, scene)
    plan = SegmentPlan(scene, 4.0, 30.0)
    lo, hi = plan.stations(1, 2)
    assert (lo, hi) == (4.0, 12.0)
    assert lighting.lamps_between(lo, hi) == [lamp for lamp in lighting.lamps if 4.0 <= lamp.station <= 12.0]
    assert lighting.lamps_between(0.0, 1e9) == list(lighting.lamps)


def test_segment_plan_splits_every_triangle_into_exactly_one_stretch(tiny):
    _, scene = tiny
    plan = SegmentPlan(scene, 4.0, 30.0)
    for obj, pieces in zip(scene.objects, plan.pieces):
        tris = np.sort(np.concatenate(list(pieces.values())))
        assert np.array_equal(tris, np.arange(len(obj.mesh.triangles)))
    objects, sel = plan.select(0, plan.n - 1)
    assert objects == list(range(len(scene.objects)))
    assert all(np.array_equal(sel[i], np.arange(len(scene.objects[i].mesh.triangles))) for i in objects)


# Run in its own process: Open3D allows one offscreen renderer per process.
_OVERVIEW_THEN_FRAMES = """
import json, sys
import numpy as np
from mine_o3d import build_variation, parse_config
from mine_o3d.sensors import render
from mine_o3d.sensors.raycast import Labeller
from mine_o3d.analysis.overview import write_overview_png

cfg = parse_config(json.loads(sys.argv[1]))
v = build_variation(cfg)
scene, traj, intr, out = v.scene, v.walk, v.intrinsics, sys.argv[2]
lab = Labeller(scene, intr, cfg.grid, max_range=cfg.camera.max_depth_m, cull_segment=cfg.tunnel.cull_segment_m)
pose = traj.world_from_camera[1]

def frame():
    r = render.renderer_for(cfg, scene, plan=lab.cull)
    lab.cast(pose)
    r.show_window(*lab.window)
    return r, r.render(intr, pose)

r, before = frame()
write_overview_png(__import__("pathlib").Path(out) / "overview.png", scene, traj, intr, size=(intr.width, intr.height))
result = {"same_renderer": render.get_renderer(intr.width, intr.height) is r}
try:
    r.render(intr, pose)
    result["unloaded"] = "rendered"
except render.RenderUnavailable as err:
    result["unloaded"] = str(err)
r2, after = frame()
result["same_frame"] = r2 is r and bool(np.array_equal(before, after))
result["frame_mean"] = float(before.mean())
try:
    write_overview_png(__import__("pathlib").Path(out) / "big.png", scene, traj, intr, size=(900, 600))
    result["other_size"] = "rendered"
except render.RenderUnavailable as err:
    result["other_size"] = str(err)
print(json.dumps(result))
"""


def test_overview_is_drawn_by_the_one_renderer_and_frames_after_it_are_unchanged(tmp_path):
    import cv2

    cfg = tiny_config(3)
    out = subprocess.run([sys.executable, "-c", _OVERVIEW_THEN_FRAMES, json.dumps(cfg), str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["same_renderer"]
    assert "no scene is loaded" in result["unloaded"]
    # the overview's look (tone mapping, sun, white background) is undone for the dataset's frames
    assert result["same_frame"] and result["frame_mean"] > 3
    # another size is refused with the reason, not a crash
    assert "renders 128×96; a 900×600 image needs a new process" in result["other_size"]
    assert not (tmp_path / "big.png").exists()
    png = cv2.imread(str(tmp_path / "overview.png"))
    assert png.shape == (96, 2 * 128, 3)
    assert np.median(png) > 200 and png.std() > 5  # white background, something drawn on it

"""Lens distortion: OpenCV's model [k1, k2, p1, p2, k3], checked against OpenCV
itself. The labels of a distorted dataset are exact: its ray hits, read back
from the files, lie on the exported meshes and cv2.projectPoints puts them on
their pixels; zero coefficients change nothing."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest

from mine_o3d import build_variation
from mine_o3d.config import parse_config
from mine_o3d.core.errors import ConfigError
from mine_o3d.core.types import Intrinsics
from mine_o3d.sensors.lens import Lens, lens_problem, source_camera, undistort
from mine_o3d.sensors.raycast import Labeller, grid_directions

from .helpers import run, tiny_config
from .test_scale import tree_bytes

LENS = [-0.25, 0.08, 0.001, -0.0015, -0.01]  # a wide-angle barrel lens with a little tangential distortion
ROOT = Path(__file__).resolve().parents[1]


def cv_undistort(intr: Intrinsics, coeffs, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """OpenCV's undistortion of image points (+0.5 convention) to normalised (x, y)."""
    pts = np.stack([u - 0.5, v - 0.5], -1).reshape(-1, 1, 2)  # OpenCV's integer pixel centres
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 500, 1e-15)
    return cv2.undistortPoints(pts, intr.opencv_matrix, np.array(coeffs), criteria=crit).reshape(*u.shape, 2)


@pytest.mark.parametrize("coeffs", [LENS, [0.12, 0.03, 0.0, 0.0, 0.0], [-0.05, 0.0, 0.004, 0.003, 0.0],
                                    [0.0, 0.0, 0.0, 0.0, 0.02]])
def test_rays_reproject_onto_their_pixel_centres_with_opencv(coeffs):
    intr = Intrinsics.from_hfov(160, 120, 90)
    assert lens_problem(intr, coeffs) is None
    d = Lens(intr, coeffs).directions(160, 120)
    img, _ = cv2.projectPoints(d.reshape(-1, 3), np.zeros(3), np.zeros(3), intr.opencv_matrix, np.array(coeffs))
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    err = np.hypot(img.reshape(120, 160, 2)[..., 0] - u, img.reshape(120, 160, 2)[..., 1] - v)
    assert err.max() < 1e-6
    assert np.abs(d[..., :2] - cv_undistort(intr, coeffs, u + 0.5, v + 0.5)).max() < 1e-9
    assert np.all(d[..., 2] == 1.0)  # z = 1: t_hit is z-depth


def test_every_sample_of_a_grid_and_supersampled_cell_goes_through_the_lens():
    intr = Intrinsics.from_hfov(128, 96, 90)
    lens = Lens(intr, LENS)
    scene = build_variation(parse_config(tiny_config(1))).scene
    for grid, s in (((64, 48), 3), ((40, 30), 2)):
        lab = Labeller(scene, intr, grid, supersample=s, lens=lens, cull_segment=None)
        pose = np.eye(4)
        rays = lab.rays(pose, 0, lab.rows).numpy().reshape(lab.rows, lab.cols, 6)
        cols, rows = grid[0] * s, grid[1] * s
        u, v = np.meshgrid((np.arange(cols) + 0.5) * 128 / cols, (np.arange(rows) + 0.5) * 96 / rows)
        assert np.abs(rays[..., 3:5] - cv_undistort(intr, LENS, u, v)).max() < 1e-6  # float32 rays
        if s % 2 == 0:  # an even s casts the cell centres apart: through the lens too
            uc, vc = np.meshgrid((np.arange(grid[0]) + 0.5) * 128 / grid[0], (np.arange(grid[1]) + 0.5) * 96 / grid[1])
            assert np.abs(lab._centre_dirs[..., :2] - cv_undistort(intr, LENS, uc, vc)).max() < 1e-6
    pinhole = grid_directions(intr, 128, 96)
    assert np.abs(grid_directions(intr, 128, 96, lens) - pinhole).max() > 0.1  # the lens does change the rays


@pytest.mark.parametrize("coeffs, why", [([-0.6, 0, 0, 0, 0], "no ray reaches"),
                                         ([0, 0, 0.3, 0, 0], "no ray reaches"),
                                         ([-0.1, -0.2, 0, 0, 0], "folds over")])
def test_lenses_that_fold_over_the_image_are_refused(coeffs, why):
    intr = Intrinsics.from_hfov(128, 96, 90)
    assert why in lens_problem(intr, coeffs)
    c = tiny_config(1)
    c["camera"]["distortion"] = coeffs
    with pytest.raises(ConfigError, match=r"^t\.yaml: camera\.distortion: .*smaller coefficients"):
        parse_config(c, "t.yaml")


def test_newton_inverse_is_exact_where_the_model_is_strong():
    c = (-0.28, 0.07, 0.002, -0.001, 0.0)
    x, y = np.meshgrid(np.linspace(-1.2, 1.2, 41), np.linspace(-0.9, 0.9, 31))
    from mine_o3d.sensors.lens import distort

    xd, yd = distort(c, x, y)
    xu, yu, res = undistort(c, xd, yd)
    assert np.abs(xu - x).max() < 1e-12 and np.abs(yu - y).max() < 1e-12 and res.max() < 1e-14


def test_the_wide_source_render_covers_every_pixel_at_full_density():
    intr = Intrinsics.from_hfov(128, 96, 90)
    for coeffs in (LENS, [0.3, 0.0, 0.0, 0.0, 0.0]):
        lens = Lens(intr, coeffs)
        src, (mx, my) = lens.source, lens.maps
        assert src == source_camera(intr, coeffs)
        assert mx.min() >= 1 and my.min() >= 1 and mx.max() <= src.width - 2 and my.max() <= src.height - 2
        # ≥ 1 source pixel per image pixel along rows and columns
        assert np.abs(np.diff(mx, axis=1)).min() >= 0.999 and np.abs(np.diff(my, axis=0)).min() >= 0.999


def test_the_rgb_remap_is_opencvs_bilinear_remap_of_the_source():
    """Lens.remap goes through four channels for speed; the pixels are OpenCV's three-channel remap's."""
    lens = Lens(Intrinsics.from_hfov(128, 96, 90), LENS)
    src = lens.source
    img = np.random.default_rng(4).integers(0, 256, (src.height, src.width, 3), dtype=np.uint8)
    ref = cv2.remap(img, *lens.maps, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    out = lens.remap(img)
    assert out.shape == (96, 128, 3) and np.array_equal(out, ref)


def _walk(out: Path, distortion, frames: int = 2) -> Path:
    c = tiny_config(frames)
    if distortion != "absent":
        c["camera"]["distortion"] = distortion
    run(parse_config(c), out)
    return out


def test_zero_coefficients_write_the_pinhole_dataset_byte_for_byte(tmp_path):
    a = _walk(tmp_path / "null", None)
    b = _walk(tmp_path / "zero", [0, 0, 0, 0, 0.0])
    assert tree_bytes(a) == tree_bytes(b)
    da, db = (json.loads((p / "dataset.json").read_text()) for p in (a, b))
    da.pop("seconds_per_stage"), db.pop("seconds_per_stage")
    assert da == db and "distortion" not in da["config"]["camera"]
    assert "distortion" not in json.loads((a / "scenes/scene_000/camera.json").read_text())


@pytest.fixture(scope="module")
def distorted(tmp_path_factory):
    return _walk(tmp_path_factory.mktemp("lens") / "out", LENS, frames=3) / "scenes" / "scene_000"


def _frames(s: Path):
    """(camera.json, [(camera_from_world, labels, depth m)]) read back from a scene's files."""
    cam = json.loads((s / "camera.json").read_text())
    traj = o3d.io.read_pinhole_camera_trajectory(str(s / "trajectory.json"))
    frames = []
    for f, p in enumerate(traj.parameters):
        lab = cv2.imread(str(s / "labels" / f"{f:06d}.png"), cv2.IMREAD_UNCHANGED)
        dep = cv2.imread(str(s / "depth" / f"{f:06d}.png"), cv2.IMREAD_UNCHANGED) / cam["depth_scale"]
        frames.append((np.asarray(p.extrinsic), lab, dep))
    return cam, frames


def _meshes(s: Path) -> dict:
    index = json.loads((s / "meshes" / "instances.json").read_text())["instances"]
    return {e["id"]: o3d.io.read_triangle_mesh(str(s / e["file"])) for e in index}


def _project(X: np.ndarray, extrinsic: np.ndarray, cam: dict, coeffs) -> np.ndarray:
    rvec, _ = cv2.Rodrigues(extrinsic[:3, :3])
    img, _ = cv2.projectPoints(X.reshape(-1, 1, 3), rvec, extrinsic[:3, 3], np.array(cam["opencv"]["K"]),
                               np.array(coeffs, np.float64))
    return img.reshape(-1, 2)


def test_ray_hits_lie_on_the_meshes_and_project_onto_their_pixels(distorted):
    """Every hit the files describe (pixel centre, its undistorted ray, the depth PNG's z) lies on
    the exported mesh of the pixel's instance, and cv2.projectPoints with camera.json's opencv.K and
    distortion and trajectory.json's extrinsic puts it back on that pixel within 0.05 px."""
    cam, frames = _frames(distorted)
    assert cam["distortion"] == LENS
    meshes = _meshes(distorted)
    intr = Intrinsics(cam["width"], cam["height"], cam["fx"], cam["fy"], cam["cx"], cam["cy"])
    d = grid_directions(intr, intr.width, intr.height, Lens(intr, cam["distortion"]))
    rows, cols = np.mgrid[: intr.height, : intr.width]
    on_mesh = near = total = 0
    pinhole_err = 0.0
    for extrinsic, lab, dep in frames:
        hit = lab > 0
        X_cam = d[hit] * dep[hit][:, None]
        world_from_camera = np.linalg.inv(extrinsic)
        X = X_cam @ world_from_camera[:3, :3].T + world_from_camera[:3, 3]
        px = _project(X, extrinsic, cam, cam["distortion"])
        err = np.hypot(px[:, 0] - cols[hit], px[:, 1] - rows[hit])
        near += int((err <= 0.05).sum())
        pinhole_err = max(pinhole_err, float(np.hypot(*(_project(X, extrinsic, cam, [0] * 5) - px).T).max()))
        tol = 0.6 / cam["depth_scale"] * np.linalg.norm(d[hit], axis=1) + 1e-4  # the PNG's rounding along the ray
        for i in np.unique(lab[hit]):
            sel = lab[hit] == i
            rs = o3d.t.geometry.RaycastingScene()
            rs.add_triangles(_local(meshes[int(i)], world_from_camera))
            q = (X[sel] - world_from_camera[:3, 3]).astype(np.float32)
            dist = rs.compute_distance(o3d.core.Tensor(q)).numpy()
            on_mesh += int((dist <= tol[sel]).sum())
        total += int(hit.sum())
    assert total > 10000
    assert near / total >= 0.999, near / total
    assert on_mesh / total >= 0.999, on_mesh / total
    assert pinhole_err > 5.0  # without the coefficients the same points land pixels away: the check can fail


def _local(mesh, world_from_camera) -> o3d.t.geometry.TriangleMesh:
    """The mesh relative to the camera centre, in float32 (Open3D's precision near the origin)."""
    v = (np.asarray(mesh.vertices) - world_from_camera[:3, 3]).astype(np.float32)
    t = o3d.t.geometry.TriangleMesh()
    t.vertex.positions = o3d.core.Tensor(v)
    t.triangle.indices = o3d.core.Tensor(np.asarray(mesh.triangles).astype(np.int32))
    return t


def sample_surface(v: np.ndarray, t: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform by area on the triangles ``t`` of vertices ``v``."""
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    k = rng.choice(len(t), n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n))[:, None], rng.random(n)[:, None]
    return (1 - r1) * a[k] + r1 * (1 - r2) * b[k] + r1 * r2 * c[k]


def test_mesh_points_project_onto_pixels_of_their_instance(distorted):
    """Points sampled on the exported meshes, visible from the camera (an independent raycast of
    the PLY files), projected with cv2.projectPoints and the written coefficients, land on a pixel
    labelled with their instance. A pixel's label is its centre's ray: points are checked where
    that ray, found with cv2.undistortPoints and cast into the PLY files, hits the point's instance
    (not across a label edge within the pixel, nor on a part thinner than a pixel)."""
    cam, frames = _frames(distorted)
    meshes = _meshes(distorted)
    intr = Intrinsics(cam["width"], cam["height"], cam["fx"], cam["fy"], cam["cx"], cam["cy"])
    r_max = np.hypot(*Lens(intr, LENS).directions(intr.width, intr.height)[..., :2].T).max()
    rng = np.random.default_rng(0)
    pts, ids = [], []
    for i, m in meshes.items():
        pts.append(sample_surface(np.asarray(m.vertices), np.asarray(m.triangles), 400, rng))
        ids.append(np.full(400, i))
    pts, ids = np.concatenate(pts), np.concatenate(ids)
    score = {"lens": [0, 0], "pinhole": [0, 0]}
    for extrinsic, lab, _ in frames:
        rs, inst = _scene(meshes, np.linalg.inv(extrinsic))
        Xc = pts @ extrinsic[:3, :3].T + extrinsic[:3, 3]
        front = (Xc[:, 2] > 0.05) & (Xc[:, 2] < cam["max_depth_m"])
        front &= np.hypot(Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2]) < r_max  # inside the field of view
        to_point = (pts - np.linalg.inv(extrinsic)[:3, 3])[front]
        t = rs.cast_rays(o3d.core.Tensor(np.hstack([0 * to_point, to_point]).astype(np.float32)))["t_hit"].numpy()
        seen = np.flatnonzero(front)[t > 1 - 1e-4]  # nothing in front of the point
        for name, coeffs in (("lens", LENS), ("pinhole", [0.0] * 5)):
            px = _project(pts[seen], extrinsic, cam, coeffs)
            c, r = np.floor(px[:, 0] + 0.5), np.floor(px[:, 1] + 0.5)
            inside = (c >= 0) & (r >= 0) & (c < intr.width) & (r < intr.height)
            c, r, want = c[inside].astype(int), r[inside].astype(int), ids[seen][inside]
            xy = cv_undistort(intr, coeffs, c + 0.5, r + 0.5)  # OpenCV's ray through the pixel centre
            d = np.hstack([xy, np.ones((len(c), 1))]) @ np.linalg.inv(extrinsic)[:3, :3].T
            g = rs.cast_rays(o3d.core.Tensor(np.hstack([0 * d, d]).astype(np.float32)))["geometry_ids"].numpy()
            resolved = np.take(inst, g, mode="clip") == want
            score[name][0] += int((lab[r, c][resolved] == want[resolved]).sum())
            score[name][1] += int(resolved.sum())
    good, checked = score["lens"]
    assert checked > 1000
    assert good / checked >= 0.999, (good, checked)
    assert score["pinhole"][0] / score["pinhole"][1] < 0.99, score  # a pinhole reading of the labels fails


def _scene(meshes: dict, world_from_camera: np.ndarray):
    """An independent RaycastingScene of the PLY files around the camera, and geometry id → instance."""
    rs = o3d.t.geometry.RaycastingScene()
    inst = []
    for i, m in meshes.items():
        rs.add_triangles(_local(m, world_from_camera))
        inst.append(i)
    return rs, np.array(inst + [0])


ID_PASS = """
import copy, json, sys
import numpy as np
from mine_o3d.config import parse_config
from mine_o3d.sensors.raycast import Labeller
from mine_o3d.run.work import SceneWork
from tests.helpers import TINY
c = copy.deepcopy(TINY)
c["camera"]["distortion"] = json.loads(sys.argv[1])
c["outputs"] = {"rgb": True}
c["render"] = {"engine": "filament"}  # the wide render remapped through the lens
w = SceneWork.build(parse_config(c), 0)
w.start()
src = Labeller(w.scene, w.lens.source, (w.lens.source.width, w.lens.source.height))
def ious(ray, ids):
    return [float(((ray == i) & (ids == i)).sum() / ((ray == i) | (ids == i)).sum())
            for i in np.unique(ray) if i and (ray == i).sum() > 200]
import cv2
def off_edges(lab, ids):
    # pixels whose remapped id differs from the label, and of those the ones more than a pixel from a label edge
    k = np.ones((3, 3), np.uint8)
    edge = cv2.dilate(lab, k) != cv2.erode(lab, k)
    wrong = lab != ids
    return int(wrong.sum()), int((wrong & ~edge).sum())
source, image, wrong, far = [], [], 0, 0
for f, pose in enumerate(w.traj.world_from_camera):
    ids = w.renderer.render_ids(w.lens.source, pose)
    source += ious(src.cast(pose).instance, ids)  # the wide render against the raycaster, same camera
    lab, through = w.labeller.cast(pose).instance, w.lens.remap_ids(ids)  # through the lens: the labels
    image += ious(lab, through)
    a, b = off_edges(lab.astype(np.uint16), through.astype(np.uint16))
    wrong, far = wrong + a, far + b
    rgb = w.maps(f)["rgb"]
    assert rgb.shape == (96, 128, 3) and 3 < rgb.mean() < 200
import cv2, tempfile
from pathlib import Path
from mine_o3d.run.pipeline import run
c["trajectory"]["frames"] = 2
with tempfile.TemporaryDirectory() as tmp:  # the whole run, in the process whose renderer has the source's size
    run(parse_config(c), Path(tmp) / "o")
    png = cv2.imread(str(Path(tmp) / "o/scenes/scene_000/rgb/000001.png"))
    assert png.shape == (96, 128, 3) and 3 < png.mean() < 200
print(json.dumps({"source": min(source), "n": len(source), "image_mean": float(np.mean(image)),
                  "wrong": wrong, "far": far, "pixels": int(w.traj.world_from_camera.shape[0] * 96 * 128)}))
"""


def test_rgb_through_the_lens_lines_up_with_the_labels():
    """The RGB of a distorted camera is a wide pinhole render remapped through the lens. The ID pass
    of that render matches the raycaster on the same camera (IoU ≥ 0.99 per instance, as for a
    pinhole); remapped through the lens it matches the labels up to the nearest-pixel resampling of
    a source with ≥ 1 pixel per image pixel: edges move by less than a pixel, so every pixel whose id
    differs from its label lies within a pixel of a label edge (all but 0.05 % of the pixels; mean
    IoU ≥ 0.95; thin instances at 128×96 lose more to a half-pixel edge shift, so no per-instance
    bound is set here)."""
    out = subprocess.run([sys.executable, "-c", ID_PASS, json.dumps(LENS)], capture_output=True, text=True, cwd=ROOT,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["n"] >= 10 and res["source"] >= 0.99 and res["image_mean"] >= 0.95, res
    assert res["wrong"] > 0 and res["far"] <= 5e-4 * res["pixels"], res  # resampling shows (nearly) only at edges


def test_the_remap_reads_each_pixel_centre_s_undistorted_point():
    """cv2.remap's maps use OpenCV's integer centres: a source whose value is its own +0.5
    coordinate, remapped bilinearly, gives each image pixel the exact source position of its
    centre's ray (to OpenCV's 1/32-pixel interpolation)."""
    intr = Intrinsics.from_hfov(128, 96, 90)
    lens = Lens(intr, LENS)
    s = lens.source
    d = lens.directions(128, 96)
    ramp_x = np.tile(np.arange(s.width, dtype=np.float32) + 0.5, (s.height, 1))
    ramp_y = np.tile(np.arange(s.height, dtype=np.float32)[:, None] + 0.5, (1, s.width))
    got_x, got_y = lens.remap(ramp_x), lens.remap(ramp_y)
    assert np.abs(got_x - (s.fx * d[..., 0] + s.cx)).max() <= 1 / 32 + 1e-3
    assert np.abs(got_y - (s.fy * d[..., 1] + s.cy)).max() <= 1 / 32 + 1e-3


def test_distortion_is_written_to_camera_json_and_poses_keep_their_meaning(distorted, tmp_path):
    plain = _walk(tmp_path / "pinhole", None, frames=3) / "scenes" / "scene_000"
    cam, pin = (json.loads((s / "camera.json").read_text()) for s in (distorted, plain))
    assert cam["distortion"] == LENS and "distortion" not in pin
    assert cam["K"] == pin["K"] and cam["opencv"] == pin["opencv"] and cam["grid"] == pin["grid"]
    for name in ("groundtruth.txt", "trajectory.json"):  # the same poses (and pinhole part): the lens moves pixels
        assert (distorted / name).read_bytes() == (plain / name).read_bytes()


def test_zero_distortion_config_equals_absent(tmp_path):
    c = tiny_config(1)
    a = parse_config(copy.deepcopy(c))
    c["camera"]["distortion"] = [0, 0, 0, 0, 0]
    assert parse_config(c) == a


def test_mapping_refuses_a_distorted_dataset(distorted):
    from mine_o3d.core.errors import OutputError
    from mine_o3d.mapping.dataset import load_scene

    with pytest.raises(OutputError, match=r"camera\.json: distortion .*camera\.distortion: null"):
        load_scene(distorted.parents[1], "scene_000")


@pytest.mark.slow
def test_two_workers_write_the_same_distorted_dataset(tmp_path):
    """The lens's tables are made in each process from the config alone: helpers write the same bytes,
    here with a coarser grid and supersampling, which go through the lens too."""
    from mine_o3d.run.backends import local

    c = tiny_config(16, fps=2.0)
    c["camera"].update(distortion=LENS, grid=[64, 48], supersample=2)
    cfg = parse_config(c)
    run(cfg, tmp_path / "one", workers=1)
    s = run(cfg, tmp_path / "two", backend=local.create(2, rgb=False, wait_for_helpers=True))
    assert s.processes == 2
    a, b = tree_bytes(tmp_path / "one"), tree_bytes(tmp_path / "two")
    assert a.keys() == b.keys() and [k for k in a if a[k] != b[k]] == []


# in a process of its own: the lens's wide render needs a renderer of its size
LENS_RUNS = """
import json, sys
from pathlib import Path
import pytest
from mine_o3d.run.backends import local
from mine_o3d.config import parse_config
from tests.helpers import Interrupted, run
from tests.test_camera_run import CAMERA, tree_bytes, with_rgb
c = with_rgb(4, CAMERA, jpeg=90)
c["camera"]["distortion"] = json.loads(sys.argv[1])
c["randomise"] = {"cap_lamp_flicker": [0.85, 1.0], "exposure_ev": [-0.3, 0.3]}
cfg, tmp = parse_config(c), Path(sys.argv[2])
run(cfg, tmp / "one")
run(cfg, tmp / "two", backend=local.create(2, rgb=True, wait_for_helpers=True))
with pytest.raises(KeyboardInterrupt):
    run(cfg, tmp / "resumed", backend=Interrupted(2, rgb=True))
run(cfg, tmp / "resumed", resume=True)
ref = tree_bytes(tmp / "one")
print(json.dumps({"files": len(ref), "two": tree_bytes(tmp / "two") == ref,
                  "resumed": tree_bytes(tmp / "resumed") == ref}))
"""


@pytest.mark.slow
def test_distorted_rgb_with_every_effect_is_the_same_bytes_from_two_workers_and_a_resume(tmp_path):
    out = subprocess.run([sys.executable, "-c", LENS_RUNS, json.dumps(LENS), str(tmp_path)], capture_output=True,
                         text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res == {"files": res["files"], "two": True, "resumed": True} and res["files"] > 20, res

"""Optical flow (outputs.flow): against flow worked out by hand on the analytic
scenes and through OpenCV's lens model, read back from KITTI PNG and
Middlebury .flo with readers written here from the formats' descriptions, and
checked by warping the next frame's labels back."""

import struct

import cv2
import numpy as np
import pytest

from mine_o3d.config import parse_config
from mine_o3d.core.types import Intrinsics
from mine_o3d.dataset.records import read_file_list
from mine_o3d.products.flow import forward_flow
from mine_o3d.run.backends import local
from mine_o3d.sensors.lens import Lens
from mine_o3d.sensors.raycast import Labeller, grid_directions

from .helpers import box_scene, looking_along_x, run, tiny_config, wall_scene

INTR = Intrinsics.from_hfov(128, 96, 90.0)  # f = 64 px
LENS = (-0.25, 0.06, 0.002, -0.001, 0.0)


def read_kitti(path):
    """KITTI's flow PNG (devkit readme): 16-bit RGB, u = (R − 2^15) / 64, v = (G − 2^15) / 64, valid = B > 0.
    OpenCV reads the channels as B, G, R."""
    im = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert im.dtype == np.uint16 and im.ndim == 3 and im.shape[2] == 3
    b, g, r = (im[..., k].astype(np.float64) for k in range(3))
    return (r - 2**15) / 64.0, (g - 2**15) / 64.0, b > 0, im


def read_flo(path):
    """Middlebury .flo: float32 202021.25 ('PIEH'), int32 width, int32 height, then width·height (u, v) float32
    pairs row by row, little-endian; |value| > 1e9 is unknown."""
    data = path.read_bytes()
    tag, w, h = struct.unpack("<fii", data[:12])
    assert tag == 202021.25 and data[:4] == b"PIEH" and len(data) == 12 + 8 * w * h
    uv = np.frombuffer(data, "<f4", offset=12).reshape(h, w, 2)
    return uv[..., 0], uv[..., 1], (np.abs(uv) <= 1e9).all(axis=-1)


def flow_of(scene, pose0, pose1, lens=None):
    lab = Labeller(scene, INTR, (INTR.width, INTR.height), max_range=60.0, lens=lens)
    depth = lab.cast(pose0).depth
    rays = grid_directions(INTR, INTR.width, INTR.height, lens)
    return depth, forward_flow(depth, rays[..., 0], rays[..., 1], INTR.matrix, 60.0, lab, pose0, pose1,
                               lens and lens.coeffs, 0)


def by_hand(depth, c1):
    """Where each cell's hit lands seen from a camera at ``c1`` looking along +x (tests/helpers.py): the point
    (X, Y, Z) is at u = cx − f·Y/X, v = cy − f·Z/X, its z-depth X."""
    f, cx, cy = INTR.fx, INTR.cx, INTR.cy
    v, u = np.mgrid[0 : INTR.height, 0 : INTR.width] + 0.5
    x = depth
    y, z = -(u - cx) * x / f, -(v - cy) * x / f
    u1 = cx - f * (y - c1[1]) / (x - c1[0])
    v1 = cy - f * (z - c1[2]) / (x - c1[0])
    return u1 - u, v1 - v, (u1 >= 0) & (u1 < INTR.width) & (v1 >= 0) & (v1 < INTR.height)


def test_flow_of_a_wall_is_the_flow_by_hand():
    c1 = (0.4, 0.3, -0.2)
    depth, (flow, valid) = flow_of(wall_scene(), looking_along_x(), looking_along_x(c1))
    du, dv, inside = by_hand(depth, c1)
    assert (valid == inside).all() and inside.mean() > 0.5
    assert np.abs(flow[..., 0] - du)[valid].max() < 1e-5 and np.abs(flow[..., 1] - dv)[valid].max() < 1e-5
    assert (flow[~valid] == 0).all()


def hidden_by_cube(depth, c1, grow):
    """Whether the segment from ``c1`` to each cell's hit passes through the cube of box_scene grown by ``grow``."""
    lo, hi = np.array([2.75, 0.75, 0.25]) - grow, np.array([3.25, 1.25, 0.75]) + grow
    f, cx, cy = INTR.fx, INTR.cx, INTR.cy
    v, u = np.mgrid[0 : INTR.height, 0 : INTR.width] + 0.5
    p = np.stack([depth, -(u - cx) * depth / f, -(v - cy) * depth / f], -1)
    d = p - np.asarray(c1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - np.asarray(c1)) / d, (hi - np.asarray(c1)) / d
    near = np.nanmax(np.minimum(t0, t1), axis=-1)
    far = np.nanmin(np.maximum(t0, t1), axis=-1)
    return (near < far) & (near < 1 - 1e-6) & (far > 0)


def test_the_cube_hides_the_wall_behind_it_from_the_next_camera():
    c1 = (0.0, -1.0, 0.1)
    depth, (flow, valid) = flow_of(box_scene(), looking_along_x(), looking_along_x(c1))
    du, dv, inside = by_hand(depth, c1)
    surely = hidden_by_cube(depth, c1, 1e-3)
    maybe = hidden_by_cube(depth, c1, -1e-3) ^ surely  # within 1 mm of the cube's outline: either way
    hidden = hidden_by_cube(depth, c1, 0.0)
    assert hidden.sum() > 60  # the test sees a shadow
    assert (valid == (inside & ~hidden))[~maybe].all()
    assert np.abs(flow[..., 0] - du)[valid].max() < 1e-5 and np.abs(flow[..., 1] - dv)[valid].max() < 1e-5


def test_flow_through_the_lens_is_opencvs_projection():
    lens = Lens(INTR, LENS)
    pose0, pose1 = looking_along_x(), looking_along_x((0.5, -0.2, 0.1))
    yaw = cv2.Rodrigues(np.array([0.0, 0.06, 0.0]))[0]  # and the head turns a little
    pose1[:3, :3] = pose1[:3, :3] @ yaw
    depth, (flow, valid) = flow_of(wall_scene(), pose0, pose1, lens)
    rays = lens.directions(INTR.width, INTR.height)
    hits = (pose0[:3, :3] @ (depth[..., None] * rays).reshape(-1, 3).T).T + pose0[:3, 3]
    cam_from_world = np.linalg.inv(pose1)
    uv, _ = cv2.projectPoints(hits, cv2.Rodrigues(cam_from_world[:3, :3])[0], cam_from_world[:3, 3],
                              INTR.opencv_matrix, np.array(LENS))  # OpenCV's integer pixel centres
    uv = uv.reshape(INTR.height, INTR.width, 2)
    v, u = np.mgrid[0 : INTR.height, 0 : INTR.width]
    assert valid.mean() > 0.5
    assert np.abs(flow[..., 0] - (uv[..., 0] - u))[valid].max() < 1e-5
    assert np.abs(flow[..., 1] - (uv[..., 1] - v))[valid].max() < 1e-5


def flow_walk(frames: int, **outputs) -> dict:
    c = tiny_config(frames, fps=2.0)
    c["outputs"] = {"flow": True, **outputs}
    return c


def test_flow_files_read_back_and_agree(tmp_path):
    run(parse_config(flow_walk(4)), tmp_path / "kitti")
    run(parse_config(flow_walk(4, flow_format="flo")), tmp_path / "flo")
    listed = set(read_file_list(tmp_path / "kitti"))
    for f in range(3):
        rel = f"scenes/scene_000/flow/{f:06d}"
        assert f"{rel}.png" in listed
        u, v, valid, raw = read_kitti(tmp_path / f"kitti/{rel}.png")
        assert (raw[~valid] == 0).all() and valid.mean() > 0.4
        fu, fv, fvalid = read_flo(tmp_path / f"flo/{rel}.flo")
        assert np.isfinite(fu).all() and np.isfinite(fv).all()
        assert (valid == fvalid).all()
        assert np.abs(u - fu)[valid].max() <= 1 / 128 + 1e-6 and np.abs(v - fv)[valid].max() <= 1 / 128 + 1e-6
        assert np.abs(fu[valid]).max() > 1  # the walk moves the image
    assert not (tmp_path / "kitti/scenes/scene_000/flow/000003.png").exists()  # the last frame has no next


def warp_rates(out, f):
    """Frame f's valid pixels, warped to frame f + 1 by the flow: the share that lands in a cell of the same
    instance, and that share among the pixels away from label edges (a 3×3 of one instance at f and where
    they land at f + 1)."""
    u, v, valid, _ = read_kitti(out / f"scenes/scene_000/flow/{f:06d}.png")
    a = cv2.imread(str(out / f"scenes/scene_000/labels/{f:06d}.png"), cv2.IMREAD_UNCHANGED)
    b = cv2.imread(str(out / f"scenes/scene_000/labels/{f + 1:06d}.png"), cv2.IMREAD_UNCHANGED)
    h, w = a.shape
    r, c = np.nonzero(valid)
    x = np.clip(np.floor(c + 0.5 + u[r, c]).astype(int), 0, w - 1)  # the cell holding the landing point
    y = np.clip(np.floor(r + 0.5 + v[r, c]).astype(int), 0, h - 1)
    same = b[y, x] == a[r, c]
    pa, pb = np.pad(a, 1, mode="edge"), np.pad(b, 1, mode="edge")
    plain = np.ones(len(r), bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            plain &= (pa[r + dy, c + dx] == a[r, c]) & (pb[y + dy, x + dx] == b[y, x])
    return len(r), same.mean(), same[plain].mean(), plain.mean()


def test_warping_the_next_labels_back_gives_this_frames_labels(tmp_path):
    run(parse_config(flow_walk(5)), tmp_path / "out")
    for f in range(4):
        n, every, plain, share = warp_rates(tmp_path / "out", f)
        assert n > 5000 and share > 0.8
        assert plain >= 0.999  # away from edges the flow lands on the same instance
        assert every >= 0.98  # at edges the landing point may fall in a neighbouring cell


@pytest.mark.slow
def test_culled_unculled_and_two_workers_give_the_same_bytes(tmp_path):
    from .test_scale import tree_bytes

    c = flow_walk(8, amodal=True)
    c["camera"]["max_depth_m"] = 8.0
    c["tunnel"]["cull_segment_m"] = 3.0
    culled = parse_config(c)
    run(culled, tmp_path / "one")
    two = run(culled, tmp_path / "two", backend=local.create(2, rgb=False, wait_for_helpers=True))
    assert two.processes == 2
    c["tunnel"]["cull_segment_m"] = None
    run(parse_config(c), tmp_path / "full")
    a, b, full = (tree_bytes(tmp_path / n) for n in ("one", "two", "full"))
    assert sum("/flow/" in k for k in a) == 7
    assert a.keys() == b.keys() == full.keys()
    assert [k for k in a if a[k] != b[k]] == [] and [k for k in a if a[k] != full[k]] == []

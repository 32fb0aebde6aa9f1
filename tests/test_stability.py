"""Stiff and extreme cases: head motion, centrelines from hell, far from the
origin, camera extremes. Each has a documented behaviour (docs/stability.md)."""

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mine_o3d.config import parse_config
from mine_o3d.core.errors import GeometryError, OutputError
from mine_o3d.core.geometry import Centreline
from mine_o3d.core.types import Intrinsics
from mine_o3d.dataset.writers.images import encode_depth
from mine_o3d.scene.build import build_scene
from mine_o3d.scene.trajectory import HeadNoise, head_angles, oscillator_transition, walk
from mine_o3d.sensors.raycast import Labeller

from .helpers import (
    CENTRELINES,
    HAIRPIN,
    TINY,
    frame_orthonormality_error,
    looking_along_x,
    run,
    tiny_config,
    wall_scene,
)


# ---------------------------------------------------------------- head motion
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    omega_dt=st.floats(1e-3, 1e3),
    zeta=st.floats(0.05, 20.0),
    fps=st.floats(0.1, 240.0),
    std=st.floats(1e-4, 1.5),
)
def test_property_head_process_is_finite_and_bounded(omega_dt, zeta, fps, std):
    dt = 1.0 / fps
    omega = omega_dt / dt
    phi, noise_factor = oscillator_transition(omega, zeta, dt, std)
    assert np.all(np.isfinite(phi)) and np.all(np.isfinite(noise_factor))
    assert np.max(np.abs(np.linalg.eigvals(phi))) <= 1.0 + 1e-12  # stable, never growing
    x = head_angles(HeadNoise(0), 2000, dt, np.array([std]), omega, zeta)
    assert np.all(np.isfinite(x)) and np.abs(x).max() < 8 * std


def test_extreme_head_angles_compose_as_rotations(tiny_dict):
    tiny_dict["trajectory"]["head"] = {
        "yaw_deg": 60, "pitch_deg": 85, "roll_deg": 80, "natural_frequency_hz": 50, "damping": 0.05,
    }
    cfg = parse_config(tiny_dict)
    scene = build_scene(cfg)
    traj = walk(cfg.trajectory, scene.samples, scene.profile, HeadNoise(0))
    r = traj.world_from_camera[:, :3, :3]
    assert np.abs(r @ r.transpose(0, 2, 1) - np.eye(3)).max() < 1e-12
    assert np.allclose(np.linalg.det(r), 1.0)


# ---------------------------------------------------------------- centrelines
@pytest.mark.parametrize("name", list(CENTRELINES))
def test_centrelines_from_hell_sample_cleanly(name):
    c = Centreline(np.array(CENTRELINES[name], dtype=np.float64))
    s = c.sample(0.25 if name != "ten_km" else 1.0)
    assert np.all(np.isfinite(s.position)) and np.all(np.isfinite(s.normal))
    assert np.abs(np.linalg.norm(s.tangent, axis=1) - 1).max() < 1e-12
    assert frame_orthonormality_error(s) < 1e-9
    assert np.min(np.sum(s.normal[1:] * s.normal[:-1], axis=1)) > 0.9  # no flips
    step = np.diff(s.s)
    assert np.allclose(step, step[0])
    if name == "collinear":
        assert np.allclose(s.normal, s.normal[0], atol=1e-12)


def test_hairpin_tighter_than_the_profile_names_control_point_and_limit(tiny_dict):
    tiny_dict["tunnel"]["centreline"] = HAIRPIN
    message = r"tunnel\.centreline\[\d\]: the bend .* radius \d+\.\d+ m, tighter than this profile allows \(≥"
    with pytest.raises(GeometryError, match=message):
        build_scene(parse_config(tiny_dict))


def test_exact_reversal_is_a_clear_error():
    with pytest.raises(GeometryError, match=r"tunnel\.centreline\[1\]: .*turns back on itself"):
        Centreline(np.array([[0.0, 0, 0], [10, 0, 0], [0, 0, 0]])).sample(0.25)


# ---------------------------------------------------------------- far from origin
def test_far_from_origin_dataset_labels_identically(tiny_dataset, tmp_path):
    # TINY moved 7000 km away labels and measures depth as TINY at the origin does
    shift = np.array([3e5, 7e6, 1.2e3])
    far = tiny_config(TINY["trajectory"]["frames"])
    far["tunnel"]["centreline"] = [list(np.array(p, dtype=float) + shift) for p in TINY["tunnel"]["centreline"]]
    run(parse_config(far), tmp_path / "far")
    a, b = tiny_dataset / "scenes/scene_000", tmp_path / "far/scenes/scene_000"

    def read(path):
        return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)

    for f in range(TINY["trajectory"]["frames"]):
        np.testing.assert_array_equal(read(a / f"labels/{f:06d}.png"), read(b / f"labels/{f:06d}.png"))
        da, db = read(a / f"depth/{f:06d}.png").astype(int), read(b / f"depth/{f:06d}.png").astype(int)
        assert np.abs(da - db).max() <= 1  # 1 mm: one step of depth_scale 1000
    ta, tb = np.loadtxt(a / "groundtruth.txt"), np.loadtxt(b / "groundtruth.txt")
    np.testing.assert_allclose(tb[:, 1:4] - shift, ta[:, 1:4], atol=1e-6)
    np.testing.assert_allclose(tb[:, 4:], ta[:, 4:], atol=1e-8)


# ---------------------------------------------------------------- camera extremes
@pytest.mark.parametrize("hfov", [5.0, 90.0, 170.0])
@pytest.mark.parametrize("grid", [(1, 1), (3, 2), (64, 48)])
def test_fov_and_grid_extremes(hfov, grid):
    intr = Intrinsics.from_hfov(64, 48, hfov)
    lab = Labeller(wall_scene(), intr, grid).cast(looking_along_x())
    assert lab.instance.shape == (grid[1], grid[0])
    assert np.all(lab.instance == 4)
    np.testing.assert_allclose(lab.depth, 5.0, atol=1e-5)


def test_large_grid_is_cast_in_bands():
    intr = Intrinsics.from_hfov(64, 48, 90.0)
    lab = Labeller(wall_scene(), intr, (2048, 1024))
    assert lab.band_rows < 1024
    out = lab.cast(looking_along_x())
    assert out.instance.shape == (1024, 2048) and np.all(out.instance == 4)
    assert np.all(np.isfinite(out.depth))


def test_camera_one_centimetre_from_a_wall():
    intr = Intrinsics.from_hfov(32, 24, 90.0)
    lab = Labeller(wall_scene(), intr, (32, 24)).cast(looking_along_x((4.99, 0, 0)))
    np.testing.assert_allclose(lab.depth, 0.01, atol=1e-5)
    assert np.all(encode_depth(lab.depth, 1000, 60) == 10)


def test_grazing_rays_along_a_wall_stay_finite():
    intr = Intrinsics.from_hfov(64, 48, 120.0)
    # camera on the wall's side face plane (y = 200), looking along +x
    lab = Labeller(wall_scene(), intr, (64, 48)).cast(looking_along_x((0, 200, 0)))
    hit = lab.instance > 0
    assert not np.isnan(lab.depth).any()
    assert np.all(np.isfinite(lab.depth[hit])) and np.all(np.isinf(lab.depth[~hit]))


def test_depth_beyond_range_is_zero_never_wrapped():
    d = np.array([[0.5, 65.0, 70.0, np.inf]], dtype=np.float32)
    q = encode_depth(d, 1000, 60.0)
    assert q.tolist() == [[500, 0, 0, 0]]
    with pytest.raises(OutputError, match="does not fit uint16"):
        encode_depth(np.array([[70.0]], np.float32), 1000, 100.0)

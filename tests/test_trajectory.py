"""The walking head: poses that stay inside the tunnel and look ahead, and a
head-motion process that is stable at every setting."""

import json

import numpy as np
import pytest

from mine_o3d.config import parse_config
from mine_o3d.core.errors import ConfigError
from mine_o3d.core.seeds import STREAM_TRAJECTORY
from mine_o3d.scene.build import build_scene
from mine_o3d.scene.trajectory import HeadNoise, head_angles, oscillator_transition, walk

from .helpers import run, tiny_config


def test_walk_is_deterministic_finite_and_inside(tiny_dict):
    cfg = parse_config(tiny_dict)
    scene = build_scene(cfg)
    a = walk(cfg.trajectory, scene.samples, scene.profile, HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY))
    b = walk(cfg.trajectory, scene.samples, scene.profile, HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY))
    np.testing.assert_array_equal(a.world_from_camera, b.world_from_camera)
    assert np.all(np.isfinite(a.world_from_camera))
    r = a.world_from_camera[:, :3, :3]
    np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.tile(np.eye(3), (len(r), 1, 1)), atol=1e-12)
    local = scene.samples.to_local(a.world_from_camera[:, :3, 3])
    assert np.allclose(local[:, 2], cfg.trajectory.eye_height, atol=0.05)
    assert np.all(scene.profile.contains(local[:, 1], local[:, 2], margin=0.05))
    # looking roughly forward: optical axis within 30° of the tangent
    _, t, _, _ = scene.samples.frame_at(a.stations)
    assert np.all(np.sum(r[:, :, 2] * t, axis=1) > np.cos(np.radians(30)))


def test_walking_past_the_end_is_a_config_error(tiny_dict):
    """Both the walk and, before it makes the rock and the equipment, the scene build say so."""
    cfg = parse_config(tiny_dict)
    scene = build_scene(cfg)
    too_many = r"trajectory\.frames: 1000 frames .* use at most \d+ frames"
    with pytest.raises(ConfigError, match=too_many):
        walk(cfg.trajectory, scene.samples, scene.profile, HeadNoise(0), frames=1000)
    tiny_dict["trajectory"]["frames"] = 1000
    with pytest.raises(ConfigError, match=too_many):
        build_scene(parse_config(tiny_dict))


@pytest.mark.parametrize("omega_dt,zeta", [(1e-3, 0.05), (1.0, 0.8), (1e3, 0.05), (1e3, 20.0), (10.0, 20.0)])
def test_head_process_stable_and_matches_stationary_variance(omega_dt, zeta):
    dt = 0.1
    omega = omega_dt / dt
    std = 0.05
    phi, noise_factor = oscillator_transition(omega, zeta, dt, std)
    assert np.all(np.isfinite(phi)) and np.all(np.isfinite(noise_factor))
    x = head_angles(HeadNoise(1), 40000, dt, np.array([std]), omega, zeta)[:, 0]
    assert np.all(np.isfinite(x)) and np.abs(x).max() < 10 * std
    if omega_dt >= 0.5:  # slow processes need far longer runs to average
        assert np.var(x) == pytest.approx(std**2, rel=0.1)


def test_a_longer_walk_extends_a_shorter_one(tiny_dict):
    """Pose i depends on the config, the seed and i only: every prefix of a walk is the shorter walk, across
    noise blocks, and an angle set to 0 (it draws nothing) leaves the others as they were."""
    tiny_dict["trajectory"].update(fps=100.0, speed_mps=1.0)  # 600 frames: three noise blocks
    cfg = parse_config(tiny_dict)
    scene = build_scene(cfg)
    long = walk(cfg.trajectory, scene.samples, scene.profile, HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY), frames=600)
    for n in (1, 2, 255, 256, 257, 513):
        short = walk(cfg.trajectory, scene.samples, scene.profile, HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY), frames=n)
        assert np.array_equal(short.world_from_camera, long.world_from_camera[:n])
        assert np.array_equal(short.times, long.times[:n]) and np.array_equal(short.stations, long.stations[:n])
    noise = HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY)
    std, omega, zeta = np.radians([1.0, 2.0, 3.0]), 2 * np.pi * 1.5, 0.6
    both = head_angles(noise, 300, 0.01, std, omega, zeta)
    no_yaw = head_angles(noise, 300, 0.01, std * [0, 1, 1], omega, zeta)
    assert np.array_equal(no_yaw[:, 1:], both[:, 1:]) and not no_yaw[:, 0].any()


def test_frames_of_a_short_run_are_those_of_a_longer_one(tiny_dataset, tmp_path):
    """Frames 0 and 1 of a 2-frame run are byte for byte frames 0 and 1 of TINY's 6-frame run (labels, depth,
    classes, panoptic, poses, COCO), so a dataset can be grown, resumed or split by frames."""
    run(parse_config(tiny_config(2)), tmp_path / "two")
    two, six = tmp_path / "two", tiny_dataset
    per_frame = sorted(p.relative_to(two) for p in two.rglob("*.png"))
    assert len(per_frame) == 8  # labels, classes, depth, panoptic × 2 frames
    assert [p for p in per_frame if (two / p).read_bytes() != (six / p).read_bytes()] == []
    for name in ("groundtruth.txt", "depth.txt"):  # TUM: two header lines, then one line per frame
        a = (two / "scenes/scene_000" / name).read_text().splitlines()
        b = (six / "scenes/scene_000" / name).read_text().splitlines()
        assert len(a) == 4 and a == b[:4]
    coco_a, coco_b = (json.loads((d / "annotations/instances.json").read_text()) for d in (two, six))
    ids = {im["id"] for im in coco_a["images"]}
    assert coco_a["images"] == coco_b["images"][:2]
    assert coco_a["annotations"] == [a for a in coco_b["annotations"] if a["image_id"] in ids]


def _straight_walk(head: dict, velocities: bool):
    c = {"version": 1, "seed": 5, "tunnel": {"centreline": [[0, 0, 0], [40, 0, 0]]},
         "trajectory": {"frames": 20, "fps": 4.0, "speed_mps": 1.3, "start_station": 1.0, "head": head}}
    cfg = parse_config(c)
    scene = build_scene(cfg)
    return cfg.trajectory, walk(cfg.trajectory, scene.samples, scene.profile, HeadNoise(5, 0, STREAM_TRAJECTORY),
                                velocities=velocities)


def test_walk_velocities_are_the_derivatives_of_the_walk():
    from mine_o3d.scene.trajectory import head_states

    still = {"yaw_deg": 0, "pitch_deg": 0, "roll_deg": 0}
    tr, a = _straight_walk(still, True)
    t = a.times
    f = tr.step.frequency_hz
    bob = -tr.step.bob_vertical_m * 2 * np.pi * f * np.sin(2 * np.pi * f * t)
    sway = tr.step.bob_lateral_m * np.pi * f * np.cos(np.pi * f * t)
    np.testing.assert_allclose(a.velocity, np.stack([np.full_like(t, 1.3), sway, bob], 1), atol=1e-4)
    np.testing.assert_allclose(a.angular_velocity, 0.0, atol=1e-9)
    # yaw only: the camera turns about its y axis (down) at minus the yaw rate (positive yaw turns left)
    tr, b = _straight_walk({"yaw_deg": 6, "pitch_deg": 0, "roll_deg": 0}, True)
    h = tr.head
    states = head_states(HeadNoise(5, 0, STREAM_TRAJECTORY), 20, 0.25, np.radians([6.0, 0, 0]),
                         2 * np.pi * h.natural_frequency_hz, h.damping)
    np.testing.assert_allclose(b.angular_velocity[:, 1], -states[:, 0, 1], rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(b.angular_velocity[:, [0, 2]], 0.0, atol=1e-7)
    _, c = _straight_walk({"yaw_deg": 6, "pitch_deg": 0, "roll_deg": 0}, False)
    assert c.velocity is None and np.array_equal(b.world_from_camera, c.world_from_camera)  # poses as before

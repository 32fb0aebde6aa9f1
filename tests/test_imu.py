"""The IMU (``imu:``): integrating its clean readings from the true initial state gives back the walk, its
noise has the densities and random walks of its Kalibr file, and a config without it writes what it wrote
before the key existed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from mine_o3d.config import parse_config
from mine_o3d.core.geometry import quat_from_matrix
from mine_o3d.dataset.reader import read_json
from mine_o3d.dataset.records import read_file_list
from mine_o3d.mapping.poses import read_tum

from .helpers import run, tiny_config

G = np.array([0.0, 0.0, -9.81])
ROOT = Path(__file__).resolve().parents[1]
FPS, SECONDS = 20.0, 10.0


def _imu_walk(tmp_path_factory, imu: dict, frames: int = int(SECONDS * FPS) + 1):
    cfg = tiny_config(frames, fps=FPS)
    cfg["imu"] = imu
    cfg["outputs"] = {"labels": True, "depth": False, "coco": False, "panoptic": False, "meshes": False}
    out = tmp_path_factory.mktemp("imu") / "out"
    run(parse_config(cfg, "tiny"), out)
    return out / "scenes" / "scene_000"


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return _imu_walk(tmp_path_factory, {})


def read_imu_csv(path):
    lines = path.read_text(encoding="ascii").splitlines()
    return lines[0].split(","), np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


def _quat_mul(a, b):  # Hamilton product, (w, x, y, z)
    return np.concatenate([[a[0] * b[0] - a[1:] @ b[1:]], a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])])


def _matrix(q):  # (w, x, y, z) → rotation
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def midpoints(x):
    """``x`` at the times between samples (k + ½): 4-point Lagrange (cubic) interpolation, one-sided at the ends."""
    m = np.empty((len(x) - 1,) + x.shape[1:])
    m[1:-1] = (-x[:-3] + 9 * x[1:-2] + 9 * x[2:-1] - x[3:]) / 16
    m[0] = (5 * x[0] + 15 * x[1] - 5 * x[2] + x[3]) / 16
    m[-1] = (5 * x[-1] + 15 * x[-2] - 5 * x[-3] + x[-4]) / 16
    return m


def integrate_rk4(accel, gyro, dt, q, v, p):
    """Strapdown integration at the IMU rate: classical RK4 with step Δt on the state (q, v, p), q' = ½ q ⊗ (0, ω),
    v' = R(q) f + g, p' = v; the midpoint stages read the readings interpolated by :func:`midpoints`.
    Returns the position at every sample."""

    def f(state, a, w):
        q, v, _ = state
        return 0.5 * _quat_mul(q, np.concatenate([[0.0], w])), _matrix(q) @ a + G, v

    out, state = [p.copy()], (q, v, p)
    a_mid, w_mid = midpoints(accel), midpoints(gyro)
    for k in range(len(accel) - 1):
        k1 = f(state, accel[k], gyro[k])
        k2 = f(tuple(s + dt / 2 * d for s, d in zip(state, k1)), a_mid[k], w_mid[k])
        k3 = f(tuple(s + dt / 2 * d for s, d in zip(state, k2)), a_mid[k], w_mid[k])
        k4 = f(tuple(s + dt * d for s, d in zip(state, k3)), accel[k + 1], gyro[k + 1])
        state = tuple(s + dt / 6 * (a + 2 * b + 2 * c + d) for s, a, b, c, d in zip(state, k1, k2, k3, k4))
        state = (state[0] / np.linalg.norm(state[0]), state[1], state[2])
        out.append(state[2].copy())
    return np.array(out)


def test_integrating_clean_readings_gives_back_the_walk(scene):
    """10 s at 200 Hz, RK4 from imu.json's initial state: every frame position of groundtruth.txt within 1 mm
    (0.30 mm measured)."""
    names, rows = read_imu_csv(scene / "imu.csv")
    rec = read_json(scene / "imu.json")
    assert rec["samples"] == len(rows) == int(SECONDS * 200) + 1 and names == rec["columns"]
    t, accel, gyro = rows[:, 0], rows[:, 1:4], rows[:, 4:7]
    init = rec["initial_state"]
    qx, qy, qz, qw = init["quaternion_xyzw"]
    pos = integrate_rk4(accel, gyro, 1 / 200, np.array([qw, qx, qy, qz]), np.array(init["velocity_world_mps"]),
                        np.array(init["world_from_imu"])[:3, 3])
    times, poses = read_tum(scene / "groundtruth.txt")
    assert times[-1] == pytest.approx(SECONDS)
    at = np.searchsorted(t, times - 1e-9)
    assert np.allclose(t[at], times, atol=1e-9)
    err = np.linalg.norm(pos[at] - poses[:, :3, 3], axis=1)  # identity mount: the IMU is at the camera
    assert err.max() < 1e-3, err.max()
    assert err.max() > 0  # the files are rounded: exact agreement would mean the comparison is empty


HELMET_IMU = np.array([[0.0, -1.0, 0.0, 0.03], [0.0, 0.0, -1.0, -0.12], [1.0, 0.0, 0.0, -0.05], [0, 0, 0, 1.0]])


@pytest.mark.parametrize("mount", [np.eye(4), HELMET_IMU], ids=["at-the-camera", "helmet"])
def test_the_mapping_walk_integrates_too(mount):
    """trajectories/mapping.yaml's IMU (clean readings at 200 Hz) over its first 10 s, from the library, at the
    camera and on a helmet mount (rotated, 13 cm off: the lever arm's ω × (ω × t) + α × t): the IMU's
    positions within 1 mm of groundtruth's poses moved by the mount (0.65 and 0.62 mm measured)."""
    from mine_o3d.config import load_config
    from mine_o3d.core.seeds import STREAM_TRAJECTORY
    from mine_o3d.scene.motion import motion
    from mine_o3d.scene.trajectory import HeadNoise
    from mine_o3d.scene.variation import build_variation
    from mine_o3d.sensors.imu import clean_readings, imu_times

    cfg = load_config(ROOT / "trajectories" / "mapping.yaml")
    assert cfg.imu is not None and cfg.imu.rate_hz == 200
    var = build_variation(cfg)
    t = imu_times(cfg.imu.rate_hz, SECONDS)
    mo = motion(cfg.trajectory, var.scene.samples, HeadNoise(cfg.seed, 0, STREAM_TRAJECTORY), t)
    accel, gyro = clean_readings(mo, mount)
    start = mo.world_from_camera[0] @ mount
    qx, qy, qz, qw = quat_from_matrix(start[:3, :3])
    v0 = mo.velocity[0] + mo.world_from_camera[0, :3, :3] @ np.cross(mo.angular_velocity[0], mount[:3, 3])
    pos = integrate_rk4(accel, gyro, 1 / 200, np.array([qw, qx, qy, qz]), v0, start[:3, 3])
    frames = var.walk.times <= SECONDS + 1e-9
    truth = (var.walk.world_from_camera[frames] @ mount)[:, :3, 3]
    err = np.linalg.norm(pos[::10] - truth, axis=1)  # 20 fps: every 10th sample
    assert err.max() < 1e-3, err.max()


def test_noise_matches_the_kalibr_file(scene):
    """White noise (overlapping Allan deviation at τ = Δt, on measured − clean − bias) and bias random walk (the
    bias increments) within 10 % of imu.yaml's densities."""
    kal = yaml.safe_load((scene / "imu.yaml").read_text(encoding="ascii"))
    assert set(kal) == {"accelerometer_noise_density", "accelerometer_random_walk", "gyroscope_noise_density",
                        "gyroscope_random_walk", "rostopic", "update_rate"}
    _, rows = read_imu_csv(scene / "imu.csv")
    dt = 1 / kal["update_rate"]
    for sensor, clean, meas, bias in (("accelerometer", 1, 7, 13), ("gyroscope", 4, 10, 16)):
        white = rows[:, meas:meas + 3] - rows[:, clean:clean + 3] - rows[:, bias:bias + 3]
        allan = np.sqrt(0.5 * np.mean(np.diff(white, axis=0) ** 2, axis=0))  # cluster of one sample
        assert np.allclose(allan * np.sqrt(dt), kal[f"{sensor}_noise_density"], rtol=0.1), (sensor, allan)
        total = rows[:, meas:meas + 3] - rows[:, clean:clean + 3]
        assert np.allclose(np.std(total, axis=0) * np.sqrt(dt), kal[f"{sensor}_noise_density"], rtol=0.1)
        steps = np.diff(rows[:, bias:bias + 3], axis=0)
        assert np.all(rows[0, bias:bias + 3] == 0)
        assert np.allclose(np.std(steps, axis=0) / np.sqrt(dt), kal[f"{sensor}_random_walk"], rtol=0.1)


def test_at_rest_the_accelerometer_reads_gravity_upwards(tmp_path_factory):
    """Standing still in a level drive with a level head and a rotated, offset mount: the accelerometer reads
    9.81 m/s² along the IMU's z (up), the gyroscope nothing."""
    mount = np.eye(4)
    mount[:3, :3] = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]  # IMU x forward, y left, z up
    mount[:3, 3] = [0.0, -0.1, 0.05]
    cfg = tiny_config(3, fps=FPS, speed_mps=0.0, head={"yaw_deg": 0, "pitch_deg": 0, "roll_deg": 0},
                      step={"bob_vertical_m": 0.0, "bob_lateral_m": 0.0})
    cfg["tunnel"]["centreline"] = [[0, 0, 0], [20, 0, 0], [40, 0, 0]]
    cfg["imu"] = {"extrinsic": mount.tolist(), "accelerometer_noise_density": 0.0, "accelerometer_random_walk": 0.0}
    cfg["outputs"] = {"labels": True, "depth": False, "coco": False, "panoptic": False, "meshes": False}
    out = tmp_path_factory.mktemp("rest") / "out"
    run(parse_config(cfg, "tiny"), out)
    _, rows = read_imu_csv(out / "scenes/scene_000/imu.csv")
    assert len(rows) == 21  # 0.1 s at 200 Hz, both ends
    assert np.allclose(rows[:, 1:4], [0.0, 0.0, 9.81], atol=1e-9)  # the IMU's z is up
    assert np.allclose(rows[:, 4:7], 0.0, atol=1e-12)
    assert np.array_equal(rows[:, 7:10], rows[:, 1:4])  # no accelerometer noise asked for
    assert not np.array_equal(rows[:, 10:13], rows[:, 4:7])


def test_without_imu_nothing_changes(tmp_path_factory, scene):
    """The same walk without imu: exactly the other files, each with the same bytes, and no imu key."""
    plain = _imu_walk(tmp_path_factory, None)
    with_imu, without = (json.loads((s.parents[1] / "dataset.json").read_text()) for s in (scene, plain))
    assert "imu" not in without["config"] and with_imu["config"]["imu"]["rate_hz"] == 200.0
    listed = {d: read_file_list(d) for d in (scene.parents[1], plain.parents[1])}
    others = [f for f in listed[scene.parents[1]] if not f.split("/")[-1].startswith("imu.")]
    assert others == list(listed[plain.parents[1]]) and len(listed[scene.parents[1]]) == len(others) + 3
    for f in others:
        assert (scene.parents[1] / f).read_bytes() == (plain.parents[1] / f).read_bytes(), f

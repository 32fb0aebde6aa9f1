"""The IMU (the config's ``imu:``): ``imu.csv`` (time, clean and measured readings, biases), ``imu.yaml``
(Kalibr's IMU file) and ``imu.json`` (the mount, the frame, the columns and the initial state).

The IMU has a clock of its own (``imu.rate_hz`` from t = 0 to the last frame's time), so its files belong to
the scene, not to a frame: they are written once per variation from the walk's exact derivatives
(mine_o3d/scene/motion.py, mine_o3d/sensors/imu.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config.imu import camera_from_imu
from ..core.geometry import quat_from_matrix
from ..dataset.writers.files import write_json
from .base import Product

CSV_COLUMNS = ("t_s", "accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z",
               "accel_meas_x", "accel_meas_y", "accel_meas_z", "gyro_meas_x", "gyro_meas_y", "gyro_meas_z",
               "accel_bias_x", "accel_bias_y", "accel_bias_z", "gyro_bias_x", "gyro_bias_y", "gyro_bias_z")


CHUNK = 100_000  # samples computed and written at a time


def write_imu_csv(path: Path, samples) -> None:
    """imu.csv: a header of column names, then one row per sample (time 9 decimals, readings 12 significant
    digits)."""
    cols = np.hstack([samples.accel, samples.gyro, samples.accel_measured, samples.gyro_measured,
                      samples.accel_bias, samples.gyro_bias])
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write(",".join(CSV_COLUMNS) + "\n")
        for a in range(0, len(cols), CHUNK):
            rows = [f"{t:.9f}," + ",".join(f"{v:.12g}" for v in r)
                    for t, r in zip(samples.times[a:a + CHUNK], cols[a:a + CHUNK])]
            fh.write("\n".join(rows) + "\n")


def kalibr_yaml(ic) -> str:
    """imu.yaml in Kalibr's IMU format (the four noise keys, rostopic, update_rate)."""
    return "\n".join([
        "# mine_o3d IMU, Kalibr's IMU format (continuous-time noise densities and bias random walks)",
        "#Accelerometers",
        f"accelerometer_noise_density: {ic.accelerometer_noise_density!r}   "
        "#Noise density (continuous-time), m/s^2/sqrt(Hz)",
        f"accelerometer_random_walk: {ic.accelerometer_random_walk!r}   #Bias random walk, m/s^3/sqrt(Hz)",
        "#Gyroscopes",
        f"gyroscope_noise_density: {ic.gyroscope_noise_density!r}   #Noise density (continuous-time), rad/s/sqrt(Hz)",
        f"gyroscope_random_walk: {ic.gyroscope_random_walk!r}   #Bias random walk, rad/s^2/sqrt(Hz)",
        f"rostopic: {ic.rostopic}   #the IMU ROS topic",
        f"update_rate: {float(ic.rate_hz)!r}   #Hz (for discretization of the values above)",
    ]) + "\n"


def imu_record(ic, mount: np.ndarray, n: int, world_from_imu0: np.ndarray, velocity0: np.ndarray) -> dict:
    """imu.json: what the IMU files hold, and the true state at t = 0 to integrate from."""
    q = quat_from_matrix(world_from_imu0[:3, :3])
    return {
        "rate_hz": float(ic.rate_hz), "samples": n, "camera_from_imu": mount.tolist(), "rostopic": ic.rostopic,
        "frame": "IMU frame = camera_from_imu applied to the camera's optical frame (identity: x right, y down, "
                 "z forward); world_from_imu = world_from_camera · camera_from_imu",
        "gravity_world_mps2": [0.0, 0.0, -9.81],
        "columns": list(CSV_COLUMNS),
        "units": "t_s seconds of walking time (the clock of groundtruth.txt); accel_* specific force in m/s² "
                 "(gravity included: 9.81 upwards at rest); gyro_* angular velocity in rad/s; all in the IMU frame",
        "noise": {k: getattr(ic, k) for k in ("accelerometer_noise_density", "accelerometer_random_walk",
                                              "gyroscope_noise_density", "gyroscope_random_walk")},
        "noise_model": "Kalibr: meas = clean + bias + white; white ~ N(0, density² · rate); bias starts at 0, "
                       "b[k+1] = b[k] + random_walk · sqrt(1 / rate) · N(0, 1)",
        "initial_state": {"world_from_imu": world_from_imu0.tolist(), "quaternion_xyzw": q.tolist(),
                          "velocity_world_mps": velocity0.tolist()},
        "motion": "the walk's closed form differentiated exactly; between frames the head angles are a C3 quintic "
                  "spline and the centreline cubic Hermite (mine_o3d/scene/motion.py)",
    }


class Imu(Product):
    name = "imu"
    key = "imu"
    doc = "`scenes/<s>/imu.csv` clean and measured accelerometer and gyroscope, biases; `imu.yaml` (Kalibr), `imu.json`"
    order = 65

    @classmethod
    def enabled(cls, cfg) -> bool:
        return cfg.imu is not None

    def scene_files(self, tmp: Path, variation) -> list[str]:
        from ..core.seeds import STREAM_IMU, STREAM_TRAJECTORY, rng_for
        from ..scene.motion import motion
        from ..scene.trajectory import HeadNoise
        from ..sensors.imu import clean_readings, imu_times, noisy_readings

        ic, mount = self.cfg.imu, camera_from_imu(self.cfg.imu)
        times = imu_times(ic.rate_hz, float(variation.walk.times[-1]))
        noise = HeadNoise(self.cfg.seed, variation.index, STREAM_TRAJECTORY)
        accel, gyro = np.empty((len(times), 3)), np.empty((len(times), 3))
        for a in range(0, len(times), CHUNK):
            mo = motion(self.cfg.trajectory, variation.scene.samples, noise, times[a:a + CHUNK])
            accel[a:a + CHUNK], gyro[a:a + CHUNK] = clean_readings(mo, mount)
            if a == 0:
                pose0 = mo.world_from_camera[0] @ mount
                v0 = mo.velocity[0] + mo.world_from_camera[0, :3, :3] @ np.cross(mo.angular_velocity[0], mount[:3, 3])
        samples = noisy_readings(times, accel, gyro, ic, rng_for(self.cfg.seed, variation.index, STREAM_IMU))
        s = self.info.scene_dir()
        sdir = Path(tmp) / s
        write_imu_csv(sdir / "imu.csv", samples)
        (sdir / "imu.yaml").write_text(kalibr_yaml(ic), encoding="ascii")
        write_json(sdir / "imu.json", imu_record(ic, mount, len(times), pose0, v0), indent=2)
        return [f"{s}/imu.csv", f"{s}/imu.yaml", f"{s}/imu.json"]


PRODUCT = Imu

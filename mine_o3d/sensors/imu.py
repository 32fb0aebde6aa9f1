"""An IMU on the head: what its accelerometer and gyroscope read, clean and with the noise of Kalibr's
IMU noise model.

Clean readings, in the IMU frame (``world_from_imu = world_from_camera · camera_from_imu``), from the
walk's exact derivatives (mine_o3d/scene/motion.py):

* specific force ``f = R_imuᵀ (a_imu − g)``, m/s², with ``g = (0, 0, −9.81)`` in the world frame (+z up)
  and ``a_imu = a_camera + R̈_camera · t`` the acceleration of the IMU's own origin (``t`` the mount's
  translation): at rest the accelerometer reads 9.81 m/s² upwards;
* angular velocity ``ω_imu = R_mountᵀ ω_camera``, rad/s.

Noise (Kalibr's wiki, "IMU Noise Model"): each axis of each sensor reads ``clean + b + n``, with white noise
``n ~ N(0, σ²/Δt)`` (σ the noise density) and a bias that starts at 0 and walks, ``b_k+1 = b_k + σ_b·√Δt·w``
(σ_b the random walk, ``w ~ N(0, 1)``), Δt = 1 / rate. The draws come from the scene's IMU stream
``(variation, STREAM_IMU)`` (mine_o3d/core/seeds.py) in one fixed order: accelerometer white noise,
gyroscope white noise, accelerometer bias steps, gyroscope bias steps, each (samples, 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.geometry import readonly

GRAVITY_MPS2 = 9.81
GRAVITY_WORLD = readonly([0.0, 0.0, -GRAVITY_MPS2])  # m/s², world frame (+z up)


@dataclass(frozen=True)
class ImuSamples:
    """(m,) times, s; (m, 3) each: clean and measured specific force (m/s²) and angular velocity (rad/s) in the
    IMU frame, and the accelerometer and gyroscope biases (m/s², rad/s) in the measurements."""

    times: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    accel_measured: np.ndarray
    gyro_measured: np.ndarray
    accel_bias: np.ndarray
    gyro_bias: np.ndarray


def imu_times(rate_hz: float, duration_s: float) -> np.ndarray:
    """Sample times k / rate from 0 to ``duration_s`` (the last frame's time) inclusive."""
    n = int(np.floor(duration_s * rate_hz + 1e-9)) + 1
    return np.arange(n) / rate_hz


def clean_readings(motion, camera_from_imu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m, 3) specific force and (m, 3) angular velocity in the IMU frame, from a mine_o3d.scene.motion.Motion."""
    r = motion.world_from_camera[:, :3, :3]
    rm, t = camera_from_imu[:3, :3], camera_from_imu[:3, 3]
    w, al = motion.angular_velocity, motion.angular_acceleration
    # R̈ t = R ([α]× + [ω]×²) t = R (α × t + ω × (ω × t)), in the camera frame
    lever = np.cross(al, t) + np.cross(w, np.cross(w, t))
    a_imu = motion.acceleration + np.einsum("nij,nj->ni", r, lever)
    r_imu = r @ rm
    force = np.einsum("nji,nj->ni", r_imu, a_imu - GRAVITY_WORLD)
    return force, w @ rm


def noisy_readings(times: np.ndarray, accel: np.ndarray, gyro: np.ndarray, ic, rng: np.random.Generator
                   ) -> ImuSamples:
    """The readings with white noise and random-walk biases of config ``ic`` (mine_o3d.config.imu.ImuConfig)."""
    m, dt = len(times), 1.0 / ic.rate_hz
    white_a = rng.standard_normal((m, 3)) * (ic.accelerometer_noise_density / np.sqrt(dt))
    white_g = rng.standard_normal((m, 3)) * (ic.gyroscope_noise_density / np.sqrt(dt))
    steps_a = rng.standard_normal((m, 3)) * (ic.accelerometer_random_walk * np.sqrt(dt))
    steps_g = rng.standard_normal((m, 3)) * (ic.gyroscope_random_walk * np.sqrt(dt))
    bias_a = np.cumsum(steps_a, axis=0) - steps_a  # b_0 = 0, b_k = Σ_{j<k} steps
    bias_g = np.cumsum(steps_g, axis=0) - steps_g
    return ImuSamples(times, accel, gyro, accel + bias_a + white_a, gyro + bias_g + white_g, bias_a, bias_g)

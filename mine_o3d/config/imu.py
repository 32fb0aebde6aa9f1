"""The ``imu:`` section: an IMU on the walker's head (accelerometer and gyroscope), its mount and its
noise, in the terms Kalibr and imu_utils use (simulated by mine_o3d/sensors/imu.py).

Absent or null, no IMU is simulated and no IMU file is written. The noise defaults are the example
sensor of Kalibr's IMU noise model (an ADIS16448 at 200 Hz): white-noise densities in continuous time
and bias random walks, discretised at ``rate_hz`` as Kalibr's wiki describes.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from ..core.errors import ConfigError
from .base import _Strict

Row4 = Annotated[list[float], Field(min_length=4, max_length=4)]
# IMU samples a run writes (variations × samples): 10^7 rows are about 2.3 GB of imu.csv, 14 hours of walk at 200 Hz
MAX_IMU_SAMPLES = 10**7


class ImuConfig(_Strict):
    """An IMU mounted on the head: specific force and angular velocity in the IMU frame at ``rate_hz`` on its
    own clock, from the walk's exact derivatives, with white noise and random-walk biases; written to
    ``scenes/<s>/imu.csv``, ``imu.yaml`` (Kalibr's format) and ``imu.json`` (docs/dataset-format.md)."""

    rate_hz: float = Field(200.0, gt=0, le=10_000, description="samples per second, Hz, from t = 0 (at least "
                                                               "trajectory.fps)")
    accelerometer_noise_density: float = Field(
        1.86e-3, ge=0, le=10, description="accelerometer white noise, m/s²/√Hz (continuous time; Kalibr's "
                                          "accelerometer_noise_density)")
    accelerometer_random_walk: float = Field(
        4.33e-4, ge=0, le=10, description="accelerometer bias random walk, m/s³/√Hz (Kalibr's "
                                          "accelerometer_random_walk)")
    gyroscope_noise_density: float = Field(
        1.87e-4, ge=0, le=10, description="gyroscope white noise, rad/s/√Hz (continuous time; Kalibr's "
                                          "gyroscope_noise_density)")
    gyroscope_random_walk: float = Field(
        2.66e-5, ge=0, le=10, description="gyroscope bias random walk, rad/s²/√Hz (Kalibr's gyroscope_random_walk)")
    extrinsic: Annotated[list[Row4], Field(min_length=4, max_length=4)] | None = Field(
        None, description="camera_from_imu 4×4, rows (metres); null = identity: the IMU frame is the camera's "
                          "optical frame (x right, y down, z forward), at the camera")
    rostopic: str = Field("/imu0", min_length=2, max_length=200, pattern=r"^/[A-Za-z0-9_/]+$",
                          description="the topic imu.yaml names and the ROS 2 bag export uses")


def camera_from_imu(ic: ImuConfig) -> np.ndarray:
    """(4, 4) float64 extrinsic: the config's, or the identity."""
    return np.eye(4) if ic.extrinsic is None else np.array(ic.extrinsic, dtype=np.float64)


def imu_checks(cfg, path: str) -> None:
    """An IMU at least as fast as the frames, mounted rigidly within 10 m of the camera; raises ConfigError."""
    ic = cfg.imu
    if ic is None:
        return
    if ic.rate_hz < cfg.trajectory.fps:
        raise ConfigError(f"{path}: imu.rate_hz: {ic.rate_hz:g} Hz is below the frame rate (trajectory.fps "
                          f"{cfg.trajectory.fps:g}); use an IMU rate of at least {cfg.trajectory.fps:g} Hz")
    samples = (int(np.floor((cfg.trajectory.frames - 1) / cfg.trajectory.fps * ic.rate_hz + 1e-9)) + 1) * cfg.variations
    if samples > MAX_IMU_SAMPLES:
        raise ConfigError(f"{path}: imu.rate_hz: {samples:.3g} IMU samples over the walk's frames and variations, over "
                          f"the budget of {MAX_IMU_SAMPLES:.0e}; lower imu.rate_hz, trajectory.frames or variations")
    if ic.extrinsic is None:
        return
    m = np.array(ic.extrinsic, dtype=np.float64)
    r = m[:3, :3]
    if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
        raise ConfigError(f"{path}: imu.extrinsic: the last row must be [0, 0, 0, 1]; got {ic.extrinsic[3]}")
    if np.abs(r.T @ r - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0:
        raise ConfigError(f"{path}: imu.extrinsic: the upper-left 3×3 must be a rotation (orthonormal to 1e-6, "
                          "determinant +1): camera_from_imu is a rigid transform")
    if np.linalg.norm(m[:3, 3]) > 10.0:
        raise ConfigError(f"{path}: imu.extrinsic: the translation must be within 10 m of the camera (metres)")

"""The ``lidar:`` section: a spinning LiDAR on the walker's head, and the sensor it
describes (:class:`Lidar`, the presets, the helmet mount; cast by mine_o3d/sensors/lidar.py).

Absent or null, no scan is cast and no LiDAR file is written. The channels come
from one of ``preset``, ``elevations_deg`` or ``vertical_fov_deg`` with
``channels``; every other key left null takes the preset's value (the 16-channel
preset's without one).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from .base import _Strict, bounded_range

MAX_LIDAR_CHANNELS = 1024
_PRESET = "; null = the preset's (mine_o3d/config/lidar.py)"
Row4 = Annotated[list[float], Field(min_length=4, max_length=4)]
_FOV_RANGE = bounded_range(-90.0, 90.0)  # [lowest, highest] elevation, degrees


class LidarConfig(_Strict):
    """A spinning LiDAR mounted on the head, through ``extrinsic``: by default it sweeps on its own clock at
    ``rate_hz``, each firing column cast from the head's pose at its own time, and its labelled, timed returns
    go to ``scenes/<s>/lidar/<scan>.ply``; with ``motion_distortion: false`` one revolution is cast at once at
    every ``every``-th frame's pose, into ``scenes/<s>/lidar/<frame>.ply`` (docs/dataset-format.md)."""

    preset: Literal[16, 32, 64, 128] | None = Field(
        None, description="16, 32, 64 or 128 channels (vertical fields of view in mine_o3d/config/lidar.py); null "
                          "with neither elevations_deg nor vertical_fov_deg = 16")
    elevations_deg: Annotated[list[Annotated[float, Field(ge=-90, le=90)]],
                              Field(min_length=1, max_length=MAX_LIDAR_CHANNELS)] | None = Field(
        None, description="explicit channel elevations, degrees, strictly ascending (ring 0 the lowest); instead of "
                          "preset")
    vertical_fov_deg: _FOV_RANGE | None = Field(
        None, description="[lowest, highest] elevation, degrees, with channels spread evenly over it; instead of "
                          "preset")
    channels: int | None = Field(None, ge=1, le=MAX_LIDAR_CHANNELS,
                                 description="channels (count) spread over vertical_fov_deg; only with it")
    azimuth_step_deg: float | None = Field(None, ge=0.01, le=90, description="horizontal resolution: degrees "
                                                                              "between rays of a channel" + _PRESET)
    min_range_m: float | None = Field(None, ge=0, le=1e4, description="nearest return, metres" + _PRESET)
    max_range_m: float | None = Field(None, gt=0, le=1e4, description="farthest return, metres" + _PRESET)
    rate_hz: float | None = Field(None, gt=0, le=1000, description="revolutions per second, Hz: scan k starts "
                                                                   "k / rate_hz s into the walk (with "
                                                                   "motion_distortion: false only recorded in "
                                                                   "lidar.json)" + _PRESET)
    extrinsic: Annotated[list[Row4], Field(min_length=4, max_length=4)] | None = Field(
        None, description="camera_from_lidar 4×4 (LiDAR frame x forward, y left, z up), rows; null = the helmet "
                          "mount, 12 cm above the camera and level with it")
    every: int = Field(1, ge=1, le=10_000_000, description="with motion_distortion: false, a scan at every N-th "
                                                           "frame (count), at the frame's pose and timestamp; 1 = "
                                                           "every frame (a sweeping LiDAR scans at rate_hz)")
    motion_distortion: bool = Field(True, description="true: a scan sweeps for 1 / rate_hz s, each azimuth column "
                                                      "cast from the head's pose at its own time along the walk, "
                                                      "every return timed; false: one revolution cast at once from "
                                                      "one frame's pose (untimed)")


@dataclass(frozen=True)
class Lidar:
    """Channels at ``elevations_deg`` (ascending), one ray per ``azimuth_step_deg``, returns within
    [``min_range_m``, ``max_range_m``]; ``rate_hz`` revolutions per second."""

    name: str
    elevations_deg: tuple
    azimuth_step_deg: float = 0.2
    min_range_m: float = 0.5
    max_range_m: float = 100.0
    rate_hz: float = 10.0

    @property
    def channels(self) -> int:
        return len(self.elevations_deg)

    @property
    def azimuths(self) -> int:
        return int(round(360.0 / self.azimuth_step_deg))


def _linear(lo: float, hi: float, n: int) -> tuple:
    return tuple(float(x) for x in np.linspace(lo, hi, n))


PRESETS = MappingProxyType({  # vertical fields of view in the spirit of common 16/32/64/128-channel sensors
    "16": Lidar("16", _linear(-15.0, 15.0, 16), 0.2, 0.5, 100.0),
    "32": Lidar("32", _linear(-30.67, 10.67, 32), 0.2, 0.5, 100.0),
    "64": Lidar("64", _linear(-24.9, 2.0, 64), 0.18, 0.5, 120.0),
    "128": Lidar("128", _linear(-22.5, 22.5, 128), 0.35, 0.3, 120.0),
})

# camera_from_lidar on a helmet: 12 cm above the camera (camera −y), lidar x = camera z, y = −camera x, z = −camera y
HELMET = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, -0.12], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
HELMET.flags.writeable = False
DEFAULT_PRESET = 16


def sensor_of(lc: LidarConfig) -> Lidar:
    """The LiDAR ``lc`` describes: its channels from the preset, ``elevations_deg`` or ``vertical_fov_deg`` with
    ``channels``; every other key left null from the preset (16 channels without one)."""
    base = PRESETS[str(lc.preset or DEFAULT_PRESET)]
    name, elevations = base.name, base.elevations_deg
    if lc.elevations_deg is not None:
        name, elevations = "custom", tuple(float(e) for e in lc.elevations_deg)
    elif lc.vertical_fov_deg is not None:
        lo, hi = lc.vertical_fov_deg
        name, elevations = "custom", tuple(float(e) for e in np.linspace(lo, hi, lc.channels))

    def pick(value, default):
        return float(default if value is None else value)

    return Lidar(name, elevations, pick(lc.azimuth_step_deg, base.azimuth_step_deg),
                 pick(lc.min_range_m, base.min_range_m), pick(lc.max_range_m, base.max_range_m),
                 pick(lc.rate_hz, base.rate_hz))


def sweep_count(rate_hz: float, frames: int, fps: float) -> int:
    """How many scans a sweeping LiDAR casts: every scan whose sweep (1 / ``rate_hz`` s from its start,
    k / ``rate_hz``) ends within the walk of ``frames`` frames at ``fps`` ((frames − 1) / fps s)."""
    return int(np.floor((frames - 1) / fps * rate_hz + 1e-9))


def sweep_starts(rate_hz: float, frames: int, fps: float) -> np.ndarray:
    """(k,) float64 start times (s) of a sweeping LiDAR's scans, k / ``rate_hz`` (:func:`sweep_count` of them)."""
    return np.arange(sweep_count(rate_hz, frames, fps)) / rate_hz


def scan_frame(starts: np.ndarray, fps: float) -> np.ndarray:
    """(k,) int64 frame during which each scan starts: frame f spans [f / fps, (f + 1) / fps) (to 1e-9 of a
    frame, so that a scan starting at a frame's time belongs to that frame)."""
    return np.floor(np.asarray(starts) * fps + 1e-9).astype(np.int64)


def camera_from_lidar(lc: LidarConfig) -> np.ndarray:
    """(4, 4) float64 extrinsic: the config's, or the helmet mount."""
    return HELMET.copy() if lc.extrinsic is None else np.array(lc.extrinsic, dtype=np.float64)

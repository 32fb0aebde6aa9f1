"""The ``lidar:`` section: a spinning LiDAR on the walker's head (mine_o3d/lidar.py).

Absent or null, no scan is cast and no LiDAR file is written. The channels come
from one of ``preset``, ``elevations_deg`` or ``vertical_fov_deg`` with
``channels``; every other key left null takes the preset's value (the 16-channel
preset's without one).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from .base import _Strict, bounded_range

MAX_LIDAR_CHANNELS = 1024
_PRESET = "; null = the preset's (mine_o3d/lidar.py)"
Row4 = Annotated[list[float], Field(min_length=4, max_length=4)]
_FOV_RANGE = bounded_range(-90.0, 90.0)  # [lowest, highest] elevation, degrees


class LidarConfig(_Strict):
    """A spinning LiDAR mounted on the head: one revolution cast at every ``every``-th frame's pose, through
    ``extrinsic``; its labelled returns go to ``scenes/<s>/lidar/<frame>.ply`` (docs/dataset-format.md)."""

    preset: Literal[16, 32, 64, 128] | None = Field(
        None, description="16, 32, 64 or 128 channels (vertical fields of view in mine_o3d/lidar.py); null with "
                          "neither elevations_deg nor vertical_fov_deg = 16")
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
    rate_hz: float | None = Field(None, gt=0, le=1000, description="revolutions per second, Hz, recorded in "
                                                                   "lidar.json (a scan is cast at once from one "
                                                                   "pose: no motion distortion)" + _PRESET)
    extrinsic: Annotated[list[Row4], Field(min_length=4, max_length=4)] | None = Field(
        None, description="camera_from_lidar 4×4 (LiDAR frame x forward, y left, z up), rows; null = the helmet "
                          "mount, 12 cm above the camera and level with it")
    every: int = Field(1, ge=1, le=10_000_000, description="a scan at every N-th frame (count), at the frame's pose "
                                                           "and timestamp; 1 = every frame")

"""One scene variation and its walk: the public way to get what a run makes
frames from, without making any."""

from __future__ import annotations

from dataclasses import dataclass

from ..config import Config
from ..core.errors import MineO3DError
from ..core.seeds import STREAM_TRAJECTORY
from ..core.types import Intrinsics, Scene
from .build import build_scene
from .trajectory import HeadNoise, Trajectory, walk


@dataclass(frozen=True)
class Variation:
    """Scene variation ``index`` of a config: its scene, the walk through it
    (camera poses, ``world_from_camera``) and the image intrinsics."""

    index: int
    scene: Scene
    walk: Trajectory
    intrinsics: Intrinsics


def intrinsics_of(cfg: Config) -> Intrinsics:
    """The image intrinsics the config's camera describes."""
    c = cfg.camera
    return Intrinsics.from_hfov(c.width, c.height, c.hfov_deg)


def build_variation(cfg: Config, index: int = 0, config_path: str | None = None) -> Variation:
    """Build scene variation ``index`` of ``cfg`` and its walk. Errors name
    ``config_path`` (the YAML file) when it is given, as load-time errors do."""
    try:
        scene = build_scene(cfg, index)
        traj = walk(cfg.trajectory, scene.samples, scene.profile, HeadNoise(cfg.seed, index, STREAM_TRAJECTORY),
                    velocities=cfg.camera.sensor.exposure_s > 0)  # motion blur needs them
    except MineO3DError as err:
        if config_path and not str(err).startswith(f"{config_path}:"):
            raise type(err)(f"{config_path}: {err}") from None
        raise
    return Variation(index, scene, traj, intrinsics_of(cfg))

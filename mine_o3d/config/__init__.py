"""YAML → frozen, strictly validated config (pydantic v2 models).

The YAML describes a scene and a walk: data, never a program. Loading is
strict: unknown keys, wrong types, out-of-range and non-finite values are
errors that name the file and the dotted key, e.g. ``objects[2].placement.side``.
``models`` holds the keys, ``reading`` the bounded YAML reader, ``checks`` the
rules across keys and the size budget, ``load`` the file → Config path.
"""

from ..errors import ConfigError
from .base import (
    SUPPORTED_VERSION,
)
from .checks import (
    MAX_OBJECT_PARTS,
    MAX_RAYS_PER_FRAME,
    MAX_ROCK_TRIANGLES_PER_M,
    MAX_RUN_PIXELS,
    MAX_RUN_TRIANGLES,
    MAX_SWEEP_RINGS,
    MAX_TUNNEL_TRIANGLES,
    MIN_LAMP_SPACING_MAX_M,
    config_error,
)
from .load import allowed_keys, format_validation_error, load_config, parse_config, resolved_dict
from .looks import RandomiseConfig, RockConfig, RockFloorConfig, ShotcreteConfig
from .models import (
    CameraConfig,
    Config,
    HeadConfig,
    LightingConfig,
    OutputsConfig,
    ProfileConfig,
    StepConfig,
    TrajectoryConfig,
    TunnelConfig,
)
from .objects import (
    CLASS_MODELS,
    AssetObject,
    AssetPlacement,
    ClassEntry,
    ClutterEntry,
    ExchangerObject,
    ExchangerSize,
    FloorPlacement,
    LadderObject,
    LadderPlacement,
    LadderSize,
    MotorObject,
    MotorSize,
    ObjectConfig,
    PipeObject,
    PipePlacement,
    PipeSize,
    PumpObject,
    PumpSize,
    ValveObject,
    ValvePlacement,
    ValveSize,
    dotted_key,
)
from .reading import MAX_QUOTE_CHARS, MAX_YAML_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES, read_yaml

__all__ = [
    "AssetObject",
    "AssetPlacement",
    "CLASS_MODELS",
    "CameraConfig",
    "ClassEntry",
    "ClutterEntry",
    "Config",
    "ConfigError",
    "ExchangerObject",
    "ExchangerSize",
    "FloorPlacement",
    "HeadConfig",
    "LadderObject",
    "LadderPlacement",
    "LadderSize",
    "LightingConfig",
    "MAX_OBJECT_PARTS",
    "MAX_QUOTE_CHARS",
    "MAX_RAYS_PER_FRAME",
    "MAX_ROCK_TRIANGLES_PER_M",
    "MAX_RUN_PIXELS",
    "MAX_RUN_TRIANGLES",
    "MAX_SWEEP_RINGS",
    "MAX_TUNNEL_TRIANGLES",
    "MAX_YAML_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "MIN_LAMP_SPACING_MAX_M",
    "MotorObject",
    "MotorSize",
    "ObjectConfig",
    "OutputsConfig",
    "PipeObject",
    "PipePlacement",
    "PipeSize",
    "ProfileConfig",
    "PumpObject",
    "PumpSize",
    "RandomiseConfig",
    "RockConfig",
    "RockFloorConfig",
    "SUPPORTED_VERSION",
    "ShotcreteConfig",
    "StepConfig",
    "TrajectoryConfig",
    "TunnelConfig",
    "ValveObject",
    "ValvePlacement",
    "ValveSize",
    "allowed_keys",
    "config_error",
    "dotted_key",
    "format_validation_error",
    "load_config",
    "parse_config",
    "read_yaml",
    "resolved_dict",
]

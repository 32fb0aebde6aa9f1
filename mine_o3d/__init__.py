"""mine_o3d: labelled synthetic datasets of underground mine tunnels, built
with Open3D's raycaster. See docs/conventions.md for the frames and units."""

__version__ = "0.1.0"

from .config import Config, load_config, parse_config  # noqa: E402
from .errors import ConfigError, GeometryError, MineO3DError, OutputError, PlacementError, RunStopped  # noqa: E402
from .variation import Variation, build_variation, intrinsics_of  # noqa: E402

__all__ = [
    "__version__",
    "Config",
    "load_config",
    "parse_config",
    "MineO3DError",
    "ConfigError",
    "GeometryError",
    "PlacementError",
    "OutputError",
    "RunStopped",
    "Variation",
    "build_variation",
    "intrinsics_of",
]

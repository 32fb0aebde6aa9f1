"""mine_o3d: labelled synthetic datasets of underground mine tunnels, built
with Open3D's raycaster, after the method of Kilian et al. 2024 (Frontiers in
Artificial Intelligence 7:1453931). See docs/conventions.md for the frames and
units and docs/architecture.md for the stages.

The public names are imported on first use (a module ``__getattr__``), so
``import mine_o3d.<module>`` loads only what that module needs; Open3D's machine-learning package,
which mine_o3d does not use, is loaded when it is first used (mine_o3d/core/open3d_ml.py)."""

from __future__ import annotations

import importlib
from types import MappingProxyType

from .core.open3d_ml import defer_open3d_ml

defer_open3d_ml()
__version__ = "0.1.0"

# public name → the module that defines it
_PUBLIC = MappingProxyType({
    "Config": "config", "load_config": "config", "parse_config": "config",
    "MineO3DError": "core.errors", "ConfigError": "core.errors", "GeometryError": "core.errors",
    "PlacementError": "core.errors", "OutputError": "core.errors", "RunStopped": "core.errors",
    "Variation": "scene.variation", "build_variation": "scene.variation", "intrinsics_of": "scene.variation",
})

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    if name in _PUBLIC:
        return getattr(importlib.import_module(f"{__name__}.{_PUBLIC[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
